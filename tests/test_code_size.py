"""Size bars of issue 38: no class over 400 lines anywhere in the package, no function
over 80 outside the command line (gustctrl/cli), and the solver's orchestration module
at most 700 lines."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "gustctrl"
#: Definitions allowed over the bar, by "path:name" (none).
EXEMPT: set[str] = set()


def _long_definitions(path: Path, functions: bool, root: Path = PACKAGE.parent) -> list[str]:
    out = []
    where = path.relative_to(root).as_posix()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            is_class = isinstance(node, ast.ClassDef)
            if not (is_class or functions) or f"{where}:{node.name}" in EXEMPT:
                continue
            n = node.end_lineno - node.lineno + 1
            limit = 400 if is_class else 80
            if n > limit:
                out.append(f"{where}:{node.lineno} {node.name} ({n} lines > {limit})")
    return out


def test_no_class_over_400_lines_nor_function_over_80_outside_the_cli():
    long = [d for p in sorted(PACKAGE.rglob("*.py"))
            for d in _long_definitions(p, functions=PACKAGE / "cli" not in p.parents)]
    assert long == []


def test_the_bar_would_catch_a_long_function(tmp_path):
    # the check itself can fail: an 81-line function is reported
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    path = tmp_path / "probe.py"
    path.write_text(f"def probe():\n{body}\n")
    assert _long_definitions(path, True, tmp_path) == ["probe.py:1 probe (81 lines > 80)"]
    assert _long_definitions(path, False, tmp_path) == []


def test_the_solver_module_keeps_only_the_orchestration():
    assert len((PACKAGE / "flow" / "solver.py").read_text().splitlines()) <= 700
