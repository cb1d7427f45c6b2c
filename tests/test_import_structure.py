"""The package's import structure: no cycles, the layers the paper's architecture implies, and
experiments written against the public surface only.

Read from the source with ``ast`` (every import, module level or inside a function), so a lazy
import cannot hide a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vin_jax"
SUBPACKAGES = (
    "data", "domains", "evaluation", "hierarchy", "models", "options", "pipelines", "training",
)  # fmt: skip


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module imported from, names, line) for every import statement in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                out.append((a.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, [a.name for a in node.names], node.lineno))
    return out


def _library_modules() -> dict[str, Path]:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _edges() -> dict[str, set[str]]:
    """Module -> the vin_jax modules it imports (``from pkg import submodule`` counts as the
    submodule; ``from pkg import name`` as the package)."""
    mods = _library_modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for target, names, _ in _imports(path):
            if not target.startswith("vin_jax"):
                continue
            hit = False
            for n in names:
                if f"{target}.{n}" in mods:
                    graph[m].add(f"{target}.{n}")
                    hit = True
            if not hit or any(f"{target}.{n}" not in mods for n in names):
                graph[m].add(target)
    # Importing a package runs its __init__, which imports what it re-exports; a module inside
    # a package also runs every parent package's __init__.
    for m in list(graph):
        graph[m].discard(m)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if v == "vin_jax" or u.startswith(v + "."):
                continue  # a module's own parent packages: initialised before it, not a cycle
            if state.get(v) == 1:
                return stack[stack.index(v) :] + [v]
            if state.get(v) is None:
                found = visit(v)
                if found:
                    return found
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if state.get(u) is None:
            found = visit(u)
            if found:
                return found
    return None


def test_the_library_has_no_import_cycle():
    assert _cycle(_edges()) is None, " -> ".join(_cycle(_edges()))


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def _layer_violations(source: str, forbidden: tuple[str, ...]) -> list[str]:
    bad = []
    for m, path in _library_modules().items():
        if not m.startswith(f"vin_jax.{source}"):
            continue
        for target, _, line in _imports(path):
            if any(target == f or target.startswith(f + ".") for f in forbidden):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    return bad


def test_domains_are_pure_jax():
    forbidden = tuple(f"vin_jax.{p}" for p in SUBPACKAGES if p != "domains") + (
        "vin_jax.plotting",
        "flax",
        "optax",
        "orbax",
    )
    assert _layer_violations("domains", forbidden) == []


def test_models_do_not_import_training_data_or_evaluation():
    forbidden = tuple(
        f"vin_jax.{p}" for p in ("training", "evaluation", "data", "options", "hierarchy")
    )
    assert _layer_violations("models", forbidden) == []


def test_data_does_not_import_training():
    assert _layer_violations("data", ("vin_jax.training",)) == []


def test_no_private_name_is_imported_from_another_module():
    bad = []
    for _m, path in _library_modules().items():
        for target, names, line in _imports(path):
            if not target.startswith("vin_jax"):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}.{n}")
        bad += _private_attribute_uses(path)
    assert bad == []


def _private_attribute_uses(path: Path) -> list[str]:
    """``alias._name`` where ``alias`` is a vin_jax module imported into this file."""
    tree = ast.parse(path.read_text())
    aliases = set()
    mods = _library_modules()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vin_jax"):
            for a in node.names:
                if f"{node.module}.{a.name}" in mods:
                    aliases.add(a.asname or a.name)
    return [
        f"{path.relative_to(ROOT)}:{node.lineno} uses {node.value.id}.{node.attr}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id in aliases
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
    ]


def test_experiments_and_benchmarks_import_only_the_public_surface():
    """``import vin_jax`` or ``from vin_jax[.subpackage] import public_name``: never a module path
    below a subpackage, never a private name."""
    bad = []
    for folder in ("experiments", "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            for target, names, line in _imports(path):
                if not target.startswith("vin_jax"):
                    continue
                parts = target.split(".")
                ok_target = len(parts) == 1 or (
                    len(parts) == 2 and parts[1] in SUBPACKAGES + ("plotting",)
                )
                private = [n for n in names if n.startswith("_")]
                if not ok_target or private:
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {target} {names}")
    assert bad == []


def test_the_library_does_no_application_work():
    """No argparse, no matplotlib backend switch, no writes to stderr from library code."""
    bad = []
    for _m, path in _library_modules().items():
        text = path.read_text()
        for needle in ("import argparse", "matplotlib.use(", "sys.stderr"):
            if needle in text:
                bad.append(f"{path.relative_to(ROOT)}: {needle}")
    assert bad == []


def test_experiments_compute_nothing_with_jax():
    """Experiments are flags, presets and reports over the library's pipelines: no ``jnp``,
    ``jit``, ``vmap`` or ``lax`` in them (names, attributes or imports)."""
    banned = {"jnp", "jit", "vmap", "lax", "pmap", "scan"}
    bad = []
    for path in (ROOT / "experiments").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            name = getattr(node, "id", None) or getattr(node, "attr", None)
            if isinstance(node, ast.Name | ast.Attribute) and name in banned:
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} uses {name}")
            if isinstance(node, ast.ImportFrom | ast.Import):
                mods = [getattr(node, "module", None) or ""] + [a.name for a in node.names]
                if any(m.startswith(("jax.numpy", "jax.lax")) for m in mods):
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {mods}")
    assert bad == []


def test_experiments_stay_thin():
    """Issue 31: the experiments package is flags, presets and reports, under 2,800 lines in all
    (the pipelines are the library's, in vin_jax.pipelines)."""
    lines = sum(len(p.read_text().splitlines()) for p in (ROOT / "experiments").rglob("*.py"))
    assert lines < 2800, lines
