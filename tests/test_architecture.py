"""The package's layers import one way: geometry / robot -> fixtures -> distance ->
control -> scenarios -> sim -> experiments (stress, bench, viewer) -> cli."""

from __future__ import annotations

import ast
from pathlib import Path

import vfix

#: Subpackage (or top-level module) -> its layer; a module may import only from layers
#: at or below its own, never from one above.
LAYER = {
    "errors": 0, "_log": 0, "_paths": 0, "_numbers": 0, "_bound_kernel": 0, "_numpy_dot": 0,
    "_kernel_cache": 0, "task_pool": 0, "cli_types": 0,
    "geometry": 1, "robot": 2, "fixtures": 3, "distance": 4, "control": 5, "scenarios": 6,
    "sim": 7, "stress": 8, "bench": 8, "viewer": 8, "cli": 9, "__init__": 10, "__main__": 10,
}  # fmt: skip
PACKAGE = Path(vfix.__file__).parent


def upward_imports(source: str, layer_of_file: str) -> list[str]:
    """The ``vfix.<x>`` imports of ``source`` whose layer is above ``layer_of_file``'s."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "vfix" and len(parts) > 1 and LAYER[parts[1]] > LAYER[layer_of_file]:
                found.append(f"line {node.lineno}: {name}")
    return found


def test_no_module_imports_from_a_layer_above_its_own() -> None:
    bad = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).parts
        layer = rel[0].removesuffix(".py")
        assert layer in LAYER, f"{path}: a new subpackage needs a layer in LAYER"
        if hits := upward_imports(path.read_text(), layer):
            bad["/".join(rel)] = hits
    assert bad == {}


def test_the_check_catches_an_upward_import() -> None:
    assert upward_imports("from vfix.sim.operator import Goal\n", "scenarios") == [
        "line 1: vfix.sim.operator"
    ]
    assert upward_imports("import vfix.fixtures\nfrom vfix.errors import X\n", "control") == []
