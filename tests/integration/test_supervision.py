"""Supervision of real node processes: a node given up on after its restarts says what it
last refused; a dead trainer's log, named by `pickcell train`, holds its output; a restarted
recorder's folder is repaired only where it holds a killed recorder's bag."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from pickcell.graph import processes
from pickcell_core.data.bags import BagWriter, pickcell_typestore

from .conftest import BIN, free_domain_id


def test_a_node_given_up_on_after_its_restarts_says_what_it_last_refused(tmp_path):
    """A reward node with a parameter out of range exits 2 at each start: after its one restart
    the GraphError names the node, the restarts and its last ERROR line (the refusal)."""
    graph = processes.Graph(cells=1, actor="expert", domain_id=free_domain_id() + 17, log_dir=tmp_path, restarts=1)
    graph.spawn(0, "reward", ["-p", "lambda1:=500.0"])
    deadline = time.monotonic() + 120
    try:
        with pytest.raises(processes.GraphError) as raised:
            while time.monotonic() < deadline:
                graph.check()
                time.sleep(0.2)
    finally:
        graph.stop()
    first = str(raised.value).splitlines()[0]
    assert first.startswith("node reward of /cell_0 exited with code 2 (started again 1 times); the last it refused or warned of: [ERROR]")
    assert "lambda1" in first, first


def test_the_log_a_dead_trainer_is_named_by_holds_its_output(tmp_path):
    """`pickcell train bc` on a folder without bags: the trainer exits 2, the command names
    its log, and that log holds the trainer's error (it went to our stderr too)."""
    logs = tmp_path / "logs"
    cmd = [str(BIN / "pickcell"), "train", "bc", "--demos", str(tmp_path / "none"), "--out", str(tmp_path / "out")]
    cmd += ["--log-dir", str(logs), "--domain-id", str(free_domain_id() + 19)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and f"the trainer exited with code 2 (its log: {logs / 'trainer.log'})" in proc.stderr, proc.stderr
    log = (logs / "trainer.log").read_text()
    assert "no rosbag2 directory of a whole episode" in log and "no rosbag2 directory of a whole episode" in proc.stderr


def test_a_restarted_recorders_folder_is_repaired_and_one_it_refuses_left_alone(tmp_path, capsys):
    """What the supervisor does before it starts a recorder again: its killed bag repaired with
    the original kept; a folder holding anything else left as it was, with a warning."""
    root = Path(__file__).resolve().parents[2]
    writer = BagWriter(tmp_path / "episode_0001_seed_1", pickcell_typestore([root / "msgs_schema" / "pickcell_interfaces" / "msg"]))
    writer.write("/cell_0/note", "std_msgs/msg/String", 1_000, bytes.fromhex("0001000003000000616200"))
    bag = writer.close()
    (bag / "metadata.yaml").unlink()
    processes.Graph.repair_recorded(tmp_path)
    assert f"repaired {tmp_path / 'episode_0001_seed_1_incomplete'} (its recorder was killed)" in capsys.readouterr().err
    assert (tmp_path / "episode_0001_seed_1.orig" / "episode_0001_seed_1.mcap").is_file()
    stray = tmp_path / "episode_0002_seed_2"
    stray.mkdir()
    (stray / "data.mcap").write_bytes(b"\x89MCAP0\r\n")
    (stray / "notes.md").write_text("mine")
    processes.Graph.repair_recorded(tmp_path)
    assert "warning: bags under" in capsys.readouterr().err and sorted(p.name for p in stray.iterdir()) == ["data.mcap", "notes.md"]
