"""Shipped planners: the file format round-trips, damage is refused, and every shipped planner
meets its stated held-out figure on fresh pairs it was not measured on."""

import dataclasses
import json

import jax
import numpy as np
import pytest

import vin_jax
import vin_jax.testing
from experiments import export_hierarchy, export_pretrained
from experiments import rooms as exp_rooms
from vin_jax import pretrained
from vin_jax.data import families as family_data
from vin_jax.domains import families
from vin_jax.models import gate_certificate, gated_prop, vin
from vin_jax.pipelines import field_rules as field_rules_pipeline
from vin_jax.pipelines import rooms as rooms_pipeline
from vin_jax.planners import rules
from vin_jax.planners.any_map import ClusterOptions
from vin_jax.planners.rooms import FourRoomsOptions, RoomOptions


def _tiny():
    cfg = vin.VINConfig(k=4, l_h=4, l_q=8, include_agent=False)
    return vin_jax.Planner(cfg, vin.init(jax.random.key(0), cfg, (6, 6, cfg.in_channels)))


def test_save_and_load_round_trip(tmp_path):
    p = _tiny()
    pretrained.save(p, "tiny", (6, 6), {"trained_by": "a test", "heldout": {}}, tmp_path)
    q = pretrained.load("tiny", tmp_path)
    assert q.model_config == p.model_config and q.options is False
    assert q.metadata["trained_by"] == "a test" and q.metadata["grid_shape"] == (6, 6)
    for a, b in zip(jax.tree.leaves(p.params), jax.tree.leaves(q.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), b)
    assert jax.tree.structure(p.params) == jax.tree.structure(q.params)


def test_a_changed_file_or_an_unknown_name_is_refused(tmp_path):
    pretrained.save(_tiny(), "tiny", (6, 6), {}, tmp_path)
    with pytest.raises(ValueError, match="no pretrained planner 'nope'"):
        pretrained.load("nope", tmp_path)
    npz = tmp_path / "tiny.npz"
    npz.write_bytes(npz.read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(ValueError, match="missing or changed"):
        pretrained.load("tiny", tmp_path)


def test_a_config_that_does_not_fit_the_parameters_is_refused(tmp_path):
    pretrained.save(_tiny(), "tiny", (6, 6), {}, tmp_path)
    spec = json.loads((tmp_path / "tiny.json").read_text())
    spec["model"]["l_h"] = 5
    (tmp_path / "tiny.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=r"tiny\.npz: .* is float32\(.*\), expected"):
        pretrained.load("tiny", tmp_path)


def test_the_package_ships_planners():
    assert pretrained.names(), "no planner is shipped in vin_jax/pretrained"


@pytest.mark.parametrize("name", pretrained.names())
def test_a_shipped_planner_meets_its_stated_figure_on_fresh_pairs(name):
    planner = pretrained.load(name)
    meta = planner.metadata
    for key in ("trained_by", "date", "heldout", "train_data"):
        assert key in meta, key
    heldout = meta["heldout"]
    options = getattr(planner, "options", None)
    if isinstance(options, ClusterOptions):  # the any-map hierarchy: fresh 64x64 random maps
        _meets_its_any_map_figures(planner, heldout)
        return
    if isinstance(options, RoomOptions):  # the rooms hierarchy: fresh 2x2-room worlds
        exp = dataclasses.replace(exp_rooms.PRESETS["quick"], room_size=options.room_size)
        ob, st, go = rooms_pipeline.rooms_pairs(exp, 2, 100, heldout["seed"] + 1)
        res = vin_jax.plan(planner, ob, start=st, goal=go)
        stated = heldout["rooms"]["2x2"]
        assert res.reached.mean() >= stated["reached"] - 0.015, (name, res.reached.mean())
        ratio = (res.steps[res.reached] / res.length[res.reached]).mean()
        assert ratio <= stated["length_ratio"] + 0.01, (name, ratio, stated)
        return
    if isinstance(options, FourRoomsOptions):  # the four-rooms hierarchy
        rows = export_hierarchy.heldout_pairs(meta["train_data"], 300, heldout["seed"] + 1)
        o, s, g, cost = rows
        figure = export_hierarchy.measure(planner, o, start=s, goal=g, smdp_cost=cost)
        assert figure["success"] >= heldout["success"] - 0.015, (name, figure, heldout)
        assert figure["length_ratio_bfs"] <= heldout["length_ratio_bfs"] + 0.01, (name, figure)
        want = heldout["decisions_per_pair"]
        assert abs(figure["decisions_per_pair"] - want) <= 0.1 * want, (name, figure, want)
        return
    if rules.supported_rules(planner) != (rules.DEFAULT_RULE,):  # field_rules: its own rule
        (rule,) = rules.supported_rules(planner)
        stated = heldout["tests"]["random_64"]
        o, s, g = export_pretrained.random_rows(64, 0.2, 200, heldout["seed"] + 1)
        ds = family_data.with_rule(
            family_data.dataset_from_pairs(o, np.arange(len(o)), s, g), *rule
        )
        figure = field_rules_pipeline.score(planner, ds, rule)
        assert figure["hits"] == 0, (name, figure)
        assert figure["reached"] >= stated["reached"] - 0.015, (name, figure, stated)
        assert figure["suboptimality"] <= stated["suboptimality"] + 0.01, (name, figure, stated)
        return
    stated = heldout["strict_success"]
    # Other layouts than it was measured on (for a Table 1 planner: 500 of the 1000 test
    # instances it was measured on, the only held-out maps of their origin).
    rows = export_pretrained.heldout_rows(heldout, meta["train_data"], 500, heldout["seed"] + 1)
    o, s, g, demo = rows
    figure = export_pretrained.measure(planner, o, start=s, goal=g, demo_length=demo)
    assert figure["strict_success"] >= stated - 0.015, (name, figure, stated)
    if "table1_success" in heldout:
        assert figure["table1_success"] >= heldout["table1_success"] - 0.015, (name, figure)
    if planner.options:  # it plans with its options as it did when measured
        want = meta["heldout"]["decisions_per_step"]
        assert abs(figure["decisions_per_step"] - want) <= 0.1 * want, (name, figure, want)
    else:
        assert figure["decisions_per_step"] == 1.0


def _connected_random_rows(side: int, maps: int, pairs: int, seed: int):
    """``maps`` fresh random ``side`` x ``side`` maps (0-25% obstacles) with ``pairs`` (start,
    goal) pairs of distinct cells of one connected component each: (obstacles, start, goal)."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    obs, st, go = [], [], []
    for density in np.linspace(0.0, 0.25, maps):
        o = rng.random((side, side)) < density
        label, _ = ndimage.label(~o, structure=np.ones((3, 3)))
        cells = np.argwhere(label == np.bincount(label[label > 0]).argmax())
        i = rng.integers(len(cells), size=pairs)
        j = (i + rng.integers(1, len(cells), size=pairs)) % len(cells)  # another cell
        obs.append(np.broadcast_to(o, (pairs, side, side)))
        st.append(cells[i])
        go.append(cells[j])
    return (
        np.concatenate(obs),
        np.concatenate(st).astype(np.int32),
        np.concatenate(go).astype(np.int32),
    )


def _meets_its_any_map_figures(planner, heldout: dict) -> None:
    """The shipped any-map hierarchy: its figures are stated per side and family (with their
    commands) and totalled, on 1000+ pairs; on fresh random maps of 2x2 clusters it meets its
    smallest random row's figures (or its totals), with no obstacle entered."""
    rows = heldout["rows"]
    assert rows and heldout["pairs"] == sum(r["pairs"] for r in rows) >= 1000, heldout["pairs"]
    for key in ("reached", "length_ratio", "worst_ratio", "hits", "sides", "families", "seeds"):
        assert key in heldout, key
    for r in rows:
        assert {"side", "family", "pairs", "reached", "length_ratio", "worst_ratio", "hits",
                "seed", "run", "command"} <= set(r), r  # fmt: skip
        assert r["command"].startswith("python -m benchmarks.many_queries --quality"), r
    assert heldout["reached"] == pytest.approx(
        sum(r["reached"] * r["pairs"] for r in rows) / heldout["pairs"]
    )
    assert heldout["hits"] == sum(r["hits"] for r in rows) == 0
    assert heldout["families"] == sorted({r["family"] for r in rows})
    random = [r for r in rows if r["family"] == "random"]  # else the totals
    stated = min(random, key=lambda r: r["side"]) if random else heldout
    o, s, g = _connected_random_rows(
        2 * planner.options.clusters.size, 4, 16, heldout["seeds"][0] + 1
    )
    res = vin_jax.plan(planner, o, start=s, goal=g)
    vin_jax.testing.check_paths(res, o, start=s, goal=g)
    assert not res.hit.any(), f"{int(res.hit.sum())} plans entered an obstacle"
    assert res.reached.mean() >= stated["reached"] - 0.015, (res.reached.mean(), stated)
    ratio = res.steps[res.reached].sum() / res.length[res.reached].sum()
    assert ratio <= stated["length_ratio"] + 0.01, (ratio, stated)


def _maze_rows(size: int, maps: int, seed: int):
    """``maps`` fresh perfect mazes of ``size`` (the repo's maze family), one pair each."""
    cfg = families.FAMILIES["maze"](height=size, width=size)
    ds = family_data.build_family_dataset(jax.random.key(seed), cfg, maps, 1)
    return (
        np.asarray(ds.obstacles)[np.asarray(ds.pair_map)],
        np.asarray(ds.start),
        np.asarray(ds.goal),
    )


def _long_horizon_rows(seed: int) -> list[tuple]:
    """Random 32x32 maps (up to 30% obstacles) and perfect mazes of 33 and 65 cells: one
    (obstacles, start, goal) per map size."""
    return [
        export_pretrained.random_rows(32, 0.3, 150, seed),
        _maze_rows(33, 60, seed + 1),
        _maze_rows(65, 20, seed + 2),
    ]


def test_the_gated_planner_can_enter_no_wall_on_any_map():
    """gated32's learned gate, checked on all 512 3x3 obstacle neighbourhoods (all it reads):
    no wall a plan can enter, no free cell closed; as its metadata states."""
    planner = pretrained.load("gated32")
    cert = gate_certificate.wall_certificate(planner.params, planner.model_config)
    assert cert["walls_enterable"] == 0 and cert["free_closed"] == 0, cert
    # The shipped certificate is this one: counts exactly, costs to float32 rounding (XLA may
    # sum in another order on another machine or optimisation level).
    shipped = planner.metadata["wall_certificate"]
    assert cert.pop("enterable_detour_moves") is None  # added after gated32 shipped
    assert set(shipped) == set(cert)
    for key, value in cert.items():
        assert shipped[key] == (
            pytest.approx(value, rel=1e-6) if isinstance(value, float) else value
        )


def test_the_octile_planner_states_its_wall_certificate_under_its_rule():
    """gated32_octile's certificate, recomputed under its rule (no corner cutting, octile
    costs), is the one its metadata states; under the rule its gate closes every free cell's
    way and leaves at most the stated patterns unproved."""
    planner = pretrained.load("gated32_octile")
    assert planner.model_config.rule == (False, "octile")
    cert = gate_certificate.wall_certificate(planner.params, planner.model_config)
    shipped = planner.metadata["wall_certificate"]
    assert set(shipped) == set(cert) and cert["free_closed"] == 0
    for key, value in cert.items():
        assert shipped[key] == (
            pytest.approx(value, rel=1e-6) if isinstance(value, float) else value
        )
    # Under corner cutting the same weights leave no wall enterable: the rule is what the
    # certificate is computed for, not a label.
    cc = dataclasses.replace(planner.model_config, corner_cutting=True, move_cost="unit")
    assert gate_certificate.wall_certificate(planner.params, cc)["walls_enterable"] == 0


def test_the_gated_planner_states_its_horizon_as_an_integer():
    """gated32's metadata: the horizon (an int, what Planner.horizon() reads) and the horizon
    diagnostic's summary under its own key."""
    meta = pretrained.load("gated32").metadata
    assert isinstance(meta["horizon"], int) and meta["horizon"] > 0
    assert meta["horizon_diagnostic"]["horizon"] == meta["horizon"]
    assert {"size", "maps"} <= set(meta["horizon_diagnostic"])
    assert pretrained.load("gated32").horizon() == meta["horizon"]


def test_the_gated_planner_never_enters_an_obstacle_nor_leaves_the_grid():
    """gated32 (issue 28) on fresh random and maze maps: every step a legal move into a free cell,
    no rollout ends on a blocked move, and the mazes meet their stated figure."""
    planner = pretrained.load("gated32")
    for rows in _long_horizon_rows(seed=71):
        o, s, g = rows
        r = vin_jax.plan(planner, o, start=s, goal=g)
        vin_jax.testing.check_paths(r, o, start=s, goal=g)
        assert not r.hit.any(), f"{int(r.hit.sum())} rollouts walked into a wall"
        size = rows[0].shape[-1]
        if size == 65:
            assert r.length.max() > 150  # the 65x65 mazes' paths are long
            stated = planner.metadata["heldout"]["tests"]["maze_65"]["strict_success"]
            strict = r.reached & (r.steps == r.length)
            assert strict.mean() >= stated - 0.05, (strict.mean(), stated)


def test_the_gated_planner_with_constant_costs_is_exactly_bfs_where_its_gate_is_the_map():
    """Its learned costs replaced by 1: on fresh mazes, where its learned gate closes exactly the
    walls (checked here), the gate alone gives shortest paths, every pair. (On random maps two
    rare wall patterns stay open, harmless only at their learned cost: results in RESULTS.md.)"""
    planner = pretrained.load("gated32")
    cfg = dataclasses.replace(planner.model_config, costs="constant")
    for rows in (_maze_rows(33, 60, 73), _maze_rows(65, 20, 74)):
        obs = np.stack([np.zeros_like(rows[0]), rows[0]], -1).astype(np.float32)
        gate = np.asarray(gated_prop.gate_image(planner.params, obs, cfg))
        assert np.array_equal(gate == 0, rows[0])
        r = vin_jax.plan(vin_jax.Planner(cfg, planner.params), rows[0], start=rows[1], goal=rows[2])
        assert r.reached.all() and np.array_equal(r.steps, r.length)
