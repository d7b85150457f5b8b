"""Make the venv see the colcon workspace in install/ without sourcing anything.

Writes a small module and a .pth file that imports it at every interpreter start. The
module puts each installed package's Python folder on sys.path, its lib/ folder on
LD_LIBRARY_PATH (the ROS wheels' own bootstrapper, whose .pth sorts after ours, then
re-executes Python with it, so the generated interface libraries load) and its prefix
on AMENT_PREFIX_PATH: what `source install/setup.bash` does on a ROS install.
Idempotent.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

MODULE = "pickcell_workspace_paths"
SOURCE = '''"""Written by pickcell's tools/link_workspace.py: the colcon workspace {install}."""
import glob
import os
import sys

INSTALL = {install!r}


def _prepend(name, values):
    old = [x for x in os.environ.get(name, "").split(os.pathsep) if x]
    os.environ[name] = os.pathsep.join(dict.fromkeys(values + old))


sys.path.extend(d for d in sorted(glob.glob(INSTALL + "/*/lib/python3*/site-packages")) if d not in sys.path)
_prepend("LD_LIBRARY_PATH", sorted(glob.glob(INSTALL + "/*/lib")))
_prepend("AMENT_PREFIX_PATH", sorted(d for d in glob.glob(INSTALL + "/*") if os.path.isdir(d + "/share")) + [sys.prefix])
'''


def main() -> int:
    install = Path(sys.argv[1] if len(sys.argv) > 1 else "install").resolve()
    site = Path(sysconfig.get_paths()["purelib"])
    (site / f"{MODULE}.py").write_text(SOURCE.format(install=str(install)))
    (site / "pickcell_workspace.pth").write_text(f"import {MODULE}\n")
    print(f"{site / 'pickcell_workspace.pth'} -> {install}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
