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


def _layout_paths() -> set[str]:
    section = README.read_text().split("## Layout", 1)[1].split("\n## ", 1)[0]
    return {
        p
        for p in re.findall(r"`(vin_jax/[a-z0-9_/]+\.py)`", section)
        if not p.endswith("__init__.py")
    }


def test_readme_layout_table_matches_the_tree():
    root = README.parent
    tree = {
        str(p.relative_to(root))
        for p in (root / "vin_jax").rglob("*.py")
        if p.name != "__init__.py"
    }
    listed = _layout_paths()
    assert sorted(listed - tree) == [], "README lists modules that do not exist"
    assert sorted(tree - listed) == [], "modules missing from README's layout table"


def test_readme_plan_snippet_runs_and_plans_shortest_paths():
    section = README.read_text().split("## Plan on your own map", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 10
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    result, best = ns["result"], ns["best"]
    assert result.reached.all()
    np.testing.assert_array_equal(result.steps, best.steps)
