"""The layer rule: benchmarks → envs → sim → assets → graspfom; imports point down only.

Inside ``benchmarks``: training-data generation (``benchmarks.datagen``) never imports the sweep engine
(``benchmarks.run``); nothing imports the speed scripts (``benchmarks.speed``); and no module of the
project takes part in an import cycle, typing-only imports under ``TYPE_CHECKING`` included.
"""

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ["graspfom", "assets", "sim", "envs", "benchmarks"]  # bottom to top
#: graspfom may register envs by *string* entry point, which is not an import.
FORBIDDEN_THIRD_PARTY = {"graspfom": {"mujoco", "mink", "gymnasium"}}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imported_modules(path: Path, typing_only: bool = False) -> set[str]:
    """Dotted names of every module ``path`` imports (``from a import b`` gives a and a.b); those under
    ``if TYPE_CHECKING:`` only with ``typing_only``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skip = set() if typing_only else {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                                      and _is_type_checking(node) for child in node.body for n in ast.walk(child)}
    names = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _roots(names: set[str]) -> set[str]:
    return {n.split(".")[0] for n in names}


def _layer_files():
    for layer in LAYERS:
        for path in sorted((ROOT / layer).rglob("*.py")):
            yield layer, path


PROJECT = {_module_name(p): p for _, p in _layer_files()}
IMPORTS = {name: {m for m in _imported_modules(p, typing_only=True) if m in PROJECT} for name, p in PROJECT.items()}


@pytest.mark.parametrize("layer,path", list(_layer_files()), ids=lambda v: str(v).rsplit("/main/", 1)[-1])
def test_imports_point_down(layer, path):
    allowed_above = set(LAYERS[LAYERS.index(layer) + 1 :])
    imported = _roots(_imported_modules(path))
    assert not (imported & allowed_above), f"{path.relative_to(ROOT)} imports a higher layer: {imported & allowed_above}"
    bad = imported & FORBIDDEN_THIRD_PARTY.get(layer, set())
    if layer == "graspfom" and path.name == "registration.py":
        bad -= {"gymnasium"}
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_training_data_generation_never_imports_the_sweep_engine():
    datagen = {n for n in PROJECT if n.startswith("benchmarks.datagen")}
    assert len(datagen) >= 6
    bad = {n: sorted(m for m in IMPORTS[n] if m.startswith("benchmarks.run")) for n in datagen}
    assert not {n: m for n, m in bad.items() if m}, bad


def test_nothing_imports_the_speed_scripts():
    speed = {n for n in PROJECT if n.startswith("benchmarks.speed")}
    assert len(speed) >= 7
    users = {n: sorted(IMPORTS[n] & speed) for n in PROJECT if n not in speed and IMPORTS[n] & speed}
    assert not users, users


def test_no_import_cycles():
    """Depth-first search over the project's module graph; any back edge is a cycle."""
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done
    stack: list[str] = []

    def visit(name: str) -> list[str] | None:
        state[name] = 1
        stack.append(name)
        for dep in sorted(IMPORTS[name]):
            if dep == name or name.startswith(dep + "."):
                continue  # a module importing its own package's __init__ (run first anyway) is no cycle
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep)
                if found:
                    return found
        stack.pop()
        state[name] = 2
        return None

    for name in sorted(PROJECT):
        if name not in state:
            cycle = visit(name)
            assert cycle is None, "import cycle: " + " → ".join(cycle)


@pytest.mark.parametrize("module", ["graspfom", "graspfom.grasp", "sim", "envs", "benchmarks.metrics"])
def test_all_names_resolve(module):
    mod = importlib.import_module(module)
    for name in getattr(mod, "__all__", []):
        assert hasattr(mod, name), f"{module}.__all__ lists {name!r}, which does not exist"
