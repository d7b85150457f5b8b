"""A `--sim-time` cell beside a hostile peer on its domain (issue 18, must-show 3): a second
publisher on the cell's clock, stuck at 0 and then running backwards, and camera_info of
another camera at 1 kHz during the episode -> the episode ends, the clock's publisher and
the camera_infos are reported (and, where a node knows the publisher of each message, the
rogue refused by name); a run-time ``use_sim_time`` set is refused by every node of the cell
(the policy, trainer and discriminator: check_parameter_sets in test_learned_policy)."""

from __future__ import annotations

import json
import re
import subprocess
import time

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from pickcell.conversions import camera_info_msg
from pickcell.qos import LATCHED_LAST, RESULTS
from pickcell_core.sim.camera import Intrinsics
from pickcell_interfaces.msg import PickResult

from .conftest import BIN, free_domain_id, spin_until

pytestmark = pytest.mark.slow
NS = "/cell_0"
SIM_TIME_NODES = ("executor", "_executor_camera_io", "camera", "reward", "recorder", "expert")
STUCK_UNTIL_RESULTS = 3  # the rogue clock sends 0 until this many picks, then runs backwards from the cell's time
BACK_PER_TICK_NS = 1_000_000  # 0.1 s less each second (its ticks: the loop's 10 ms)
CAMERA_INFOS_PER_TICK = 10  # about 1 kHz at the loop's 10 ms


def _refuses_use_sim_time(probe: Node, node: str) -> None:
    """``use_sim_time := true`` on ``node`` at run time: refused, and it stays as it started (true)."""
    client = AsyncParameterClient(probe, node)
    spin_until(probe, client.services_are_ready)
    answer = client.set_parameters([Parameter("use_sim_time", value=True)])
    spin_until(probe, answer.done)
    result = answer.result().results[0]
    assert not result.successful and "read-only" in result.reason, (node, result.reason)
    got = client.get_parameters(["use_sim_time"])
    spin_until(probe, got.done)
    assert got.result().values[0].bool_value, node


def test_a_sim_time_episode_ends_beside_a_stuck_then_backwards_clock_and_a_camera_info_flood(tmp_path):
    domain = free_domain_id() + 22
    paths = ["--record", str(tmp_path / "bags"), "--log-dir", str(tmp_path / "logs"), "--domain-id", str(domain)]
    out_path, err_path = tmp_path / "up.out", tmp_path / "up.err"  # files, not pipes: nothing read during the run can fill up
    with out_path.open("w") as out_file, err_path.open("w") as err_file:
        up = subprocess.Popen(
            [str(BIN / "pickcell"), "up", "--sim-time", "--episodes", "1", "--restarts", "0", "--json", *paths],
            stdout=out_file,
            stderr=err_file,
            text=True,
        )
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    rogue = Node("clock_rogue")
    try:
        clock_pub = rogue.create_publisher(Clock, f"{NS}/clock", QoSProfile(depth=10))
        info_pub = rogue.create_publisher(CameraInfo, f"{NS}/camera/color/camera_info", LATCHED_LAST)
        other_camera = serialize_message(camera_info_msg(Intrinsics(50.0, 50.0, 32.0, 32.0, 64, 64), Header(frame_id="cell_0/camera")))
        results: list[PickResult] = []
        probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, RESULTS)
        for name in SIM_TIME_NODES:
            _refuses_use_sim_time(probe, f"{NS}/{name}")
        deadline, k = time.monotonic() + 300, 0
        while up.poll() is None:  # the rogue goes on until the run has ended
            assert time.monotonic() < deadline, "the episode did not end: " + err_path.read_text()[-3000:]
            if len(results) < STUCK_UNTIL_RESULTS:
                clock_pub.publish(Clock())
            else:
                k += 1
                start = results[STUCK_UNTIL_RESULTS - 1].header.stamp
                back_ns = max(0, start.sec * 10**9 + start.nanosec - k * BACK_PER_TICK_NS)
                clock_pub.publish(Clock(clock=Time(sec=back_ns // 10**9, nanosec=back_ns % 10**9)))
            for _ in range(CAMERA_INFOS_PER_TICK):
                info_pub.publish(other_camera)
            rclpy.spin_once(probe, timeout_sec=0.01)
        up.wait(timeout=30)
        out, err = out_path.read_text(), err_path.read_text()
    finally:
        up.kill()
        rogue.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown()
    assert up.returncode == 0, err[-3000:]
    summary = json.loads(out.splitlines()[0])
    assert summary["attempts"] >= len(results) > STUCK_UNTIL_RESULTS and summary["picked"] > 0
    logs = {name: (tmp_path / "logs" / f"cell_0_{name}.log").read_text() for name in ("executor", "camera", "expert", "recorder")}
    for name, text in logs.items():  # every node on the cell's clock saw the rogue, and named it
        # (which of the rogue's times a node reports first depends on timing: its reports are one per 5 s)
        assert re.search(r"clock /cell_0/clock (stuck at|back to) \d+\.\d{3} s", text), name
        assert "its publishers besides this cell's executor: /clock_rogue" in text, name
    assert re.search(r"clock /cell_0/clock back to [1-9]\d*\.\d{3} s, the cell's clock is at", logs["executor"])
    # the expert knows each message's publisher (pickcell.senders): the rogue's clock and camera_info are refused by name
    assert "clock /cell_0/clock refusing /clock_rogue from now on" in logs["expert"]
    assert re.search(r"refused .*camera_info.* /clock_rogue|refused a camera_info: 64 px", logs["expert"])
