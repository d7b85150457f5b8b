"""Issue 20: the executor and the policy as managed (lifecycle) nodes of a real cell, driven
through their change_state / get_state services as ``ros2 lifecycle set`` / ``get`` drive
them: an inactive executor refuses goals with the reason, an inactive policy publishes
nothing on the frames it is given, and each acts once active. (``pickcell up`` bringing them
to active itself: test_learned_policy's BC episode.)"""

from __future__ import annotations

import time

import pytest
import rclpy
import torch
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from pickcell.graph import processes
from pickcell.qos import RESULTS
from pickcell_core.learning import checkpoint
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.topics import COLOR_TOPIC
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import PickPoint, PickResult
from pickcell_interfaces.srv import ResetScene

from .conftest import free_domain_id, lifecycle, spin_until

pytestmark = pytest.mark.slow
NS = "/cell_0"
EXECUTOR, POLICY = f"{NS}/executor", f"{NS}/policy"


def _spin_for(probe: Node, seconds: float) -> None:
    until = time.monotonic() + seconds
    spin_until(probe, lambda: time.monotonic() > until)


def test_inactive_executor_refuses_goals_inactive_policy_publishes_nothing_and_each_acts_once_active(tmp_path):
    tensors, meta = DQL(DQLConfig(width=0.25), torch.device("cpu")).actor_state()  # an untrained actor: acting is what counts
    actor = checkpoint.save(tmp_path / "actor", tensors, meta | {"obs_size": 64})
    node_args = {"camera": ["-p", "obs_size:=64"], "executor": ["-p", "state_rate_hz:=0.0"], "policy": ["-p", f"checkpoint:={actor}"]}
    domain = free_domain_id() + 39
    g = processes.Graph(cells=1, actor="policy", node_args=node_args, domain_id=domain, log_dir=tmp_path / "logs", managed=True)
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    heard: dict[str, list] = {"pick": [], "pose": [], "q_map": [], "result": [], "frame": []}
    try:
        g.start()
        assert lifecycle(probe, EXECUTOR, graph=g) == "unconfigured" == lifecycle(probe, POLICY, graph=g)
        assert lifecycle(probe, EXECUTOR, "configure", g) == "inactive" == lifecycle(probe, POLICY, "configure", g)

        # the inactive executor: a goal is refused, with the reason in its log; it serves no reset
        goals = ActionClient(probe, ExecutePick, f"{NS}/execute_pick")
        spin_until(probe, goals.server_is_ready, graph=g)
        sent = goals.send_goal_async(ExecutePick.Goal(row=32.0, col=32.0, frame_stamp=Time(sec=1)))
        spin_until(probe, sent.done, graph=g)
        assert not sent.result().accepted
        assert "the executor is inactive: it takes goals once active" in g.find(0, "executor").log_path.read_text()
        assert f"{NS}/reset_scene" not in dict(probe.get_service_names_and_types())

        # the executor active, the policy inactive: frames come, nothing goes out of the policy
        subs = [
            probe.create_subscription(PickPoint, f"{POLICY}/pick", heard["pick"].append, 10),
            probe.create_subscription(PoseStamped, f"{POLICY}/pick_pose", heard["pose"].append, 10),
            probe.create_subscription(Image, f"{NS}/policy/q_map", heard["q_map"].append, qos_profile_sensor_data),
            probe.create_subscription(PickResult, f"{NS}/pick_result", heard["result"].append, RESULTS),
            probe.create_subscription(Image, f"{NS}/{COLOR_TOPIC}", heard["frame"].append, qos_profile_sensor_data),
        ]
        assert lifecycle(probe, EXECUTOR, "activate", g) == "active"
        reset, capture = probe.create_client(ResetScene, f"{NS}/reset_scene"), probe.create_client(Trigger, f"{NS}/capture_frame")
        ready = (reset.service_is_ready, capture.service_is_ready, *(s.get_publisher_count for s in subs))
        spin_until(probe, lambda: all(f() for f in ready), graph=g)
        answer = reset.call_async(ResetScene.Request(seed=3, mode="side"))
        spin_until(probe, answer.done, graph=g)
        assert answer.result().success, answer.result().message
        for _ in range(3):  # frames the inactive policy sees (as the camera's subscriber) and does not act on
            captured = capture.call_async(Trigger.Request())
            spin_until(probe, captured.done, graph=g)
            _spin_for(probe, 1.0)
        assert heard["frame"], "no frame came"
        assert not heard["pick"] and not heard["pose"] and not heard["q_map"] and not heard["result"]

        # the policy active: it acts at once on the running episode
        assert lifecycle(probe, POLICY, "activate", g) == "active"
        spin_until(probe, lambda: len(heard["result"]) >= 3, 120, g)
        assert heard["pick"] and heard["pose"] and heard["q_map"]
        assert {r.outcome for r in heard["result"]} != {PickResult.REJECTED}  # goals taken by the executor

        # deactivated again: it stops (a goal in flight may still finish)
        assert lifecycle(probe, POLICY, "deactivate", g) == "inactive"
        picks, results = len(heard["pick"]), len(heard["result"])
        _spin_for(probe, 3.0)
        assert len(heard["pick"]) == picks and len(heard["result"]) <= results + 1
        assert lifecycle(probe, POLICY, "cleanup", g) == "unconfigured"
        g.check()
    finally:
        g.stop()
        probe.destroy_node()
        rclpy.try_shutdown()
