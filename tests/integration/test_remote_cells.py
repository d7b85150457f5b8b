"""Cells on another host (issue 11): two network namespaces joined by a veth pair stand for
two machines. The trainer runs in one (`pickcell train --cells 0 --remote-cells 2`), two
`pickcell cells` commands in the other; with --discovery subnet they find each other, the
remote policies act with weights that come over DDS, and a cell SIGKILLed and started again
rejoins; frames go as PNG (lossless). Static peers and a discovery server reach the other host
too. With the localhost default, the other namespace sees nothing of the graph."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import BIN, free_domain_id
from .test_graph import ROOT

sys.path.insert(0, str(ROOT / "tools"))
import netns

pytestmark = pytest.mark.slow
STEPS = 300
RUN_TIMEOUT_S = 900  # a hung run, not physics (physics is bounded by step counts)
PROBE = """
import json, sys, time, rclpy
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node("netns_probe")
seen, end = set(), time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.2)
    seen |= {name for name, _ in node.get_topic_names_and_types()}
print(json.dumps(sorted(seen)))
"""

# Subscribes to a cell's latched robot_description (sent once, at the executor's start) and
# prints how many characters came: a discovery-server client learns only of the endpoints it
# needs, so a topic list would not show what it reaches.
LATCHED_PROBE = """
import sys, time, rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node("netns_probe")
got = []
qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(String, sys.argv[2], lambda m: got.append(len(m.data)), qos)
end = time.monotonic() + float(sys.argv[3])
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.2)
print(got[0] if got else 0)
"""


def netns_domain(offset: int) -> int:
    """A ROS domain for a graph inside the test's namespaces (1-129: within ROS's 0-232 for any
    worker; no graph outside the namespaces can reach it there)."""
    return free_domain_id() - 100 + offset


@pytest.fixture
def hosts():
    reason = netns.unavailable()
    if reason:
        pytest.skip(f"no network namespaces here: {reason}")
    try:
        with netns.host_pair("pct") as pair:
            yield pair
    except OSError as err:
        pytest.skip(str(err))


def start_cells(host: netns.Host, name: str, domain: int, log_dir: Path, discovery: str = "subnet") -> subprocess.Popen:
    cmd = [*host.exec, str(BIN / "pickcell"), "cells", "--host", name, "--obs-size", "64", "--domain-id", str(domain)]
    cmd += ["--discovery", discovery, "--log-dir", str(log_dir), "--restarts", "0", "--compressed"]
    log_dir.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=(log_dir / "cells.err").open("w"))


def kill_all(popen: subprocess.Popen) -> None:
    """SIGKILL a `pickcell cells` command and every node it started."""
    nodes = subprocess.run(["pgrep", "-P", str(popen.pid)], capture_output=True, text=True).stdout.split()
    for pid in [popen.pid, *map(int, nodes)]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    popen.wait(timeout=10)


def weight_steps(policy_log: Path) -> list[int]:
    """The steps of the weights a policy node loaded, in order (from its log)."""
    text = policy_log.read_text(errors="replace") if policy_log.exists() else ""
    return [int(s) for s in re.findall(r"loaded weights of step (\d+) from policy/weights_data", text)]


def wait_for(condition, timeout_s: float, what: str, *running: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        for p in running:
            assert p.poll() is None, f"{p.args[3:6]} exited with {p.returncode} while waiting for {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.5)


def stop(popen: subprocess.Popen) -> None:
    if popen.poll() is None:
        popen.send_signal(signal.SIGTERM)
        try:
            popen.wait(timeout=20)
        except subprocess.TimeoutExpired:
            kill_all(popen)


def test_trainer_learns_from_two_cells_on_another_host_and_a_killed_cell_rejoins(hosts, tmp_path):
    """dql for 300 steps over the veth: both remote policies load weights of advancing steps,
    a cell SIGKILLed (command and nodes) and started again gets weights and plays again, the
    run completes with every episode's seed learned from once, by cells named by their host."""
    trainer_host, cell_host = hosts
    domain = netns_domain(31)
    b1 = start_cells(cell_host, "b1", domain, tmp_path / "b1")
    b2 = start_cells(cell_host, "b2", domain, tmp_path / "b2")
    out = tmp_path / "run"
    cmd = [*trainer_host.exec, str(BIN / "pickcell"), "train", "dql", "--preset", "cpu", "--steps", str(STEPS), "--cells", "0"]
    cmd += ["--remote-cells", "2", "--discovery", "subnet", "--domain-id", str(domain), "--out", str(out)]
    cmd += ["--checkpoint-every", "100", "--log-dir", str(tmp_path / "trainer"), "--image-transport", "compressed"]
    train_err = tmp_path / "train.err"
    trainer = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=train_err.open("w"))
    b2_again = None
    try:
        b2_policy = tmp_path / "b2" / "b2_cell_0_policy.log"
        wait_for(lambda: any(s >= 50 for s in weight_steps(b2_policy)), RUN_TIMEOUT_S, "b2's policy to load step-50 weights", trainer, b1)
        kill_all(b2)
        killed_s = time.time()
        b2_again = start_cells(cell_host, "b2", domain, tmp_path / "b2_again")
        trainer.wait(timeout=RUN_TIMEOUT_S)
        log = train_err.read_text(errors="replace")
        assert trainer.returncode == 0, log[-3000:]
    finally:
        for p in (trainer, b1, b2, b2_again):
            if p is not None:
                stop(p)
    assert f"step_{STEPS:08d}.safetensors" in log and "dropped a" not in log  # (no frame refused)
    assert "/b1/cell_0 joined" in log and "/b2/cell_0 joined" in log
    first = weight_steps(tmp_path / "b1" / "b1_cell_0_policy.log")
    assert first == sorted(first) and first[0] == 0 and first[-1] >= 200, first  # b1's weights advanced through the run
    again = weight_steps(tmp_path / "b2_again" / "b2_cell_0_policy.log")
    assert again and max(again) >= 100, again  # the restarted cell got the trainer's current weights
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    episodes = [r for r in rows if r["kind"] == "episode"]
    seeds = [r["seed"] for r in episodes]
    assert len(seeds) == len(set(seeds)) >= 4, seeds
    assert {r["cell"] for r in episodes} == {"/b1/cell_0", "/b2/cell_0"}
    assert any(r["cell"] == "/b2/cell_0" and r["time_s"] > killed_s for r in episodes), "the restarted cell played no episode"


def test_with_the_localhost_default_the_other_host_sees_nothing_of_the_graph(hosts, tmp_path):
    """Cells with the default discovery: a probe on the other host, listening on the subnet,
    sees none of their topics (one on their own host does)."""
    trainer_host, cell_host = hosts
    domain = netns_domain(32)
    cells = start_cells(cell_host, "b1", domain, tmp_path / "b1", discovery="localhost")
    probe = [str(Path(sys.executable)), "-c", PROBE, str(domain), "8"]
    try:
        wait_for(lambda: (tmp_path / "b1" / "b1_cell_0_policy.log").exists(), 120, "the cells to start", cells)
        time.sleep(5.0)
        env = os.environ | {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
        there = subprocess.run([*trainer_host.exec, *probe], capture_output=True, text=True, env=env, timeout=60, check=True)
        env = os.environ | {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        here = subprocess.run([*cell_host.exec, *probe], capture_output=True, text=True, env=env, timeout=60, check=True)
    finally:
        stop(cells)
    assert "/b1/cell_0/pick_result" in json.loads(here.stdout)  # the probe can see the graph where it is
    assert not [t for t in json.loads(there.stdout) if t.startswith("/b1/")], there.stdout


@pytest.mark.parametrize("how", ["peers", "server"])
def test_static_peers_and_a_discovery_server_reach_the_other_host(hosts, tmp_path, how):
    """Cells with --discovery peers:<trainer host> or server:<trainer host>:<port> (a
    `pickcell discovery-server` there): a node on the trainer's host discovering the same way
    gets the cell's latched robot_description."""
    from pickcell.graph import processes

    trainer_host, cell_host = hosts
    domain = netns_domain(33 if how == "peers" else 34)
    server = None
    if how == "server":
        port = str(11811 + domain)
        cmd = [*trainer_host.exec, str(BIN / "pickcell"), "discovery-server", "--address", trainer_host.address, "--port", port]
        server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cells_way = probe_way = f"server:{trainer_host.address}:{port}"
    else:
        cells_way, probe_way = f"peers:{trainer_host.address}", f"peers:{cell_host.address}"
    cells = start_cells(cell_host, "b1", domain, tmp_path / "b1", discovery=cells_way)
    try:
        wait_for(lambda: (tmp_path / "b1" / "b1_cell_0_policy.log").exists(), 120, "the cells to start", cells)
        probe = [str(Path(sys.executable)), "-c", LATCHED_PROBE, str(domain), "/b1/cell_0/robot_description", "60"]
        got = subprocess.run([*trainer_host.exec, *probe], capture_output=True, text=True, env=processes.isolated_env(domain, probe_way))
    finally:
        stop(cells)
        if server is not None:
            server.terminate()
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()
    assert got.returncode == 0, got.stderr[-2000:]
    assert int(got.stdout.split()[-1]) > 1000, got.stdout  # the URDF came over the link
