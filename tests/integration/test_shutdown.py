"""Stopping the graph and losing nodes: the recorder on SIGTERM/SIGINT (and what `pickcell bag
repair` recovers after a SIGKILL), `pickcell up` on Ctrl-C, and runs (`up`, `record-expert`,
`train dql`) that go on through the SIGKILL of each cell node."""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node

from pickcell.graph import processes
from pickcell.qos import RESULTS
from pickcell_core.data.bags import is_complete, is_repair_leftover, pickcell_typestore, read_messages
from pickcell_core.episode import run_episode
from pickcell_core.learning import checkpoint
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
        # the signal once the probe saw two results more than the bag must hold: the recorder, busy
        # writing frames, can be a result or two behind the probe (3 of 5 seen, once, in a full suite)
        spin_until(probe, lambda: future.done() and len(results) >= picks + 2, 180, graph)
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
        # killed writer loses the chunk it had not written yet). Frames go best effort (the camera's
        # sensor-data QoS, which the recorder matches): under load one can be lost on the way, as to
        # `ros2 bag record` (a bag held 4 frames beside its 5 results once)
        least = (4, 3) if sig != signal.SIGKILL else (1, 10)
        assert topics.count("/cell_0/pick_result") >= least[0] and topics.count("/cell_0/camera/color/image_raw") >= least[1]
    finally:
        graph.stop()
        probe.destroy_node()
        rclpy.try_shutdown()


def test_ctrl_c_stops_pickcell_up_and_every_node(tmp_path):
    domain = free_domain_id() + 20
    proc = subprocess.Popen(
        [str(BIN / "pickcell"), "up", "--episodes", "5", "--log-dir", str(tmp_path), "--domain-id", str(domain)],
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
    # its nodes, not any node: one left by another test would fail this one (4 pids, once, in CI)
    alive = [name for name in ("camera", "executor", "expert", "reward") if _node_pid(domain, name) is not None]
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


def _kill_after(domain: int, victim: str, after_s: float) -> None:
    """SIGKILL the node process ``victim`` of ROS domain ``domain`` after ``after_s``."""
    time.sleep(after_s)
    pid = _node_pid(domain, victim)
    assert pid is not None, victim
    os.kill(pid, signal.SIGKILL)


def _wait_while_running(proc: subprocess.Popen, output, condition) -> None:
    """Wait until ``condition()`` (5 min at most); fail with the end of ``output()`` if ``proc`` exits first."""
    deadline = time.monotonic() + 300
    while not condition():
        assert proc.poll() is None, output()[-3000:]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _bags_of(folder: Path, seed: int, closed: bool = False) -> list[Path]:
    """The bag folders of episodes of ``seed`` (with metadata.yaml, if ``closed``)."""
    found = [b for b in folder.glob("episode_*") if re.fullmatch(rf"episode_\d+_seed_{seed}(_.*)?", b.name)]
    return [b for b in found if not closed or (b / "metadata.yaml").exists()]


@pytest.mark.parametrize("command", ["up", "record-expert"])
def test_a_run_survives_the_kill_of_each_cell_node_losing_at_most_the_interrupted_episode(tmp_path, command):
    """SIGKILL, in turn, of the executor (episode 1, which then starts over), the expert and
    the reward node (episode 2), the executor again as episode 3's reset goes out, the camera
    and the recorder (episode 3): each is started again, and the run ends with the three
    episodes as undisturbed ones score, complete bags of episodes 1 and 2 identical in picks to
    an undisturbed run's, and episode 3's bag (its recorder died) repaired and marked incomplete."""
    domain = free_domain_id() + 25 + (command == "up")
    bags = tmp_path / "bags" / "cell_0"
    cmd = [str(BIN / "pickcell"), command, "--episodes", "3", "--log-dir", str(tmp_path / "logs"), "--domain-id", str(domain)]
    cmd += ["--json", "--record", str(tmp_path / "bags")] if command == "up" else ["--out", str(tmp_path / "bags")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for = functools.partial(_wait_while_running, proc, lambda: proc.communicate(timeout=60)[1])
    kill = functools.partial(_kill_after, domain)
    try:
        wait_for(lambda: _bags_of(bags, 0))
        kill("executor", 1.5)  # an expert episode takes ~5 s here: well inside it
        wait_for(lambda: _bags_of(bags, 1))
        kill("expert", 1.0)
        kill("reward", 1.5)
        wait_for(lambda: _bags_of(bags, 1, closed=True))
        kill("executor", 0.0)
        wait_for(lambda: _bags_of(bags, 2))
        kill("camera", 1.5)
        kill("recorder", 1.5)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    for victim in ("executor", "expert", "reward", "camera", "recorder"):
        assert f"restarted {victim} of /cell_0" in err
    assert "restarted executor of /cell_0 (exit code -9; restart 2 of 3)" in err and "(its recorder was killed)" in err
    cell = PickingCell()
    local = [run_episode(cell, "expert", seed, "side") for seed in range(3)]
    cell.close()
    if command == "up":
        summaries = [json.loads(line) for line in out.splitlines()]
        assert [s["seed"] for s in summaries] == [0, 1, 2]
        for s, ref in zip(summaries, local, strict=True):
            assert [a["pixel"] for a in s["per_attempt"]] == [a["pixel"] for a in ref["per_attempt"]] and s["picked"] == ref["picked"]
    else:
        assert f"recorded 3 episodes ({sum(ref['picked'] for ref in local)} parcels picked)" in out
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    for seed, ref in enumerate(local):
        whole = [b for b in _bags_of(bags, seed) if is_complete(b)]
        assert len(whole) == 1 if seed < 2 else len(whole) <= 1, sorted(b.name for b in bags.iterdir())
        for bag in whole:  # episode 3's too, if its end reached the recorder before the kill
            picks = [m for t, _, m in read_messages(bag, store) if t == "/cell_0/pick_result"]
            assert [[p.row, p.col] for p in picks] == [a["pixel"] for a in ref["per_attempt"]]
    assert any(not is_complete(b) for b in _bags_of(bags, 0))  # the try the executor's death cut
    kept = [b for b in bags.iterdir() if is_repair_leftover(b)]  # the killed recorder's bag repaired, its original kept
    assert len(kept) == 1 and re.fullmatch(r"episode_\d+_seed_2\.orig", kept[0].name), sorted(b.name for b in bags.iterdir())
    assert all((b / "metadata.yaml").exists() for b in bags.iterdir() if b not in kept)


def test_training_survives_the_kill_of_each_cell_node_and_learns_each_episode_once(tmp_path):
    """`pickcell train dql` on one cell: SIGKILL of the executor mid-episode (the trainer hears
    nothing from the cell, drops what it had not learned of the episode and starts it over with
    its seed), then of the policy, the camera and the reward node in the episode started over:
    each is started again, the run ends at its last step, and every episode it logged is a
    whole one, each seed once and in order. The weights go to the policy as data over DDS."""
    domain = free_domain_id() + 27
    out = tmp_path / "run"
    cmd = [str(BIN / "pickcell"), "train", "dql", "--steps", "168", "--obs-size", "64", "--width", "0.25", "--batch", "4"]
    cmd += ["--seed-steps", "42", "--checkpoint-every", "84", "--out", str(out), "--log-dir", str(tmp_path / "logs")]
    cmd += ["--domain-id", str(domain), "--weights-transport", "data"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    kill = functools.partial(_kill_after, domain)

    def wait_for(text: str, times: int = 1) -> None:
        _wait_while_running(proc, lambda: "".join(lines), lambda: sum(text in line for line in list(lines)) >= times)

    try:
        wait_for("/cell_0: episode 1 started (seed 0)")
        kill("executor", 0.5)  # inside the episode whatever the machine (early misses make it ~3 s on a quiet one)
        wait_for("seed 0 starts over")
        wait_for("/cell_0: episode 1 started (seed 0)", times=2)  # by the new executor
        for victim in ("policy", "camera", "reward"):
            kill(victim, 1.0)
        proc.wait(timeout=600)
        reader.join(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = "".join(lines)
    assert proc.returncode == 0, err[-3000:]
    for victim in ("executor", "policy", "camera", "reward"):
        assert f"restarted {victim} of /cell_0" in err
    assert "its episode is lost" in err
    policy_log = (tmp_path / "logs" / "cell_0_policy.log").read_text()
    assert "from policy/weights_data" in policy_log and "kept the current weights" not in policy_log  # the weights as data
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    seeds = [r["seed"] for r in rows if r["kind"] == "episode"]
    assert len(seeds) >= 3 and seeds == list(range(len(seeds))), seeds
    assert checkpoint.newest(out).name == "step_00000168.safetensors"
