"""/diagnostics from every node of a running cell, a refusal that shows there, and
`pickcell status` reading them (real node processes over real DDS)."""

from __future__ import annotations

import json
import math
import subprocess

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile

from pickcell.graph import processes
from pickcell_interfaces.action import ExecutePick

from .conftest import BIN, spin_until

NS = "/cell_0"
CELL_NODES = {f"{NS}/{name}" for name in ("executor", "camera", "reward", "recorder", "expert")}


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_every_cell_node_reports_its_health_a_bad_goal_counts_and_status_lists_them_ok(graph):
    g, probe = graph
    latest: dict[str, DiagnosticStatus] = {}
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: latest.update({s.name: s for s in m.status}), QoSProfile(depth=20))
    spin_until(probe, lambda: CELL_NODES <= latest.keys(), 60, g)
    assert all(latest[n].hardware_id == "cell_0" for n in CELL_NODES)

    status = subprocess.run(
        [str(BIN / "pickcell"), "status", "--domain-id", str(g.domain_id), "--json", "--listen-s", "8"],
        env=processes.isolated_env(g.domain_id),
        capture_output=True,
        text=True,
        timeout=120,
    )
    rows = {row["node"]: row for row in map(json.loads, status.stdout.splitlines())}
    assert CELL_NODES <= rows.keys(), status.stdout + status.stderr
    assert {rows[n]["level"] for n in CELL_NODES} == {"OK"} and status.returncode == 0, status.stdout
    assert "_executor_camera_io" not in " ".join(rows)  # hidden nodes are not listed

    before = int(values(latest[f"{NS}/executor"]).get("refused_goal", "0"))
    client = ActionClient(probe, ExecutePick, f"{NS}/execute_pick")
    spin_until(probe, client.server_is_ready)
    sent = client.send_goal_async(ExecutePick.Goal(row=math.nan, col=3.0))
    spin_until(probe, sent.done)
    assert not sent.result().accepted

    def refusal_shown() -> bool:
        executor = latest[f"{NS}/executor"]
        return int(values(executor).get("refused_goal", "0")) == before + 1 and executor.level == DiagnosticStatus.WARN

    spin_until(probe, refusal_shown, 30, g)
    assert latest[f"{NS}/executor"].message.startswith("refused goal: (nan, 3.0): ")
    client.destroy()
