"""Every public function of the library says what it takes and what it gives: a Google-style
``Args:`` section when it has parameters and a ``Returns:`` (or ``Yields:``) section when it
returns a value (shapes in the text, as ``bool[B, H, W]``), as mctx's functions do."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "vin_jax"


def _returns_value(fn: ast.FunctionDef) -> bool:
    """True if ``fn`` (not its nested functions) returns something other than None."""

    def walk(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            yield child
            yield from walk(child)

    for node in walk(fn):
        if isinstance(node, ast.Return) and node.value is not None:
            if not (isinstance(node.value, ast.Constant) and node.value.value is None):
                return True
    return False


def _is_generator(fn: ast.FunctionDef) -> bool:
    return any(isinstance(n, (ast.Yield, ast.YieldFrom)) for n in ast.walk(fn))


def _params(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return [n for n in names if n not in ("self", "cls")]


def _public_functions(tree: ast.Module):
    """(qualified name, node) of the module's public functions and the public methods of its
    public classes (properties and dunders aside)."""
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
            yield node.name, node
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if not isinstance(item, ast.FunctionDef) or item.name.startswith("_"):
                    continue
                decorators = {getattr(d, "id", getattr(d, "attr", "")) for d in item.decorator_list}
                if decorators & {"property", "setter", "cached_property"}:
                    continue
                yield f"{node.name}.{item.name}", item


def missing_sections(source: str) -> list[str]:
    """The public functions of ``source`` (a module's text) whose docstring lacks a section the
    rule asks for, as ``"name: Args"`` / ``"name: Returns"``."""
    out = []
    for name, fn in _public_functions(ast.parse(source)):
        doc = ast.get_docstring(fn) or ""
        if _params(fn) and "Args:" not in doc:
            out.append(f"{name}: Args")
        if _is_generator(fn):
            if "Yields:" not in doc:
                out.append(f"{name}: Yields")
        elif _returns_value(fn) and "Returns:" not in doc:
            out.append(f"{name}: Returns")
    return out


def _modules():
    """Every module of the package."""
    return sorted(ROOT.rglob("*.py"))


@pytest.mark.parametrize("path", list(_modules()), ids=lambda p: str(p.relative_to(ROOT)))
def test_public_functions_have_args_and_returns_sections(path):
    missing = missing_sections(path.read_text())
    assert not missing, f"{path.relative_to(ROOT)}: " + ", ".join(missing)


def test_the_rule_can_fail():
    source = '''
def plan(obstacles, goal):
    """Plan."""
    return obstacles

def documented(obstacles):
    """Plan.

    Args:
      obstacles: bool[H, W].

    Returns:
      bool[H, W].
    """
    return obstacles

def side_effect(path):
    """Write.

    Args:
      path: where.
    """
    return None

def _private(x):
    return x

class Thing:
    def method(self, x):
        """Do."""
        return x

    @property
    def size(self):
        return 1
'''
    assert missing_sections(source) == [
        "plan: Args", "plan: Returns", "Thing.method: Args", "Thing.method: Returns"
    ]  # fmt: skip
