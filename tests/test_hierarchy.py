"""The four-rooms hierarchy: exact experts score 100% at the option-level cost, masking, termination,
the sub-controller data is BFS-optimal, FFT value iteration equals the reference, tiny training."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import training
from vin_jax.core.moves import MOVES
from vin_jax.domains import bfs, gridworld
from vin_jax.domains import four_rooms as fr
from vin_jax.hierarchy import cells as hc
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import evaluation as he
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import train as ht
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin

SIZE = 11  # m = 5: rooms of 4 x 4 cells, segments of 4 cells, windows of 8 x 8


N = 32  # maps per generated batch (one shape: one compile of each jitted helper)


@jax.jit
def _generate(keys):
    return jax.vmap(lambda k: fr.generate(k, fr.FourRoomsConfig(size=SIZE, max_gaps=3)))(keys)


def _maps(seed=0):
    return _generate(jax.random.split(jax.random.key(seed), N))


_plans = jax.jit(jax.vmap(hier.expert_plan))
_plan = jax.jit(hier.expert_plan)
_rollout = jax.jit(hier.hierarchical_rollout, static_argnums=(4, 5))

# Compile-bound (tiny maps, many programs): 145 s optimised, 92 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def _take(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


@pytest.fixture(scope="module")
def data():
    rooms = fr.FourRoomsConfig(size=9, max_gaps=2)
    cfg = hd.DataConfig(rooms, num_maps=12, test_maps=4, pairs_per_map=3, sub_starts=3, seed=3)
    return hd.build(cfg, chunk=8)


# --- models ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("ks, size", [(5, 9), (8, 11)])
def test_fft_value_iteration_matches_reference_values_and_gradients(ks, size):
    keys = jax.random.split(jax.random.key(ks), 3)
    r = jax.random.normal(keys[0], (2, size, size))
    kr, kv = (0.1 * jax.random.normal(k, (ks, ks, 1, 9)) for k in keys[1:])

    def f(impl):
        def loss(r, kr, kv):
            q, v = impl(r, kr, kv, 4)
            return jnp.sum(q * jnp.cos(q)) + jnp.sum(v**2)

        return loss

    for a, b in zip(
        jax.jit(jax.value_and_grad(f(vin.value_iteration_reference), (0, 1, 2)))(r, kr, kv),
        jax.jit(jax.value_and_grad(f(hier.fft_value_iteration), (0, 1, 2)))(r, kr, kv),
        strict=True,
    ):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-4 * float(jnp.abs(x).max()))


def test_meta_apply_equals_vin_apply():
    cfg = hier.meta_config(kernel_size=8, k=3, l_h=4)
    params = vin.init(jax.random.key(0), cfg, (SIZE, SIZE, 2))
    params = jax.tree.map(lambda x: x * 30.0, params)  # large enough for the values to matter
    obs = jax.random.uniform(jax.random.key(1), (2, SIZE, SIZE, 2))
    ref = jax.jit(lambda p, o: vin.apply(p, o, jnp.zeros((2, 2), jnp.int32), cfg))(params, obs)
    out = jax.jit(lambda p, o: hier.meta_apply(p, o, cfg))(params, obs)
    for name in ("policy_logits", "value", "reward"):
        a, b = getattr(ref, name), getattr(out, name)
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4 * float(jnp.abs(a).max()))


def test_move_kernels_plan_shortest_paths():
    # With Q_a(s) = R(s) + 0.9 V(s + move_a) and a reward at the goal only, VI is the BFS expert.
    cfg = hier.sub_config(9)
    goal = (2, 6)
    reward = jnp.zeros((1, 9, 9)).at[0, goal[0], goal[1]].set(1.0)
    kernel_r = jnp.zeros((3, 3, 1, 8)).at[1, 1].set(1.0)
    q, _ = vin.value_iteration_reference(reward, kernel_r, hier.move_kernels(cfg), 12)
    free = np.zeros((9, 9), bool)
    dist = bfs.numpy_bfs(free, goal)
    optimal = np.asarray(bfs.optimal_actions(jnp.asarray(free), jnp.asarray(dist)))
    a = np.asarray(jnp.argmax(q[0], -1))
    ok = np.take_along_axis(optimal, a[..., None], -1)[..., 0]
    assert ok[dist > 0].all()
    params = hier.init_subcontrollers(jax.random.key(0), cfg, 9)
    np.testing.assert_array_equal(params["q_v"][3], hier.move_kernels(cfg))
    assert params["h"]["kernel"].shape[0] == fo.NUM_FOUR_ROOMS_OPTIONS


def test_configs_are_validated():
    with pytest.raises(ValueError, match="9 Q channels"):
        hier.meta_apply({}, jnp.zeros((1, 9, 9, 2)), vin.VINConfig(l_q=8, include_agent=False))
    fmap = _take(_maps(), 0)
    plan = _take(_plans(_maps()), 0)
    with pytest.raises(ValueError, match="option_cap"):
        hier.hierarchical_rollout(plan, fmap.obstacles, fmap.start, fmap.goal, 10, 0)
    with pytest.raises(ValueError, match="rooms"):
        hd.DataConfig(rooms=None)


# --- the rollout ----------------------------------------------------------------------------------


@jax.jit
@chex.assert_max_traces(n=1)
def _expert_rollouts(maps):
    def one(m):
        model = fo.option_model(m)
        ro = hier.hierarchical_rollout(
            hier.expert_plan(m), m.obstacles, m.start, m.goal, 60, 2 * (SIZE // 2)
        )
        return ro, fo.smdp_expert(m, True, model)

    return jax.vmap(one)(maps)


def test_expert_hierarchy_scores_100_percent_at_the_option_level_cost_and_compiles_once():
    for seed in (0, 1):  # two batches of maps, one trace
        ro, path = jax.device_get(_expert_rollouts(_maps(seed)))
        assert ro.reached.all() and not ro.hit.any() and not ro.strayed.any()
        assert (ro.capped == 0).all() and not ro.stuck.any()
        np.testing.assert_array_equal(ro.steps, path.cost)
        np.testing.assert_array_equal(ro.decisions, path.length)
        for i in range(N):
            t = np.flatnonzero(ro.choices[i] >= 0)
            # options start where the expert's options start: each ended on its target
            np.testing.assert_array_equal(ro.options[i][t], path.options[i][: path.length[i]])
            np.testing.assert_array_equal(ro.positions[i][t], path.cells[i][: path.length[i]])


def test_rollout_masks_unavailable_options():
    maps = _maps(seed=2)
    plans = _plans(maps)
    # The metacontroller prefers option 0 (room 1 -> room 2) everywhere, then random ones.
    noise = jax.random.normal(jax.random.key(0), plans.meta_logits.shape)
    plans = plans._replace(meta_logits=noise.at[..., 0].set(100.0))
    run = jax.vmap(lambda p, o, s, g: hier.hierarchical_rollout(p, o, s, g, 40, 10))
    ro = jax.jit(run)(plans, maps.obstacles, maps.start, maps.goal)
    ro, avail = jax.device_get((ro, plans.available))
    chosen = 0
    for i in range(N):
        for t in np.flatnonzero(ro.choices[i] >= 0):
            r, c = ro.positions[i, t]
            assert avail[i, ro.options[i, t], r, c]
            chosen += 1
            if avail[i, 0, r, c]:
                assert ro.options[i, t] == 0
    assert chosen >= N


def _hand_map(gaps, start, goal):
    return fr.make_map(jnp.array(gaps, bool), jnp.array(start), jnp.array(goal))


def test_option_stops_at_the_goal_on_its_way_to_a_gap():
    # 9 x 9: segment 1 (col 4, rows 1-3) has a gap at row 2; the goal lies between start and gap.
    fmap = _hand_map([[0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]], (2, 1), (2, 2))
    plan = _plan(fmap)
    plan = plan._replace(meta_logits=jnp.zeros_like(plan.meta_logits).at[..., 0].set(1.0))
    ro = _rollout(plan, fmap.obstacles, fmap.start, fmap.goal, 10, 8)
    assert bool(ro.reached) and int(ro.steps) == 1 and int(ro.decisions) == 1
    assert int(ro.options[0]) == 0 and int(ro.options[1]) == -1


def test_step_cap_stops_an_option_and_is_counted():
    fmap = _hand_map([[0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]], (2, 1), (3, 3))
    plan = _plan(fmap)
    cols = jnp.arange(9)[None, None, :]
    loop = jnp.where(cols % 2 == 1, 2, 3) * jnp.ones(
        (9, 9, 9), jnp.int32
    )  # E on odd cols, W on even
    plan = plan._replace(
        sub_actions=loop, meta_logits=jnp.zeros_like(plan.meta_logits).at[..., 0].set(1.0)
    )
    ro = _rollout(plan, fmap.obstacles, fmap.start, fmap.goal, 10, 3)
    assert int(ro.steps) == 10 and not bool(ro.reached) and not bool(ro.hit)
    assert int(ro.capped) == 3  # stopped after moves 3, 6 and 9
    np.testing.assert_array_equal(np.flatnonzero(np.asarray(ro.choices) >= 0), [0, 3, 6, 9])
    assert (np.asarray(ro.options) == 0).all()


def test_leaving_the_region_ends_the_rollout():
    fmap = _hand_map([[0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]], (2, 3), (3, 3))
    plan = _plan(fmap)
    # Option 1 (room 1 -> room 4) cannot start: segment 4 is closed. Option 0 walks E through its
    # gap (2, 4) ... but stops there; make it walk on: its target is moved to room 2's far wall.
    targets = plan.targets.at[0].set(False).at[0, 2, 7].set(True)
    east = jnp.full((9, 9, 9), 2, jnp.int32)
    plan = plan._replace(targets=targets, sub_actions=east)
    plan = plan._replace(meta_logits=jnp.zeros_like(plan.meta_logits).at[..., 0].set(1.0))
    ro = _rollout(plan, fmap.obstacles, fmap.start, fmap.goal, 10, 8)
    assert bool(ro.strayed) and not bool(ro.reached) and int(ro.steps) == 2
    summary = he.summarize(
        {
            **{k: np.asarray(getattr(ro, k))[None] for k in ("steps", "reached", "hit", "strayed")},
            "stuck": np.asarray(ro.stuck)[None],
            "capped": np.asarray(ro.capped)[None],
            "detour": np.array([False]),
            "decisions": np.array([1]),
            "optimal": np.array([1]),
            "choices": np.array([0]),
            "optimal_choices": np.array([0]),
        },
        np.array([4]),
        np.array([4]),
    )
    assert summary["failure_breakdown"]["strayed"] == 1 and summary["success"] == 0.0


def test_summary_length_ratio_and_its_standard_error():
    n = 4
    r = {k: np.zeros(n, bool) for k in ("hit", "strayed", "stuck", "detour")}
    r.update(
        steps=np.array([4, 5, 6, 9]),
        reached=np.array([True, True, True, False]),
        capped=np.zeros(n, int),
        decisions=np.ones(n, int),
        optimal=np.ones(n, int),
        choices=np.zeros(n, int),
        optimal_choices=np.zeros(n, int),
    )
    s = he.summarize(r, np.full(n, 4), np.full(n, 4))
    ratios = np.array([1.0, 1.25, 1.5])  # the failed pair is not in the length ratio
    assert s["length_ratio_bfs"] == pytest.approx(ratios.mean())
    assert s["length_ratio_bfs_se"] == pytest.approx(0.25 / np.sqrt(3))


def test_summary_says_where_the_excess_over_the_option_level_optimum_comes_from():
    n = 200
    r = {k: np.zeros(n, bool) for k in ("hit", "strayed", "stuck", "detour")}
    cost = np.full(n, 10)
    steps = cost.copy()
    steps[:3] = [20, 15, 11]  # two detours and one extra move
    steps[3:5] = 9  # two pairs shorter than the option-level cost
    r.update(
        steps=steps, reached=np.ones(n, bool), capped=np.zeros(n, int),
        decisions=np.ones(n, int), optimal=np.ones(n, int), choices=np.zeros(n, int),
        optimal_choices=np.zeros(n, int),
    )  # fmt: skip
    s = he.summarize(r, np.full(n, 10), cost)
    assert s["pairs_longer_than_option_level"] == 3
    assert s["pairs_shorter_than_option_level"] == 2
    assert s["ratio_excess_over_option_level"] == pytest.approx((1.0 + 0.5 + 0.1 - 0.2) / n)
    # The worst 1% of 200 pairs is the two detours.
    assert s["ratio_excess_from_worst_1pct"] == pytest.approx(1.5 / n)


# --- windows and data -----------------------------------------------------------------------------


def test_windows_show_the_region_and_targets_and_paste_inverts_crop():
    fmap = _take(_maps(seed=5), 1)
    model, win = jax.jit(lambda m: (fo.option_model(m), hw.option_windows(m)))(fmap)
    for o in range(fo.NUM_FOUR_ROOMS_OPTIONS):
        back = hw.paste(~win.obstacles[o], win.origin[o], SIZE, False)
        np.testing.assert_array_equal(back, model.regions[o])
        np.testing.assert_array_equal(
            hw.paste(win.targets[o], win.origin[o], SIZE, False), model.targets[o]
        )
    rebuilt = hw.maps_from_obstacles(fmap.obstacles, fmap.start, fmap.goal)
    for name in ("room", "gap_segment", "num_gaps"):
        np.testing.assert_array_equal(getattr(rebuilt, name), getattr(fmap, name))


def _multi_source_reference(obstacles, targets):
    """min over targets of a plain deque BFS from each (independent of the jitted BFS)."""
    dists = [bfs.numpy_bfs(obstacles, t) for t in np.argwhere(targets)]
    return np.min(dists, axis=0) if dists else np.full(obstacles.shape, bfs.UNREACHABLE)


def test_subcontroller_data_follows_optimal_paths_to_the_nearest_target(data):
    sub = data.train.sub
    checked = 0
    for o, ds in enumerate(sub.datasets):
        assert ds.num_pairs > 0
        pair = np.asarray(ds.sample_pair)
        for p in range(ds.num_pairs):
            n = int(ds.pair_map[p])
            obst, targ = sub.obstacles[o, n], sub.targets[o, n]
            ref = _multi_source_reference(obst, targ)
            pos = np.asarray(ds.position)[pair == p]
            lab = np.asarray(ds.label)[pair == p]
            assert int(ds.length[p]) == ref[tuple(ds.start[p])] == len(pos) >= 1
            np.testing.assert_array_equal(pos[0], ds.start[p])
            nxt = pos + MOVES[lab]
            np.testing.assert_array_equal(ref[nxt[:, 0], nxt[:, 1]], ref[pos[:, 0], pos[:, 1]] - 1)
            np.testing.assert_array_equal(nxt[-1], ds.goal[p])
            assert targ[tuple(ds.goal[p])]
            checked += 1
    assert checked > 50


def test_metacontroller_data_is_the_smdp_experts(data):
    meta = data.train.meta
    for ds, avail in ((meta.path, meta.path_available), (meta.states, meta.states_available)):
        lab = np.asarray(ds.label)
        idx = np.arange(len(lab))
        assert avail[idx, lab].all() and np.asarray(ds.optimal)[idx, lab].all()
        assert (np.asarray(ds.optimal) <= avail).all()
        first = np.searchsorted(np.asarray(ds.sample_pair), np.arange(ds.num_pairs))
        np.testing.assert_array_equal(np.asarray(ds.position)[first], ds.start)
        # The option-level cost-to-go at the start is the pair's SMDP cost, never below BFS.
        np.testing.assert_array_equal(np.asarray(ds.distance)[first], meta.smdp_cost)
    assert (meta.smdp_cost >= np.asarray(meta.path.length)).all()
    # "all": the start and every open gap from which the goal can be reached, once each.
    pair = np.asarray(meta.states.sample_pair)
    for p in range(meta.states.num_pairs):
        obst = np.asarray(meta.states.obstacles[int(meta.states.pair_map[p])])
        gaps = {tuple(c) for c in fr.segment_cells(9).reshape(-1, 2) if not obst[tuple(c)]}
        cells = [tuple(c) for c in np.asarray(meta.states.position)[pair == p]]
        assert cells[0] == tuple(meta.states.start[p]) and len(set(cells)) == len(cells)
        assert set(cells[1:]) <= gaps
        path = {
            tuple(c) for c in np.asarray(meta.path.position)[np.asarray(meta.path.sample_pair) == p]
        }
        assert path <= set(cells)


def test_cell_targets_agree_with_the_decision_state_data(data):
    meta = data.train.meta
    label, optimal, available = jax.jit(jax.vmap(hc.meta_cell_targets))(meta.maps)
    ds, pair = meta.states, np.asarray(meta.states.sample_pair)
    pos = np.asarray(ds.position)
    r, c = pos[:, 0], pos[:, 1]
    np.testing.assert_array_equal(np.asarray(label)[pair, r, c], ds.label)
    np.testing.assert_array_equal(np.asarray(optimal)[pair, r, c], ds.optimal)
    np.testing.assert_array_equal(np.asarray(available)[pair, r, c], meta.states_available)
    # Every cell with an option path is labelled, never the goal or a wall.
    goal = np.asarray(meta.maps.goal)
    assert (np.asarray(label)[np.arange(len(goal)), goal[:, 0], goal[:, 1]] == -1).all()
    assert (np.asarray(label)[np.asarray(meta.maps.obstacles)] == -1).all()
    assert (np.asarray(label) >= 0).sum() > 10 * len(goal)
    # The packed copy the training step reads (odd chunk: the padded last chunk is cut off).
    cells = hc.meta_cell_data(meta.maps, chunk=5)
    np.testing.assert_array_equal(cells["label"], label)
    np.testing.assert_array_equal(np.asarray(hc.unpack_options(cells["optimal"])), optimal)
    np.testing.assert_array_equal(np.asarray(hc.unpack_options(cells["available"])), available)


def test_cell_regret_is_zero_on_the_optimal_options_and_the_cost_sensitive_loss_adds_it(data):
    meta = data.train.meta
    label, optimal, available = jax.jit(jax.vmap(hc.meta_cell_targets))(meta.maps)
    regret = np.asarray(jax.jit(jax.vmap(hc.meta_cell_regret))(meta.maps))
    optimal, available = np.asarray(optimal), np.asarray(available)
    solvable = np.broadcast_to((np.asarray(label) >= 0)[..., None], optimal.shape)
    assert (regret >= 0).all() and (regret <= 1).all()
    assert (regret[optimal] == 0).all()
    assert (regret[~available | ~solvable] == 0).all()
    assert (regret[available & solvable & ~optimal] > 0).all()  # strictly worse options
    # At the pairs' starts: (q - value) / value from the SMDP expert's option costs.
    start = np.asarray(meta.maps.start)
    p = np.arange(len(start))
    at_start = regret[p, start[:, 0], start[:, 1]]
    assert (at_start[optimal[p, start[:, 0], start[:, 1]]] == 0).all()

    cfg = hier.meta_config(kernel_size=8, k=4, l_h=4)
    params = vin.init(jax.random.key(0), cfg, (9, 9, 2))
    cells = hc.meta_cell_data(meta.maps, regret=True)
    np.testing.assert_array_equal(cells["regret"], np.round(regret * 255).astype(np.uint8))
    batch = {"pair": jnp.arange(6, dtype=jnp.int32)}
    plain, acc = ht.meta_cells_loss_fn(cfg, "optimal_set")(params, cells, batch)
    both, acc2 = ht.meta_cells_loss_fn(cfg, "optimal_set", regret_weight=2.0)(params, cells, batch)
    obs = jax.vmap(lambda o, g: gridworld.observation(o, g, g, False))(
        cells["obstacles"][:6], cells["goal"][:6]
    )
    logits = hier.meta_apply(params, obs, cfg).policy_logits
    logits = jnp.where(hc.unpack_options(cells["available"][:6]), logits, hier.NEG)
    mask = cells["label"][:6] >= 0
    rel = cells["regret"][:6].astype(np.float32) / 255
    expected = (np.asarray(jax.nn.softmax(logits, -1)) * rel).sum(-1)
    assert float(both - plain) == pytest.approx(2.0 * expected[mask].mean(), rel=1e-4)
    assert float(acc2) == float(acc)
    with pytest.raises(ValueError, match="regret_weight.*cells"):
        tc = training.TrainConfig(batch_size=4, epochs=1)
        ht.train_metacontroller(cfg, tc, meta, states="path", regret_weight=1.0, progress=False)


def test_cells_mode_training_lowers_the_loss(data):
    tc = training.TrainConfig(batch_size=8, epochs=3, learning_rate=1e-2, schedule="constant")
    meta_cfg = hier.meta_config(kernel_size=8, k=4, l_h=4)
    meta = ht.train_metacontroller(meta_cfg, tc, data.train.meta, states="cells", progress=False)
    assert meta.metrics[-1]["loss"] < meta.metrics[0]["loss"]
    acc = he.metacontroller_accuracy(meta.params, meta_cfg, data.test.meta, chunk=8)
    # The split into starts and later decisions partitions the decision states.
    assert acc["start_states"] == data.test.meta.path.num_pairs
    assert acc["start_states"] + acc["later_states"] == acc["decision_states"]
    mixed = acc["optimal_accuracy_start"] * acc["start_states"]
    mixed += acc["optimal_accuracy_later"] * acc["later_states"]
    np.testing.assert_allclose(mixed / acc["decision_states"], acc["optimal_accuracy"])
    with pytest.raises(ValueError, match="states"):
        ht.train_metacontroller(meta_cfg, tc, data.train.meta, states="every", progress=False)


def test_resuming_a_finished_cells_run_does_not_rebuild_the_cell_targets(
    data, tmp_path, monkeypatch
):
    tc = training.TrainConfig(batch_size=8, epochs=1, learning_rate=1e-2, schedule="constant")
    meta_cfg = hier.meta_config(kernel_size=8, k=4, l_h=4)
    args = (meta_cfg, tc, data.train.meta)
    kw = dict(states="cells", run_dir=tmp_path / "meta", progress=False)
    first = ht.train_metacontroller(*args, **kw)

    def fail(*a, **k):
        raise AssertionError("meta_cell_data called for a finished run")

    monkeypatch.setattr(ht, "meta_cell_data", fail)
    again = ht.train_metacontroller(*args, resume=True, **kw)
    chex.assert_trees_all_close(again.params, first.params)
    assert again.metrics == first.metrics


def test_tiny_training_lowers_the_losses(data):
    tc = training.TrainConfig(batch_size=8, epochs=4, learning_rate=1e-2, schedule="constant")
    sub_cfg = hier.sub_config(9, l_h=4)
    sub = ht.train_subcontrollers(sub_cfg, tc, data.train.sub, progress=False)
    assert sub.metrics[-1]["train_accuracy"] > sub.metrics[0]["train_accuracy"]
    first, last = np.asarray(sub.metrics[0]["loss_per_model"]), sub.metrics[-1]["loss_per_model"]
    assert (np.asarray(last) < first).all()
    meta_cfg = hier.meta_config(kernel_size=8, k=4, l_h=4)
    meta = ht.train_metacontroller(meta_cfg, tc, data.train.meta, states="all", progress=False)
    assert meta.metrics[-1]["loss"] < meta.metrics[0]["loss"]
    res = he.evaluate_hierarchy(
        sub.params,
        sub_cfg,
        meta.params,
        meta_cfg,
        data.test.meta,
        8,
        ("learned", "expert"),
        chunk=16,
    )
    assert res["expert"]["success"] == 1.0
    assert res["expert"]["length_ratio_smdp"] == 1.0
    assert res["expert"]["pairs_with_sub_detour"] == 0 and res["expert"]["option_accuracy"] == 1.0
    for v in res.values():
        assert sum(v["failure_breakdown"].values()) == v["failures"]
    subs = he.subcontroller_success(sub.params, sub_cfg, data.test.sub, 8)
    assert [r["option"] for r in subs] == list(fo.OPTION_NAMES)
    for r, ds in zip(subs, data.test.sub.datasets, strict=True):
        assert r["pairs"] == ds.num_pairs and 0 <= r["strict_success"] <= r["success"] <= 1


def test_a_test_seed_draws_fresh_test_layouts_and_keeps_the_training_split(data):
    rooms = fr.FourRoomsConfig(size=9, max_gaps=2)
    cfg = hd.DataConfig(rooms, num_maps=12, test_maps=4, pairs_per_map=3, sub_starts=3, seed=3)
    fresh = hd.build(cfg, chunk=8, test_seed=7)
    np.testing.assert_array_equal(fresh.train.meta.maps.obstacles, data.train.meta.maps.obstacles)
    np.testing.assert_array_equal(fresh.train.meta.maps.goal, data.train.meta.maps.goal)
    old = np.asarray(data.test.meta.maps.goal)
    new = np.asarray(fresh.test.meta.maps.goal)
    assert old.shape == new.shape and not np.array_equal(old, new)
    train_layouts = {o.tobytes() for o in np.asarray(data.train.meta.maps.obstacles)}
    assert not any(o.tobytes() in train_layouts for o in np.asarray(fresh.test.meta.maps.obstacles))
    with pytest.raises(ValueError, match="test_seed: expected an int >= 0 or None"):
        hd.build(cfg, test_seed=-1)
