"""The README's API example runs as written and returns what it says."""

import re
from pathlib import Path

import jax
import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _api_example() -> str:
    text = README.read_text()
    section = text.split("## Using the functional API", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "README: no python block under 'Using the functional API'"
    return match.group(1)


def test_readme_api_example_runs_and_returns_the_shapes_it_claims():
    ns: dict = {}
    exec(compile(_api_example(), "README.md", "exec"), ns)
    out, grads, dist = ns["out"], ns["grads"], ns["dist"]
    assert out.logits.shape == (128, 8)
    assert out.reward.shape == (128, 20, 20)
    assert out.value.shape == (128, 20, 20)
    assert dist.shape == (128, 20, 20)
    # BFS distance 0 exactly at each map's goal.
    goal = np.asarray(ns["maps"].goal)
    np.testing.assert_array_equal(np.asarray(dist)[np.arange(128), goal[:, 0], goal[:, 1]], 0)
    leaves = jax.tree.leaves(grads)
    assert leaves and all(np.all(np.isfinite(np.asarray(g))) for g in leaves)
    assert any(np.any(np.asarray(g) != 0) for g in leaves)
