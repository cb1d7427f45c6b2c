"""The README's API example runs as written and returns what it says."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _api_example() -> str:
    text = README.read_text()
    section = text.split("## Use from JAX", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "README: no python block under 'Use from JAX'"
    return match.group(1)


def test_readme_use_from_jax_example_trains_and_plans_under_jit_and_vmap():
    ns: dict = {}
    exec(compile(_api_example(), "README.md", "exec"), ns)
    result, loss = ns["result"], ns["loss"]
    assert np.isfinite(float(loss))
    assert result.steps.shape == (2, 160) and result.value.shape == (2, 160, 8, 8)
    # The jitted, vmapped core equals vin_jax.plan on the same rows and budget.
    rows = [np.asarray(x) for x in ns["rows"]]
    host = ns["vin_jax"].plan(ns["planner"], rows[0], start=rows[1], goal=rows[2], budget=32)
    np.testing.assert_array_equal(np.asarray(result.steps).reshape(-1), host.steps)
    np.testing.assert_array_equal(np.asarray(result.reached).reshape(-1), host.reached)
    assert float(np.mean(host.reached)) > 0.5  # four short epochs train a planner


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
