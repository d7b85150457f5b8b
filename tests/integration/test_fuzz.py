"""Hostile clients over DDS: ≥ 1000 malformed goals, ≥ 200 bad resets, ≥ 200 bad reward
requests, ≥ 200 bad images and the specific poison messages, against one real cell. Nothing
crashes, stalls or moves for a bad goal, every goal is answered, and an episode afterwards
scores what the same seed scores in-process. (Bad weight paths: test_learned_policy.)"""

from __future__ import annotations

import math
import os
import signal

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header

from pickcell.images import image_msg
from pickcell.qos import LATCHED
from pickcell_core.episode import run_episode
from pickcell_core.sim.cell import PickingCell
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses, PickResult
from pickcell_interfaces.srv import ComputeReward, ResetScene

from .conftest import CAMERA_TOPICS, spin_until
from .test_graph import NS, latest_frame_stamp, reset

pytestmark = pytest.mark.slow
RNG = np.random.default_rng(2026)
SEED = 21
BATCH = 100  # goals in flight at once: the executor's goal service queue (and ours) is 100 deep


def _bad_goals(stamp: Time, count: int) -> list[ExecutePick.Goal]:
    """Goals no executor may act on: pixels off the image, not finite or fractional, and
    stamps of no frame it rendered (older, future, zero, nanoseconds out of range)."""
    goals = []
    for i in range(count):
        kind = i % 8
        row, col, on = float(RNG.integers(0, 160)), float(RNG.integers(0, 160)), Time(sec=stamp.sec, nanosec=stamp.nanosec)
        if kind == 0:
            row = float(RNG.choice([-1.0, 160.0, 1e9, -1e9]))
        elif kind == 1:
            col = float(RNG.choice([math.nan, math.inf, -math.inf]))
        elif kind == 2:
            row += 0.5
        elif kind == 3:
            on = Time(sec=max(0, stamp.sec - int(RNG.integers(1, 10**6))), nanosec=stamp.nanosec)
        elif kind == 4:
            on = Time(sec=stamp.sec + int(RNG.integers(1, 10**6)), nanosec=stamp.nanosec)
        elif kind == 5:
            on = Time()
        elif kind == 6:
            on = Time(sec=stamp.sec, nanosec=1_000_000_000 + int(RNG.integers(0, 2**31)))
        else:
            row, col = float(RNG.choice([math.nan, 1e300])), -0.0
        goals.append(ExecutePick.Goal(row=row, col=col, frame_stamp=on))
    return goals


def _bad_images(now: Time, count: int) -> list[tuple[str, Image]]:
    """(part, image) pairs every subscriber must drop: wrong size, encoding, step or data
    length, and stamps far ahead."""
    parts = {"color": ("rgb8", 3, np.uint8), "depth": ("32FC1", 1, np.float32), "segmentation": ("32SC1", 1, np.int32)}
    out = []
    for i in range(count):
        part = list(parts)[i % 3]
        encoding, channels, dtype = parts[part]
        kind = (i // 3) % 5
        shape = (160, 160, channels) if channels > 1 else (160, 160)
        msg = image_msg(np.zeros(shape, dtype), encoding, Header(stamp=now))
        if kind == 0:
            side = int(RNG.choice([1, 10, 159, 161, 320]))
            msg = image_msg(np.zeros((side, side, channels) if channels > 1 else (side, side), dtype), encoding, Header(stamp=now))
        elif kind == 1:
            msg.encoding = str(RNG.choice(["mono8", "bgr8", "16UC1", "", "x" * 300]))  # the data stay as they were
        elif kind == 2:
            msg.data = bytes(msg.data)[: int(RNG.integers(0, len(msg.data)))]
        elif kind == 3:
            msg.step = int(RNG.integers(0, 10**6))
        else:
            msg.header.stamp = Time(sec=now.sec + int(RNG.integers(5, 2**31 - 1 - now.sec)), nanosec=0)
        out.append((part, msg))
    return out


def _bad_reward_requests(count: int) -> list[ComputeReward.Request]:
    good = image_msg(np.zeros((64, 64, 3), np.uint8), "rgb8", Header())
    requests = []
    for i in range(count):
        r = ComputeReward.Request(state=good, next_state=good)
        r.result.outcome, r.result.accuracy_error_m = PickResult.SUCCESS, 0.01
        kind = i % 5
        if kind == 0:
            r = ComputeReward.Request()
        elif kind == 1:
            r.next_state = image_msg(np.zeros((32, 48, 3), np.uint8), "rgb8", Header())
        elif kind == 2:
            r.result.outcome = int(RNG.choice([PickResult.REJECTED, 17, 255]))
        elif kind == 3:
            r.result.accuracy_error_m = float(RNG.choice([math.nan, math.inf, -1.0, 5.0, 1e30]))
        else:
            r.state = Image(height=64, width=64, encoding="mono8", step=64, data=bytes(64 * 64))
        requests.append(r)
    return requests


def _in_batches(probe, g, client, requests: list) -> list:
    """The answers of ``requests``, sent BATCH at a time (each batch answered in full)."""
    spin_until(probe, client.service_is_ready)
    answers = []
    for start in range(0, len(requests), BATCH):
        futures = [client.call_async(r) for r in requests[start : start + BATCH]]
        spin_until(probe, lambda f=futures: all(x.done() for x in f), 120, g)
        answers += [f.result() for f in futures]
    return answers


def test_a_cell_survives_a_fuzzing_client_and_then_scores_as_before(graph, twin_camera):
    g, probe = graph
    executor, expert, reward = g.find(0, "executor"), g.find(0, "expert"), g.find(0, "reward")
    results: list[PickResult] = []
    events: list[EpisodeEvent] = []
    joints: list[JointState] = []
    subs = [
        probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100),
        probe.create_subscription(EpisodeEvent, f"{NS}/episode", events.append, LATCHED),  # the start is not lost to discovery
        probe.create_subscription(JointState, f"{NS}/joint_states", joints.append, 100),
    ]
    spin_until(probe, lambda: all(s.get_publisher_count() >= 1 for s in subs), 60, g)
    os.kill(expert.popen.pid, signal.SIGSTOP)  # the actor must not act while the goals are bad
    try:
        episode = reset(probe, seed=SEED)
        stamp = latest_frame_stamp(probe)
        spin_until(probe, lambda: any(e.episode == episode for e in events))
        results.clear(), joints.clear(), events.clear()

        # 1200 malformed goals, 100 at a time: each answered, none accepted
        client = ActionClient(probe, ExecutePick, f"{NS}/execute_pick", goal_service_qos_profile=QoSProfile(depth=BATCH))
        spin_until(probe, client.server_is_ready)
        goals = _bad_goals(stamp, 1200)
        for start in range(0, len(goals), BATCH):
            sent = [client.send_goal_async(goal) for goal in goals[start : start + BATCH]]
            spin_until(probe, lambda s=sent: all(f.done() for f in s), 120, g)
            assert not any(f.result().accepted for f in sent)
        client.destroy()

        # 240 resets with modes that are not one: each refused, no episode starts
        resets = probe.create_client(ResetScene, f"{NS}/reset_scene", qos_profile=QoSProfile(depth=BATCH))
        modes = ["", "top", "SIDE", "side ", "x" * 100_000, "side\n", "ßïdé"]  # (a NUL ends a string on the wire)
        requests = [ResetScene.Request(seed=int(RNG.integers(0, 2**32)), mode=modes[i % len(modes)]) for i in range(240)]
        answers = _in_batches(probe, g, resets, requests)
        assert not any(a.success for a in answers) and all("mode must be one of" in a.message for a in answers)

        # 250 reward requests that are not a pick transition: each refused with a reason
        rewards = probe.create_client(ComputeReward, f"{NS}/compute_reward", qos_profile=QoSProfile(depth=BATCH))
        asked = _in_batches(probe, g, rewards, _bad_reward_requests(250))
        assert not any(a.success for a in asked) and all(a.message for a in asked)
        assert reward.log_path.read_text().count("refused a reward request") >= 250

        spin_until(probe, lambda: True)
        assert not results and not joints  # nothing moved
        assert not [e for e in events if e.episode > episode]  # nothing started (latched events of earlier episodes may come late)
        assert executor.log_path.read_text().count("refused goal (") >= 1200
        assert executor.log_path.read_text().count("refused reset (") >= 240
    finally:
        os.kill(expert.popen.pid, signal.SIGCONT)

    # 300 bad images (from a node named like the camera: the actor's checks see them) and the
    # poison messages while the expert plays the episode
    pubs = {
        part: twin_camera.create_publisher(Image, f"{NS}/{CAMERA_TOPICS[part]}", qos_profile_sensor_data)
        for part in ("color", "depth", "segmentation")
    }
    poses = probe.create_publisher(ParcelPoses, f"{NS}/parcel_poses", 5)
    spin_until(probe, lambda: all(p.get_subscription_count() >= 1 for p in (*pubs.values(), poses)), 60, g)  # matched first
    now = probe.get_clock().now().to_msg()
    for part, msg in _bad_images(now, 300):
        pubs[part].publish(msg)
        rclpy.spin_once(probe, timeout_sec=0.01)  # paced: best effort drops what a busy reader's queue cannot take
    poses.publish(ParcelPoses(header=Header(stamp=now), ids=[1, 2], poses=[Pose()]))
    poses.publish(ParcelPoses(header=Header(stamp=now), ids=[1, 1], poses=[Pose(), Pose()]))
    nan_pose = Pose()
    nan_pose.position.x = math.nan
    poses.publish(ParcelPoses(header=Header(stamp=now), ids=[3], poses=[nan_pose]))

    spin_until(probe, lambda: len([r for r in results if r.episode == episode]) >= 42, 300, g)
    mine = [r for r in results if r.episode == episode]
    cell = PickingCell()
    alone = run_episode(cell, "expert", SEED, "side")
    cell.close()
    assert [r.step for r in mine] == list(range(42)) and mine[-1].picked == alone["picked"]
    for node in (executor, expert, reward):
        assert node.popen.poll() is None
    g.check()
    # best effort: not every publish arrives, but the bad ones that do are logged
    assert expert.log_path.read_text().count("dropped ") >= 30 and "dropped parcel poses" in expert.log_path.read_text()
    assert executor.log_path.read_text().count("dropped a depth image") >= 10
