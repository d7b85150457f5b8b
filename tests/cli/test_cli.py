"""The pickcell command line, run as a user runs it (a real subprocess)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pickcell_core.data.bags import BagWriter, pickcell_typestore

PICKCELL = Path(sys.executable).with_name("pickcell")
ROOT = Path(__file__).resolve().parents[2]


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


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    """The only line of a refusal (stderr, less pybullet's banner): 'error: ...', no traceback."""
    lines = [line for line in proc.stderr.splitlines() if line.strip() and not line.startswith("pybullet build time")]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


def test_bag_repair_refuses_what_is_not_a_killed_recorders_bag_and_keeps_the_original_of_one(tmp_path, pick_bag, not_a_bag, digest):
    """Random bytes named data.mcap beside keep_me.txt and notes.md: one line, exit 1, every byte
    kept; a symbolic link loop and a killed bag whose pick is off its frame (pixel 60000): one
    line, exit 1; a killed recorder's bag: repaired beside its original, which keeps every byte."""
    hostile = not_a_bag
    before = digest(tmp_path)
    proc = run("bag", "repair", str(hostile))
    assert proc.returncode == 1 and "keep_me.txt, notes.md; nothing was changed" in _one_error_line(proc)
    assert digest(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["hostile"]
    loop = tmp_path / "loop"
    loop.mkdir()
    (loop / "loop.mcap").symlink_to("loop.mcap")
    proc = run("bag", "repair", str(loop))
    assert proc.returncode == 1 and "loop.mcap is not a regular file" in _one_error_line(proc)
    assert digest(tmp_path) == before
    off_frame = pick_bag(tmp_path / "off_frame", (60000, 3), killed=True)
    before = digest(tmp_path)
    proc = run("bag", "repair", str(off_frame))
    assert proc.returncode == 1 and "chose pixel (60000, 3), outside its 8 x 8 px frame" in _one_error_line(proc)
    assert digest(tmp_path) == before
    shutil.rmtree(off_frame)
    (tmp_path / "self").symlink_to("self")
    proc = run("bag", "repair", str(tmp_path / "self"))
    assert proc.returncode == 2 and "is not a directory" in _one_error_line(proc)
    for folder in (hostile, loop):
        shutil.rmtree(folder)
    (tmp_path / "self").unlink()
    writer = BagWriter(tmp_path / "episode_0001_seed_1", pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"]))
    writer.write("/cell_0/note", "std_msgs/msg/String", 1_000, bytes.fromhex("0001000003000000616200"))  # CDR of String "ab"
    bag = writer.close()
    (bag / "metadata.yaml").unlink()  # as a killed recorder leaves it: no metadata.yaml, the file cut
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-100])
    killed = digest(tmp_path)
    proc = run("bag", "repair", str(tmp_path))
    assert proc.returncode == 0 and f"repaired {tmp_path / 'episode_0001_seed_1_incomplete'}" in proc.stdout, proc.stderr
    original = tmp_path / "episode_0001_seed_1.orig"
    assert {f"episode_0001_seed_1/{k}": v for k, v in digest(original).items()} == killed
    assert (tmp_path / "episode_0001_seed_1_incomplete" / "metadata.yaml").is_file()
