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
# The layers, bottom up: a module may import its own layer's modules and those of the layers
# below it, never one above. Every top-level module and subpackage of vin_jax is in exactly one.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),  # types, moves, the option-set protocol, the one rollout engine (like mctx's base)
    ("integrity", "keys", "progress"),  # file checksums, named PRNG streams, progress lines
    ("domains",),  # pure JAX environments and the BFS expert
    ("models", "plotting"),
    ("data",),
    ("evaluation",),
    ("training",),
    ("runs",),
    ("options",),
    ("hierarchy",),
    ("planners",),
    ("pretrained",),
    ("pipelines",),
    ("testing",),
)
SUBPACKAGES = tuple(
    name for layer in LAYERS for name in layer if (ROOT / "vin_jax" / name).is_dir()
)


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


def _shown(path: Path) -> str:
    """``path`` relative to the repository where it is inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _layer_of(module: str) -> int | None:
    """The layer index of ``vin_jax.<name>...``; None for the package root itself."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    for k, layer in enumerate(LAYERS):
        if parts[1] in layer:
            return k
    raise AssertionError(f"{module}: not in any of LAYERS; add it to the list")


def _layer_violations(modules: dict[str, Path] | None = None) -> list[str]:
    bad = []
    for m, path in (modules or _library_modules()).items():
        own = _layer_of(m)
        if own is None:
            continue  # vin_jax/__init__.py: the public API, above every layer
        for target, names, line in _imports(path):
            if not target.startswith("vin_jax"):
                continue
            # ``from vin_jax import models``: the subpackage (the root's names are all modules)
            if target == "vin_jax":
                targets = [f"vin_jax.{n}" for n in names if not n.startswith("__")]
            else:
                targets = [target]
            for target in targets:
                k = _layer_of(target)
                if k is None or k > own:
                    bad.append(
                        f"{_shown(path)}:{line} ({LAYERS[own]}) imports {target}"
                        f" ({'the package root' if k is None else LAYERS[k]})"
                    )
    return bad


def test_every_package_is_in_one_layer():
    names = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    names |= {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    listed = [n for layer in LAYERS for n in layer]
    assert sorted(listed) == sorted(set(listed)), "a name appears in two layers"
    assert names == set(listed)


def test_no_module_imports_a_layer_above_its_own():
    assert _layer_violations() == []


def test_the_layer_check_finds_an_upward_import(tmp_path):
    """The check can fail: a core module importing the planners is reported."""
    fake = tmp_path / "fake.py"  # read as if it were vin_jax.core.fake, never imported
    fake.write_text("from vin_jax.planners import plan\nfrom vin_jax.core import engine\n")
    bad = _layer_violations({"vin_jax.core.fake": fake})
    assert len(bad) == 1 and "imports vin_jax.planners" in bad[0]


def test_domains_are_pure_jax():
    """No Flax, Optax or Orbax below the models."""
    bad = []
    for m, path in _library_modules().items():
        if m.startswith(("vin_jax.domains", "vin_jax.core")):
            for target, _, line in _imports(path):
                if target.split(".")[0] in ("flax", "optax", "orbax"):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert bad == []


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
