"""The project itself: lint, the colcon install, the layers' import direction (core free of ROS)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUFF = Path(sys.executable).with_name("ruff")


def test_ruff_check_passes():
    proc = subprocess.run([str(RUFF), "check", str(ROOT)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# The layers, lowest first: a module may import its own layer and those below, never above.
LAYERS = ("pickcell_core", "pickcell", "pickcell.graph", "pickcell.cli")
ROS_PACKAGES = {"rclpy", "rosidl_runtime_py", "pickcell_interfaces", "sensor_msgs", "std_msgs", "geometry_msgs", "builtin_interfaces"}


def layer(module: str) -> int | None:
    """The layer of a pickcell module (None: not one of ours)."""
    parts = module.split(".")
    if parts[0] == "pickcell_core":
        return 0
    if parts[0] != "pickcell":
        return None
    return {"graph": 2, "cli": 3}.get(parts[1] if len(parts) > 1 else "", 1)


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in the file at ``path`` (``from pickcell import x``: pickcell.x)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: a relative import"
            top = node.module in ("pickcell", "pickcell_core")
            found += [(node.lineno, f"{node.module}.{a.name}" if top else node.module) for a in node.names]
    return found


def test_no_module_imports_a_layer_above_its_own():
    """core -> pickcell (nodes and their support) -> pickcell.graph (processes, bring-up) ->
    pickcell.cli (the command line): an import upwards, e.g. a node that imports the command
    line, or the core anything of ROS, fails here with file and line."""
    upward = []
    for package_dir in (ROOT / "packages" / "pickcell_core" / "pickcell_core", ROOT / "packages" / "pickcell" / "pickcell"):
        for path in sorted(package_dir.rglob("*.py")):
            module = ".".join(path.relative_to(package_dir.parent).with_suffix("").parts)
            here = layer(module)
            for line, name in imported_modules(path):
                there = layer(name)
                if (there is not None and there > here) or (here == 0 and name.split(".")[0] in ROS_PACKAGES):
                    upward.append(f"{path.relative_to(ROOT)}:{line}: {module} ({LAYERS[here]}) imports {name}")
    assert not upward, "imports upwards:\n" + "\n".join(upward)


def test_the_layer_check_sees_an_upward_import():
    assert layer("pickcell.trainer_node") == 1 and layer("pickcell.graph.processes") == 2 and layer("pickcell.cli.app") == 3
    assert layer("pickcell_core.sim.cell") == 0 and layer("numpy") is None


def test_colcon_installed_both_packages_where_ros2_run_looks():
    install = ROOT / "install"
    for pkg in ("pickcell_core", "pickcell"):
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
        assert (install / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
    exe = install / "pickcell" / "lib" / "pickcell" / "pickcell"
    assert exe.is_file() and os.access(exe, os.X_OK)


def test_nothing_loads_pickle():
    for path in ROOT.joinpath("packages").rglob("*.py"):
        text = path.read_text()
        assert "pickle" not in text, path
