"""vin_jax.evaluation.metrics on hand-made rollouts: each figure worked out by hand."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vin_jax import evaluation
from vin_jax.evaluation import metrics

# Five pairs: strict; loose only (6 <= 2 x 4); too long (9 > 2 x 4); not reached; a long strict one.
REACHED = np.array([True, True, True, False, True])
STEPS = np.array([3, 6, 9, 2, 17])
LENGTH = np.array([3, 4, 4, 2, 17])


def test_strict_is_exactly_the_bfs_length_and_loose_within_twice_each_pairs_own():
    np.testing.assert_array_equal(
        metrics.strict(REACHED, STEPS, LENGTH), [True, False, False, False, True]
    )
    np.testing.assert_array_equal(
        metrics.loose(REACHED, STEPS, LENGTH), [True, True, False, False, True]
    )
    # Each pair's own length: a short pair's 9 moves do not pass on a long pair's budget.
    np.testing.assert_array_equal(
        metrics.loose(np.array([True, True]), np.array([9, 9]), np.array([4, 17])), [False, True]
    )


def test_summarize_by_hand():
    m = metrics.summarize(REACHED, STEPS, LENGTH, hit=np.array([0, 0, 0, 1, 0], bool))
    assert m["pairs"] == 5
    assert m["strict_success"] == pytest.approx(2 / 5)
    assert m["loose_success"] == pytest.approx(3 / 5)
    assert m["hit_rate"] == pytest.approx(1 / 5)
    assert m["length_ratio"] == pytest.approx((1 + 6 / 4 + 1) / 3)  # over loose successes
    bins = m["strict_by_length"]
    assert list(bins) == ["1-3", "4-7", "8-11", "12-15", "16+"]
    assert bins["1-3"] == {"pairs": 2, "strict_success": 0.5}
    assert bins["4-7"] == {"pairs": 2, "strict_success": 0.0}
    assert bins["8-11"]["pairs"] == 0 and np.isnan(bins["8-11"]["strict_success"])
    assert bins["16+"] == {"pairs": 1, "strict_success": 1.0}
    assert "option_fraction" not in m and "hit_rate" not in metrics.summarize(*_rows())


def _rows():
    return REACHED, STEPS, LENGTH


def test_length_bins_and_custom_edges():
    assert metrics.length_bins((1, 16)) == [("1-15", 1, 16), ("16+", 16, np.inf)]
    m = metrics.summarize(REACHED, STEPS, LENGTH, bins=(1, 16))
    assert m["strict_by_length"]["1-15"] == {"pairs": 4, "strict_success": 0.25}


def test_option_fraction_and_decisions_per_step():
    decisions = np.array([2, 5, 9, 1, 10])  # the first pair: a move and an option (3 steps)
    options = np.array([1, 1, 0, 0, 7])
    m = metrics.summarize(REACHED, STEPS, LENGTH, decisions=decisions, options=options)
    assert m["option_fraction"] == pytest.approx(9 / 27)
    assert m["option_fraction_strict"] == pytest.approx(8 / 12)  # pairs 0 and 4
    assert m["decisions_per_step"] == pytest.approx(12 / 20)
    assert m["decisions_mean"] == pytest.approx(27 / 5)
    assert metrics.decisions_per_step(decisions, STEPS) == pytest.approx(27 / 37)
    assert metrics.option_fraction(np.zeros(3, int), np.zeros(3, int)) == 0.0
    with pytest.raises(ValueError, match="decisions, options"):
        metrics.summarize(REACHED, STEPS, LENGTH, decisions=decisions)


def test_demo_success_is_relative_to_the_demonstration():
    # Table 1: within 2 * (D + 1) - 1 moves of the demonstration's length D.
    ok = metrics.demo_success(
        np.array([True, True, False]), np.array([9, 10, 1]), np.array([4, 4, 4])
    )
    np.testing.assert_array_equal(ok, [True, False, False])


def test_a_pair_shorter_than_its_bfs_length_is_refused():
    with pytest.raises(ValueError, match="pair 1 reached its goal in 2 moves, fewer than"):
        metrics.summarize(np.array([True, True]), np.array([3, 2]), np.array([3, 3]))
    with pytest.raises(ValueError, match="one shape"):
        metrics.summarize(REACHED, STEPS[:3], LENGTH)
    with pytest.raises(ValueError, match="reached: expected bool"):
        metrics.summarize(STEPS, STEPS, LENGTH)
    with pytest.raises(ValueError, match="length: expected BFS lengths >= 1"):
        metrics.summarize(np.array([False]), np.array([0]), np.array([0]))


def test_no_pairs_give_nan_not_an_error():
    e = np.zeros(0, int)
    m = metrics.summarize(np.zeros(0, bool), e, e)
    assert m["pairs"] == 0 and np.isnan(m["strict_success"]) and np.isnan(m["length_ratio"])


def test_per_pair_metrics_run_under_jit_and_vmap():
    f = jax.jit(jax.vmap(metrics.strict))
    np.testing.assert_array_equal(
        f(jnp.asarray(REACHED), jnp.asarray(STEPS), jnp.asarray(LENGTH)),
        metrics.strict(REACHED, STEPS, LENGTH),
    )
    g = jax.jit(metrics.loose)
    np.testing.assert_array_equal(
        g(jnp.asarray(REACHED), jnp.asarray(STEPS), jnp.asarray(LENGTH)),
        metrics.loose(REACHED, STEPS, LENGTH),
    )


def test_rollout_summaries_are_the_metrics_modules():
    # evaluation.summarize and the options' summarize give the metrics module's figures.
    ro = types.SimpleNamespace(steps=STEPS, reached=REACHED, hit=~REACHED)
    m = evaluation.score_rollouts(ro, LENGTH)
    np.testing.assert_array_equal(m.strict, metrics.strict(REACHED, STEPS, LENGTH))
    # assert_equal: the empty bins' NaN count as equal.
    np.testing.assert_equal(
        evaluation.summarize(m), metrics.summarize(REACHED, STEPS, LENGTH, hit=~REACHED)
    )
