"""Issue 21, must-show 1: thin nodes over a tested core. No node file (a module at the top of
``pickcell/``: the nodes and their support) over 250 lines, no function or method in
``packages/`` over 60 lines (from its ``def`` to its last line, decorators not counted), and
the core's unit tests (``tests/unit/core``) import nothing of ROS nor of ``pickcell``."""

from __future__ import annotations

import ast
from pathlib import Path

from test_project import ROS_PACKAGES, imported_modules, layer

ROOT = Path(__file__).resolve().parents[2]
NODES = ROOT / "packages" / "pickcell" / "pickcell"
MAX_FILE_LINES = 250
MAX_FUNCTION_LINES = 60


def long_functions(tree: ast.AST, most: int = MAX_FUNCTION_LINES) -> list[tuple[int, str, int]]:
    """(line, name, lines) of every function or method in ``tree`` longer than ``most`` lines."""
    return [
        (node.lineno, node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno - node.lineno + 1 > most
    ]


def ros_imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path`` of ROS (rclpy, *_msgs, the interfaces ...) or of pickcell."""
    return [
        (line, name)
        for line, name in imported_modules(path)
        if name.split(".")[0] in ROS_PACKAGES or name.split(".")[0].endswith("_msgs") or (layer(name) or 0) > 0
    ]


def test_no_node_file_is_over_250_lines():
    over = []
    for path in sorted(NODES.glob("*.py")):
        lines = len(path.read_text().splitlines())
        if lines > MAX_FILE_LINES:
            over.append(f"{path.relative_to(ROOT)}:1: {lines} lines")
    assert not over, f"node files over {MAX_FILE_LINES} lines:\n" + "\n".join(over)


def test_no_function_is_over_60_lines():
    over = []
    for path in sorted((ROOT / "packages").rglob("*.py")):
        for line, name, lines in long_functions(ast.parse(path.read_text())):
            over.append(f"{path.relative_to(ROOT)}:{line}: {name}() {lines} lines")
    assert not over, f"functions over {MAX_FUNCTION_LINES} lines (def to end):\n" + "\n".join(over)


def test_the_core_unit_tests_import_nothing_of_ros():
    found = []
    for path in sorted((ROOT / "tests" / "unit" / "core").rglob("*.py")):
        found += [f"{path.relative_to(ROOT)}:{line}: imports {name}" for line, name in ros_imports(path)]
    assert not found, "the core's unit tests import ROS or pickcell:\n" + "\n".join(found)


def test_the_checks_see_what_they_look_for(tmp_path):
    """The checks themselves: a decorated function is counted from its def, a nested method
    is seen; each kind of ROS import is found, and none of the core's."""
    body = "\n".join(f"        x = {i}" for i in range(59))
    source = f"@decorator\n@another\ndef short():\n    pass\n\n\nclass A:\n    def method(self):\n{body}\n        return x\n"
    assert long_functions(ast.parse(source)) == [(8, "method", 61)]
    assert long_functions(ast.parse(source), most=61) == []
    module = tmp_path / "test_x.py"
    module.write_text(
        "import rclpy\nfrom std_msgs.msg import Header\nfrom pickcell_interfaces.msg import Weights\nfrom pickcell import weights\n"
        "import pickcell.params\nfrom pickcell_core.learning import weights_transfer\nimport numpy\n\n\ndef f():\n    import tf2_msgs\n"
    )
    assert [line for line, _ in ros_imports(module)] == [1, 2, 3, 4, 5, 11]
