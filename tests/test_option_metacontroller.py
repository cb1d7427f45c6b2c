"""The options metacontroller: hand-set 5x5 weights plan exactly over the 24-action model and
score 100% through the option evaluation; training through ``training.train``; the experiment's
flags."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from option_helpers import flat_dataset, random_maps

from vin_jax import training
from vin_jax.core.moves import MOVES
from vin_jax.domains import bfs, gridworld
from vin_jax.models import vin
from vin_jax.options import data as option_data
from vin_jax.options import grid_options as options
from vin_jax.options import rollout as option_rollout
from vin_jax.training import batching

# Compile-bound (small maps, many programs): 50 s optimised, 37 s without most optimisations.
pytestmark = pytest.mark.usefixtures("fast_compiles")


@pytest.fixture(scope="module")
def flat():
    return flat_dataset()


# --- a hand-set metacontroller plans exactly over the 24-action model -----------------------

PENALTY = 1000.0
STAY = options.NUM_ACTIONS  # the extra Q channel: stay in place


def metacontroller_planner(config: vin.VINConfig, obs_shape, prefer_options=False) -> dict:
    """5x5 weights for which V_K(s) = K - 2 d(s) wherever d(s) <= K / 2 (d: BFS distance).

    R = 1/2 at the goal, -1 on free cells, -1 - PENALTY on obstacles (centre taps, and a constant
    hidden channel from a bias). Q channel a reads R(s) + V(s + end_a); an option also pays
    2 R(middle cell): -2 on a free cell, a penalty on an obstacle. Channel 24 stays,
    2 R(s) + V(s): the goal gains 1 per iteration, so a move (-1) falls 2 behind staying at the
    goal and an option (-3) 4: an option is worth exactly its two primitive steps. (An option
    through the goal gains 0 per iteration, less than the goal: no free ride. Off-grid cells
    read R = V = 0, worse than a real path there.) The linear head returns channels 0..23;
    ``prefer_options`` scales the options' by 1.001, so that among tied (positive) maxima the
    greedy action is an option, the lowest-index one: the expert's label."""
    assert config.l_q == 25 and config.num_actions == 24 and config.kernel_size == 5
    params = jax.tree.map(np.zeros_like, vin.init(jax.random.key(0), config, obs_shape))
    params = jax.tree.map(np.array, params)
    goal_ch, obstacle_ch = (1, 2) if config.include_agent else (0, 1)
    params["h"]["kernel"][1, 1, goal_ch, 0] = 1.0
    params["h"]["kernel"][1, 1, obstacle_ch, 1] = 1.0
    params["h"]["bias"][2] = 1.0
    c = config.r_kernel // 2
    params["r"]["kernel"][c, c, :3, 0] = [1.5, -PENALTY, -1.0]
    params["q_r"][2, 2, 0, :] = 1.0
    params["q_r"][2, 2, 0, STAY] = 2.0
    for a, (dr, dc) in enumerate(options.ACTION_OFFSETS.tolist()):
        params["q_v"][2 + dr, 2 + dc, 0, a] = 1.0
    for o, first in enumerate(options.OPTION_MOVES[:, 0].tolist()):
        dr, dc = MOVES[first].tolist()
        params["q_r"][2 + dr, 2 + dc, 0, 8 + o] = 2.0
    params["q_v"][2, 2, 0, STAY] = 1.0
    params["head"]["kernel"][:] = np.eye(25, 24)
    if prefer_options:
        params["head"]["kernel"][8:24, 8:] *= 1.001
    return jax.tree.map(jnp.asarray, params)


def _observations(obstacles, start, goal, include_agent):
    return np.stack(
        [
            np.asarray(gridworld.observation(jnp.asarray(o), s, g, include_agent))
            for o, s, g in zip(obstacles, start, goal, strict=True)
        ]
    )


@pytest.mark.parametrize(
    ("impl", "include_agent"), [("reference", False), ("reference", True), ("fast", False)]
)
def test_hand_set_5x5_metacontroller_is_exact_value_iteration(impl, include_agent):
    size, k = 8, 20
    obstacles, start, goal = random_maps(4, 6, size, 18)
    obs = _observations(obstacles, start, goal, include_agent)
    config = vin.VINConfig(
        k=k,
        l_h=4,
        l_q=25,
        num_actions=24,
        kernel_size=5,
        head="linear",
        include_agent=include_agent,
        impl=impl,
    )
    params = metacontroller_planner(config, obs.shape[1:])
    out = jax.jit(vin.apply, static_argnums=3)(params, obs, start, config)

    is_goal = obs[..., -2] > 0
    reward = np.where(is_goal, 0.5, -1.0) - PENALTY * obstacles
    np.testing.assert_array_equal(out.reward, reward)
    q_ref, v_ref = vin.value_iteration_reference(
        jnp.asarray(reward, jnp.float32), params["q_r"], params["q_v"], k
    )
    np.testing.assert_allclose(out.q, q_ref, atol=1e-3)
    np.testing.assert_allclose(out.policy_logits, np.asarray(q_ref)[..., :24], atol=1e-3)

    checked = 0
    for i in range(len(obstacles)):
        dist = bfs.numpy_bfs(obstacles[i], goal[i])
        optimal = np.asarray(options.optimal_actions(jnp.asarray(obstacles[i]), jnp.asarray(dist)))
        near = ~obstacles[i] & (dist <= k // 2)
        # Exact value iteration over 8 moves + 16 options, each costing its primitive steps.
        np.testing.assert_array_equal(np.asarray(out.value[i])[near], (k - 2 * dist)[near])
        q = np.asarray(out.policy_logits[i])
        for r, c in np.argwhere(~obstacles[i] & (dist >= 1) & (dist <= (k - 2) // 2)):
            # The maximal actions are exactly the optimal ones.
            best = np.isclose(q[r, c], q[r, c].max(), atol=1e-3)
            np.testing.assert_array_equal(best, optimal[r, c], err_msg=str((i, r, c)))
            checked += 1
        # The logits read at the agent's cell.
        np.testing.assert_allclose(out.logits[i], q[start[i][0], start[i][1]], atol=1e-3)
    assert checked > 100


def test_hand_set_metacontroller_through_option_evaluation_scores_100_percent(flat):
    ds = option_data.option_dataset(flat)
    config = vin.VINConfig(
        k=2 * int(ds.length.max()) + 2,
        l_h=4,
        l_q=25,
        num_actions=24,
        kernel_size=5,
        head="linear",
        include_agent=False,
    )
    for prefer_options in (False, True):
        params = metacontroller_planner(config, (7, 7, 2), prefer_options)
        m = option_rollout.evaluate(params, config, ds)
        assert m["strict_success"] == 1.0 and m["loose_success"] == 1.0
        assert m["hit_rate"] == 0.0 and m["optimal_accuracy"] == 1.0
        if prefer_options:  # greedy == the expert: the same decisions, the same option mix
            assert m["label_accuracy"] == 1.0
            frac = option_data.option_summary(ds)["option_label_fraction"]
            assert m["option_fraction"] == pytest.approx(frac) and frac > 0.5
            assert m["decisions_mean"] == pytest.approx(ds.num_samples / ds.num_pairs)
        else:  # ties go to the lowest index: moves only
            assert m["option_fraction"] == 0.0
            assert m["decisions_mean"] == pytest.approx(ds.length.mean())
    # With the agent channel the rollout runs the VIN at every step (not one plan per pair).
    agent = dataclasses.replace(config, include_agent=True)
    params = metacontroller_planner(agent, (7, 7, 3), prefer_options=True)
    pairs = np.arange(0, ds.num_pairs, 4)
    m = option_rollout.evaluate(params, agent, ds, pairs=pairs)
    assert m["pairs"] == len(pairs) and m["strict_success"] == 1.0
    assert m["label_accuracy"] == 1.0 and m["option_fraction"] > 0.5


# --- training -----------------------------------------------------------------------------


def test_training_a_metacontroller_with_the_option_evaluation(flat, tmp_path):
    ds = option_data.option_dataset(flat)
    mc = options.metacontroller_config("5x5", k=8, l_h=16, include_agent=False)
    batcher = batching.Batcher(ds, True, training.TrainConfig(batch_size=8))
    counts = np.bincount(ds.sample_pair, minlength=ds.num_pairs)
    np.testing.assert_array_equal(batcher.arrays["mask"].sum(1), counts)
    tc = training.TrainConfig(batch_size=8, epochs=15, learning_rate=1e-2, eval_pairs=16)
    res = training.train(
        mc, tc, ds, ds, run_dir=tmp_path / "r", progress=False, evaluate_fn=option_rollout.evaluate
    )
    first, last = res.metrics[0], res.metrics[-1]
    assert {"option_fraction", "strict_success", "test_loss", "optimal_accuracy"} <= last.keys()
    assert last["loss"] < 0.5 * first["loss"] and last["test_loss"] < first["test_loss"]
    assert last["optimal_accuracy"] > 0.85 and last["strict_success"] > 0.75


def test_experiment_flags_and_presets():
    from experiments import gridworld_options as exp_mod

    exp, out, resume = exp_mod.parse_args(
        ["--kernels", "5x5", "3x3_dilated", "--k", "6", "--sweep-k", "3", "5", "--l-q", "30"]
    )
    assert exp.kernels == ("5x5", "3x3_dilated") and exp.k == 6 and exp.sweep_k == (3, 5)
    assert str(out) == "runs/gridworld_options/quick" and not resume
    cfg = exp_mod.metacontroller(exp, "3x3_dilated")
    assert (cfg.l_q, cfg.num_actions, cfg.dilation, cfg.resolved_head) == (30, 24, 2, "linear")
    assert exp_mod.PRESETS["paper"].size == 20 and exp_mod.PRESETS["paper"].maps == 5000
    with pytest.raises(ValueError, match="l_q"):
        exp_mod.OptionsExperiment(l_q=8)
    with pytest.raises(SystemExit):
        exp_mod.parse_args(["--kernels", "7x7"])
