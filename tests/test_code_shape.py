"""Plain measures of the package's shape (issue 13): no function in src/ over ~80 lines unless a comment says why."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "exocrutch"
MAX_LINES = 80
#: a comment with this text on the line above a longer function (decorators included) says why it stays whole
WHY = "# long:"


def _long_functions() -> list[str]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno] + [d.lineno for d in node.decorator_list])
                length = node.end_lineno - start + 1
                if length > MAX_LINES and not (start >= 2 and WHY in lines[start - 2]):
                    out.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({length} lines)")
    return out


def test_no_function_over_80_lines_without_a_reason():
    assert _long_functions() == []
