"""Point the ROS 2 wheels' exported CMake targets at this venv's Python and numpy headers.

The ros-jazzy-* wheels were built in a manylinux image; their share/*/cmake/*.cmake files
name include folders of that image (/opt/python/cp311-cp311/...), and CMake's generate
step fails on paths that do not exist. Building our own interface package (colcon +
rosidl) needs them to name the real folders. Idempotent; run by `make setup`.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PREFIX = "/opt/python/cp311-cp311"
REPLACEMENTS = {
    f"{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include": numpy.get_include(),
    f"{BUILD_PREFIX}/include/python3.11": sysconfig.get_paths()["include"],
}


def main() -> int:
    share = Path(sys.prefix) / "share"
    changed = 0
    for path in share.glob("*/cmake/*.cmake"):
        text = path.read_text()
        if BUILD_PREFIX not in text:
            continue
        for old, new in REPLACEMENTS.items():
            text = text.replace(old, new)
        path.write_text(text)
        changed += 1
    print(f"relocated {changed} CMake files under {share}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
