"""Make the venv see the colcon workspace in install/ without sourcing anything.

Writes a .pth file that, at every interpreter start, puts each installed package's
Python folder on sys.path, its lib/ folder on LD_LIBRARY_PATH (the ROS wheels' own
bootstrapper then re-executes Python with it, so the generated interface libraries
load) and its prefix on AMENT_PREFIX_PATH -- what `source install/setup.bash` does on a
ROS install. It sorts before ros_wheels_bootstrapper.pth, so it runs first. Idempotent.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

PTH_NAME = "pickcell_workspace.pth"
TEMPLATE = (
    "import os, sys, glob; "
    "_p = {install!r}; "
    "_py = sorted(glob.glob(_p + '/*/lib/python3*/site-packages')); "
    "sys.path.extend(d for d in _py if d not in sys.path); "
    "_old = lambda k: [x for x in os.environ.get(k, '').split(os.pathsep) if x]; "
    "_add = lambda k, v: os.environ.__setitem__(k, os.pathsep.join(dict.fromkeys(v + _old(k)))); "
    "_add('LD_LIBRARY_PATH', sorted(glob.glob(_p + '/*/lib'))); "
    "_add('AMENT_PREFIX_PATH', sorted(d for d in glob.glob(_p + '/*') if os.path.isdir(d + '/share')) + [sys.prefix])\n"
)


def main() -> int:
    install = Path(sys.argv[1] if len(sys.argv) > 1 else "install").resolve()
    site = Path(sysconfig.get_paths()["purelib"])
    (site / PTH_NAME).write_text(TEMPLATE.format(install=str(install)))
    print(f"{site / PTH_NAME} -> {install}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
