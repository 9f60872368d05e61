"""Size bars of issue 38 on the packages that meet them: no class over 400 lines, no
function over 80, and the solver's orchestration module at most 700 lines."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "gustctrl"
# the packages split so far; the others still hold longer functions (see issue 38)
CHECKED = ("flow", "plant")


def _long_definitions(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            n = node.end_lineno - node.lineno + 1
            limit = 400 if isinstance(node, ast.ClassDef) else 80
            if n > limit:
                out.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name} "
                           f"({n} lines > {limit})")
    return out


@pytest.mark.parametrize("package", CHECKED)
def test_no_class_over_400_lines_nor_function_over_80(package):
    long = [d for p in sorted((PACKAGE / package).rglob("*.py")) for d in _long_definitions(p)]
    assert long == []


def test_the_solver_module_keeps_only_the_orchestration():
    assert len((PACKAGE / "flow" / "solver.py").read_text().splitlines()) <= 700
