"""The project itself: lint, the colcon install, and core's independence from ROS."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUFF = Path(sys.executable).with_name("ruff")


def test_ruff_check_passes():
    proc = subprocess.run([str(RUFF), "check", str(ROOT)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_core_never_imports_rclpy():
    for path in (ROOT / "packages" / "pickcell_core").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.split(".")[0] == "rclpy" for n in names), path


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
