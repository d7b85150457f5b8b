"""Issue 18, must-show 2: a policy node over real DDS on a domain of its own, sent malformed
Weights metadata (nulls, absurd sizes), a flood of partial contents and, with a key, forged
weights whose SHA-256 is valid: it stays up, keeps its weights, loads the next genuine
content, and its memory stays within its weights budget (VmRSS and VmHWM of /proc/<pid>/status)."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

from pickcell import weights
from pickcell.graph import processes
from pickcell.qos import WEIGHTS_DATA
from pickcell_core.learning import checkpoint
from pickcell_core.learning.qmap import QMapNet
from pickcell_interfaces.msg import Weights

from .conftest import BIN, free_domain_id, spin_until

pytestmark = pytest.mark.slow
NS = "/cell_0"
BUDGET_MB = 64
KEY = b"a shared key of the test, 32 bytes"


def _actor(folder: Path, step: int, width: float = 1.0) -> Path:
    """An actor checkpoint as the trainer writes it (width 1.0: 37.5 MB, 10 chunks)."""
    net = QMapNet(width)
    meta = {"algorithm": "dql", "step": step, "network": net.shape(), "critic": "double_dqn", "obs_size": 64}
    return checkpoint.save(folder / f"actor_{step}", {f"qnet.{k}": v for k, v in net.state_dict().items()}, meta)


def _memory_kb(pid: int) -> dict[str, int]:
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return {k: int(fields[k].split()[0]) for k in ("VmRSS", "VmHWM")}


def _signed(messages: list[Weights], key: bytes = KEY) -> list[Weights]:
    """``messages`` with their content hash made right for what they hold now, and signed."""
    data = b"".join(bytes(m.data) for m in messages)
    for m in messages:
        m.sha256 = weights.digest(data, m.meta_json)
        m.hmac_sha256 = weights.signature(key, m.sha256)
    return messages


def _malformed(path: Path) -> list[list[Weights]]:
    """Whole, hash-right and signed contents (a buggy trainer holding the key) whose metadata is wrong."""
    meta = json.loads(path.with_suffix(".json").read_text())
    contents = []
    for change in (
        {"obs_size": None},  # the TypeError that crash-looped the node
        {"step": None},
        {"network": {**meta["network"], "width": None}},
        {"network": {**meta["network"], "width": 4.0}},  # 600 MB to build, were it built
        {"network": {**meta["network"], "in_channels": 10**6}},
        {"obs_size": 10**9},
        {"algorithm": None},
    ):
        messages = weights.weights_messages(path, 666, Time())
        for m in messages:
            m.meta_json = json.dumps(meta | change | {"step": change.get("step", 666)})
        contents.append(_signed(messages))
    notjson = weights.weights_messages(path, 666, Time())
    for m in notjson:
        m.meta_json = "[" * 50_000
    contents.append(_signed(notjson))
    return contents


def _flood(path: Path, count: int, key: bytes | None) -> list[Weights]:
    """One chunk each of ``count`` contents that never complete (valid metadata, 4 MB each)."""
    meta_json = path.with_suffix(".json").read_text().replace('"step": 50', '"step": 666')
    out = []
    for i in range(count):
        sha = hashlib.sha256(f"flood {i}".encode()).hexdigest()
        mac = weights.signature(key, sha) if key is not None else ""
        out.append(
            Weights(step=666, sha256=sha, hmac_sha256=mac, chunk=1 + i % 8, chunks=10, meta_json=meta_json, data=bytes(weights.CHUNK_BYTES))
        )
    return out


def test_policy_node_survives_hostile_weights_keeps_its_own_and_stays_within_its_budget(tmp_path):
    domain = free_domain_id() + 21
    start, genuine, later = _actor(tmp_path, 50), _actor(tmp_path, 55), _actor(tmp_path, 60)
    key = tmp_path / "weights.key"
    key.write_bytes(KEY + b"\n")
    key.chmod(0o600)
    log = tmp_path / "policy.log"
    args = [
        "-p",
        f"checkpoint:={start}",
        "-p",
        f"weights_key:={key}",
        "-p",
        f"weights_budget_mb:={BUDGET_MB}",
        "-p",
        "weights_expiry_s:=5.0",
    ]
    cmd = [str(BIN / "policy"), "--ros-args", "-r", f"__ns:={NS}", *args]
    with open(log, "w") as out:
        node = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=processes.isolated_env(domain))
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    try:

        def alive() -> bool:
            if node.poll() is not None:
                pytest.fail(f"the policy node exited ({node.returncode}): {log.read_text()[-3000:]}")
            return True

        topic = f"{NS}/policy/weights_data"
        trainer = probe.create_publisher(Weights, topic, WEIGHTS_DATA)
        hostile = probe.create_publisher(Weights, topic, QoSProfile(depth=16, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        spin_until(probe, lambda: alive() and trainer.get_subscription_count() >= 1 and hostile.get_subscription_count() >= 1)

        def send(publisher, messages: list[Weights]) -> None:
            for m in messages:
                publisher.publish(m)
                rclpy.spin_once(probe, timeout_sec=0.0)

        def loaded() -> list[int]:
            return [int(s) for s in re.findall(r"loaded weights of step (\d+) from policy/weights_data", log.read_text())]

        def refused() -> int:
            counts = re.findall(r"weights data: (\d+) refused so far", log.read_text())
            return int(counts[-1]) if counts else 0

        send(trainer, weights.weights_messages(genuine, 55, Time(), KEY))
        spin_until(probe, lambda: alive() and loaded() == [55])
        base = _memory_kb(node.pid)

        def settled() -> bool:  # no new refusal for 3 s (the node's summary comes every 2 s)
            before = refused()
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                rclpy.spin_once(probe, timeout_sec=0.1)
            return alive() and refused() == before

        # The node's DDS queue holds as many chunks as its budget (17): sent faster than it takes
        # them, some of the hostile chunks are lost there, so the counts below are lower bounds.
        malformed = [content[0] for content in _malformed(start)]  # each refused on its first chunk
        send(trainer, malformed)
        spin_until(probe, lambda: alive() and refused() >= len(malformed))
        forged = [
            *weights.weights_messages(start, 50, Time()),  # a valid SHA-256, unsigned
            *weights.weights_messages(start, 50, Time(), b"a guessed key, 16 bytes or more"),  # signed with another key
        ]
        send(hostile, forged)
        spin_until(probe, settled, timeout_s=120.0)
        send(hostile, _flood(start, 40, key=None))  # unsigned: refused on arrival
        send(hostile, _flood(start, 40, key=KEY))  # signed (a peer holding the key): kept within the budget, the oldest dropped
        spin_until(probe, settled, timeout_s=120.0)
        flooded = _memory_kb(node.pid)
        assert loaded() == [55]  # nothing hostile loaded: its weights are those of step 55

        send(trainer, weights.weights_messages(later, 60, Time(), KEY))  # the next genuine content, while the flood's partials are kept
        spin_until(probe, lambda: alive() and loaded() == [55, 60])
        after = _memory_kb(node.pid)
        text = log.read_text()
        budget_kb = BUDGET_MB * 1024
        print(
            f"policy node memory, kB: after its first genuine content VmRSS {base['VmRSS']} (peak {base['VmHWM']}); "
            f"after the hostile messages VmRSS {flooded['VmRSS']}; after the next genuine content VmRSS {after['VmRSS']} "
            f"(peak {after['VmHWM']}); budget {budget_kb}; refused {refused()}"
        )
        # kept partial contents (the budget), the DDS queue (as many chunks as the budget) and take buffers
        assert flooded["VmRSS"] - base["VmRSS"] < 2 * budget_kb + 32 * 1024
        assert after["VmHWM"] - base["VmHWM"] < 2 * budget_kb + 32 * 1024
        assert "obs_size None is not an integer" in text  # the first refusal, logged in full
        for kind in ("metadata", "unsigned", "signature", "budget"):
            assert re.search(rf"refused so far \([^)]*\b{kind} \d+", text), kind
        assert "Traceback" not in text
    finally:
        node.terminate()
        node.wait(timeout=20)
        probe.destroy_node()
        rclpy.try_shutdown()


def test_policy_node_refuses_to_start_with_a_bad_key_file(tmp_path):
    empty, shared = tmp_path / "empty.key", tmp_path / "shared.key"
    empty.write_text("")
    empty.chmod(0o600)
    shared.write_bytes(KEY)
    shared.chmod(0o644)
    for key, message in ((tmp_path / "missing.key", "does not exist"), (empty, "is empty"), (shared, "is readable by every user")):
        proc = subprocess.run(
            [str(BIN / "policy"), "--ros-args", "-p", "await_weights:=true", "-p", f"weights_key:={key}"],
            capture_output=True,
            text=True,
            timeout=60,
            env=processes.isolated_env(free_domain_id() + 21),
        )
        assert proc.returncode == 2 and f"parameter 'weights_key': weights key file {key} {message}" in proc.stderr, proc.stderr
