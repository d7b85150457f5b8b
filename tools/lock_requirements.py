"""Pin every dependency of requirements.txt, transitive ones included, in that one file.

Keeps the hand-written part above LOCK_MARKER (the direct dependencies, pinned) and
rewrites what follows it: every other distribution pip resolves for them, pinned to
the resolved version (pip's --dry-run --report). Run after changing a direct pin:

    .venv/bin/python tools/lock_requirements.py
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

LOCK_MARKER = "# --- pinned by tools/lock_requirements.py: everything the above pulls in ---"
REQUIREMENTS = Path(__file__).resolve().parents[1] / "requirements.txt"


def canonical(name: str) -> str:
    """PEP 503 normalised project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def main() -> int:
    direct_text = REQUIREMENTS.read_text().split(LOCK_MARKER)[0].rstrip() + "\n"
    direct = {
        canonical(re.split(r"[\[=<>~ ]", line, maxsplit=1)[0]) for line in direct_text.splitlines() if line and not line.startswith("#")
    }
    with tempfile.TemporaryDirectory() as tmp:
        only_direct = Path(tmp) / "direct.txt"
        only_direct.write_text(direct_text)
        report = Path(tmp) / "report.json"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "install",
                "--dry-run",
                "--ignore-installed",
                "--quiet",
                "--report",
                str(report),
                "-r",
                str(only_direct),
            ],
            check=True,
        )
        resolved = json.loads(report.read_text())["install"]
    pins = sorted(
        f"{i['metadata']['name']}=={i['metadata']['version']}" for i in resolved if canonical(i["metadata"]["name"]) not in direct
    )
    REQUIREMENTS.write_text(direct_text + "\n" + LOCK_MARKER + "\n" + "\n".join(pins) + "\n")
    print(f"{REQUIREMENTS}: {len(direct)} direct and {len(pins)} further pins")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
