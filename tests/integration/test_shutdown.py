"""Stopping the graph: the recorder on SIGTERM/SIGINT (and what `pickcell bag repair`
recovers after a SIGKILL), `pickcell up` on Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node

from pickcell import processes
from pickcell.qos import RESULTS
from pickcell_core.data.bags import is_complete, pickcell_typestore, read_messages
from pickcell_core.episode import run_episode
from pickcell_core.sim.cell import PickingCell
from pickcell_interfaces.msg import PickResult
from pickcell_interfaces.srv import ResetScene

from .conftest import BIN, free_domain_id, spin_until
from .test_graph import ROOT

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_recorder_closes_its_bag_within_2s_of_a_signal_marked_incomplete(tmp_path, sig):
    """SIGTERM/SIGINT: the bag is closed, readable, and marked incomplete (its episode
    did not end); SIGKILL: no metadata.yaml, and `pickcell bag repair` recovers it."""
    domain = free_domain_id() + 3 + int(sig) % 10
    graph = processes.Graph(cells=1, actor="expert", domain_id=domain, log_dir=tmp_path / "logs", record_dir=tmp_path / "bags")
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    results = []
    probe.create_subscription(PickResult, "/cell_0/pick_result", results.append, RESULTS)
    try:
        graph.start()
        client = probe.create_client(ResetScene, "/cell_0/reset_scene")
        spin_until(probe, client.service_is_ready, graph=graph)
        spin_until(
            probe, lambda: any(i.node_name == "recorder" for i in probe.get_subscriptions_info_by_topic("/cell_0/pick_result")), graph=graph
        )
        future = client.call_async(ResetScene.Request(seed=2, mode="side"))
        picks = 5 if sig != signal.SIGKILL else 20  # a killed writer leaves its whole chunks (1 MB: ~13 frames)
        spin_until(probe, lambda: future.done() and len(results) >= picks, 180, graph)
        recorder = graph.find(0, "recorder")
        start = time.monotonic()
        recorder.popen.send_signal(sig)
        recorder.popen.wait(timeout=10)
        assert time.monotonic() - start < 2.0
        cut = tmp_path / "bags" / "cell_0" / "episode_0001_seed_2"
        if sig == signal.SIGKILL:
            assert not (cut / "metadata.yaml").exists()
            repair = subprocess.run([str(BIN / "pickcell"), "bag", "repair", str(tmp_path / "bags")], capture_output=True, text=True)
            assert repair.returncode == 0 and "repaired" in repair.stdout, repair.stderr
        bag = cut.with_name(cut.name + "_incomplete")
        assert not cut.exists() and bag.is_dir() and not is_complete(bag)
        store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
        topics = [t for t, _, _ in read_messages(bag, store)]  # a readable bag
        # all that reached the recorder before the signal (the last result may still be on its way; a
        # killed writer loses the chunk it had not written yet)
        least = (4, 5) if sig != signal.SIGKILL else (1, 10)
        assert topics.count("/cell_0/pick_result") >= least[0] and topics.count("/cell_0/camera/color/image_raw") >= least[1]
    finally:
        graph.stop()
        probe.destroy_node()
        rclpy.try_shutdown()


def test_ctrl_c_stops_pickcell_up_and_every_node(tmp_path):
    proc = subprocess.Popen(
        [str(BIN / "pickcell"), "up", "--episodes", "5", "--log-dir", str(tmp_path), "--domain-id", str(free_domain_id() + 20)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = proc.stdout.readline()  # the first episode's summary
    assert "picked" in first
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err
    logs = sorted(p.name for p in tmp_path.glob("cell_0_*.log"))
    assert logs == ["cell_0_camera.log", "cell_0_executor.log", "cell_0_expert.log", "cell_0_reward.log"]
    alive = subprocess.run(["pgrep", "-f", f"{ROOT}/params/"], capture_output=True, text=True).stdout.split()
    assert not alive, alive


def _node_pid(domain: int, name: str) -> int | None:
    """The pid of the node process ``name`` running on ROS domain ``domain``, if any."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd, env = (entry / "cmdline").read_bytes().split(b"\0"), (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if len(cmd) > 1 and cmd[1].endswith(f"/bin/{name}".encode()) and f"ROS_DOMAIN_ID={domain}".encode() in env:
            return int(entry.name)
    return None


def test_pickcell_up_restarts_a_killed_node_and_every_episode_scores_as_undisturbed(tmp_path):
    """SIGKILL of the executor (episode 1), the expert (episode 2), the executor again between
    episodes 2 and 3 (as the next reset goes out) and the camera (episode 3): each is started
    again, an episode whose world died starts over with its seed, and the three summaries and
    recorded bags are those of undisturbed episodes."""
    domain = free_domain_id() + 25
    cmd = [str(BIN / "pickcell"), "up", "--episodes", "3", "--json", "--record", str(tmp_path / "bags")]
    proc = subprocess.Popen(
        [*cmd, "--log-dir", str(tmp_path / "logs"), "--domain-id", str(domain)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    bags = tmp_path / "bags" / "cell_0"
    # (victim, killed after s, a summary follows)
    plan = (("executor", 4.0, True), ("expert", 4.0, True), ("executor", 0.0, False), ("camera", 4.0, True))
    try:
        deadline = time.monotonic() + 300
        while not list(bags.glob("episode_0001_seed_0*")):  # episode 1 runs
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        summaries = []
        for victim, after_s, ends in plan:
            time.sleep(after_s)
            pid = _node_pid(domain, victim)
            assert pid is not None, victim
            os.kill(pid, signal.SIGKILL)
            if ends:
                line = proc.stdout.readline()
                assert line, f"pickcell up exited after {victim} was killed: {proc.communicate(timeout=60)[1][-3000:]}"
                summaries.append(json.loads(line))
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    for victim in ("executor", "expert", "camera"):
        assert f"restarted {victim} of /cell_0" in err
    assert "restarted executor of /cell_0 (exit code -9; restart 2 of 3)" in err
    cell = PickingCell()
    for seed, s in enumerate(summaries):
        local = run_episode(cell, "expert", seed, "side")
        assert s["seed"] == seed and [a["pixel"] for a in s["per_attempt"]] == [a["pixel"] for a in local["per_attempt"]]
        assert s["picked"] == local["picked"]
        whole = [b for b in bags.iterdir() if b.name.endswith(f"_seed_{seed}") and is_complete(b)]
        assert len(whole) == 1, sorted(b.name for b in bags.iterdir())
        store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
        picks = [m for t, _, m in read_messages(whole[0], store) if t == "/cell_0/pick_result"]
        assert [[p.row, p.col] for p in picks] == [a["pixel"] for a in local["per_attempt"]]
    cell.close()
    assert any(not is_complete(b) for b in bags.iterdir())  # the episode the executor's death cut
