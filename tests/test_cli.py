"""The pickcell command line, run as a user runs it (a real subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PICKCELL = Path(sys.executable).with_name("pickcell")


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(PICKCELL), *args], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_episode_json(tmp_path):
    proc = run(
        "episode", "--policy", "expert", "--seed", "2", "--mode", "side", "--obs-size", "96", "--json", "--save-frames", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    for key in ("picked", "attempts", "outcomes", "wall_s", "sim_steps"):
        assert key in summary
    assert summary["picked"] >= 41 and summary["obs_size"] == 96
    assert (tmp_path / "first.png").stat().st_size > 1000 and (tmp_path / "last.png").exists()


def test_bad_mode_is_refused_with_the_valid_choices():
    proc = run("episode", "--mode", "top")
    assert proc.returncode != 0
    assert "top" in proc.stderr and "side_top" in proc.stderr


def test_bad_obs_size_is_refused():
    proc = run("episode", "--obs-size", "4")
    assert proc.returncode != 0 and "obs-size" in proc.stderr
