"""The cell as a node graph: every node in its own process over real DDS (no mocks)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from rclpy.action import ActionClient, get_action_names_and_types
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from pickcell.graph import processes
from pickcell.images import image_msg
from pickcell.qos import LATCHED
from pickcell.recorder_node import RECORDED_TOPICS
from pickcell_core.data.bags import is_complete, pickcell_typestore, read_messages
from pickcell_core.episode import run_episode
from pickcell_core.sim.cell import PickingCell
from pickcell_core.topics import DEPTH_TOPIC
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses, PickResult
from pickcell_interfaces.srv import ComputeReward, ResetScene

from .conftest import BIN, CAMERA_TOPICS, check_parameter_sets, free_domain_id, spin_until

ROOT = Path(__file__).resolve().parents[2]
NS = "/cell_0"
EXPECTED_TOPICS = {
    f"{NS}/camera/color/image_raw": "sensor_msgs/msg/Image",
    f"{NS}/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    f"{NS}/camera/aligned_depth_to_color/image_raw": "sensor_msgs/msg/Image",
    f"{NS}/camera/aligned_depth_to_color/camera_info": "sensor_msgs/msg/CameraInfo",
    f"{NS}/camera/segmentation/image_raw": "sensor_msgs/msg/Image",
    f"{NS}/parcel_poses": "pickcell_interfaces/msg/ParcelPoses",
    f"{NS}/joint_states": "sensor_msgs/msg/JointState",
    f"{NS}/pick_result": "pickcell_interfaces/msg/PickResult",
    f"{NS}/episode": "pickcell_interfaces/msg/EpisodeEvent",
    f"{NS}/expert/pick": "pickcell_interfaces/msg/PickPoint",  # each pick the actor chose, stamped with its frame
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",  # every node's health, as diagnostic_updater's
}
EXPECTED_SERVICES = {
    f"{NS}/reset_scene": "pickcell_interfaces/srv/ResetScene",
    f"{NS}/camera/render_scene": "pickcell_interfaces/srv/RenderScene",
    f"{NS}/camera/capture": "std_srvs/srv/Trigger",
    f"{NS}/capture_frame": "std_srvs/srv/Trigger",
    f"{NS}/compute_reward": "pickcell_interfaces/srv/ComputeReward",
}


def test_graph_has_every_node_topic_service_and_action(graph):
    g, probe = graph

    def complete() -> bool:
        nodes = {f"{ns}/{n}" for n, ns in probe.get_node_names_and_namespaces()}
        topics = dict(probe.get_topic_names_and_types())
        services = dict(probe.get_service_names_and_types())
        return (
            {f"{NS}/{n}" for n in ("executor", "camera", "expert", "reward", "recorder")} <= nodes
            and all(topics.get(t) == [ty] for t, ty in EXPECTED_TOPICS.items())
            and all(services.get(s) == [ty] for s, ty in EXPECTED_SERVICES.items())
            and (f"{NS}/execute_pick", ["pickcell_interfaces/action/ExecutePick"]) in get_action_names_and_types(probe)
        )

    spin_until(probe, complete, graph=g)


def reset(probe, seed: int, mode: str = "side") -> int:
    client = probe.create_client(ResetScene, f"{NS}/reset_scene")
    spin_until(probe, client.service_is_ready)
    future = client.call_async(ResetScene.Request(seed=seed, mode=mode))
    spin_until(probe, future.done)
    assert future.result().success, future.result().message
    return future.result().episode


def test_expert_episode_through_the_graph_matches_in_process_and_is_recorded(graph):
    g, probe = graph
    results: list[PickResult] = []
    ended: list[EpisodeEvent] = []
    probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100)
    probe.create_subscription(EpisodeEvent, f"{NS}/episode", ended.append, LATCHED)
    for topic in RECORDED_TOPICS:  # as `pickcell up` does: the recorder listens before the reset
        name = f"{NS}/{topic}"
        spin_until(probe, lambda n=name: "recorder" in {i.node_name for i in probe.get_subscriptions_info_by_topic(n)}, 60, g)
    episode = reset(probe, seed=3)
    spin_until(
        probe,
        lambda: any(e.episode == episode and e.event == e.ENDED for e in ended) and len([r for r in results if r.episode == episode]) >= 42,
        300,
        g,
    )
    graph_picks = [(r.row, r.col, r.outcome) for r in results if r.episode == episode]

    cell = PickingCell()
    local = run_episode(cell, "expert", 3, "side")
    cell.close()
    codes = {"success": PickResult.SUCCESS}
    assert [(a["pixel"][0], a["pixel"][1], codes.get(a["outcome"], -1)) for a in local["per_attempt"]] == graph_picks

    time.sleep(2.0)  # the recorder closes an ended episode's bag after close_delay_s
    bag = g.record_dir / "cell_0" / f"episode_{episode:04d}_seed_3"
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    frames = [m for t, _, m in read_messages(bag, store) if t == f"{NS}/camera/color/image_raw"]
    picks = [m for t, _, m in read_messages(bag, store) if t == f"{NS}/pick_result"]
    assert_episode_frames(frames, picks)
    assert frames[0].encoding == "rgb8" and (frames[0].height, frames[0].width) == (160, 160)

    from mcap.reader import make_reader  # an independent reader
    from mcap_ros2.decoder import DecoderFactory

    with next(bag.glob("*.mcap")).open("rb") as f:
        topics = [channel.topic for _, channel, _, _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert topics.count(f"{NS}/camera/color/image_raw") == len(frames) and topics.count(f"{NS}/pick_result") == 42


def key(stamp: Time) -> tuple[int, int]:
    return stamp.sec, stamp.nanosec


def assert_episode_frames(frames: list, picks: list) -> None:
    """A bag's frames of a 42-pick episode: every pick's frame in order, then the last. A frame
    before the first pick's is one the expert asked for again while it could not act yet
    (actor.py: once a second, e.g. when the episode's first frame beat its start event)."""
    stamps, chosen = [key(f.header.stamp) for f in frames], [key(p.frame_stamp) for p in picks]
    assert len(picks) == 42 and set(chosen) <= set(stamps) and len(set(stamps)) == len(stamps)
    first = stamps.index(chosen[0])
    assert stamps[first:-1] == chosen and stamps[-1] not in chosen


def latest_frame_stamp(probe, depth_topic: str = f"{NS}/{DEPTH_TOPIC}") -> Time:
    """The stamp of a frame the executor has the camera render now (asked again until one
    arrives: the depth topic is best effort)."""
    got = []
    sub = probe.create_subscription(Image, depth_topic, got.append, qos_profile_sensor_data)
    from std_srvs.srv import Trigger

    client = probe.create_client(Trigger, f"{NS}/capture_frame")
    spin_until(probe, lambda: client.service_is_ready() and sub.get_publisher_count() >= 1)
    for _ in range(12):  # a minute at most
        future = client.call_async(Trigger.Request())
        spin_until(probe, future.done)
        assert future.result().success, future.result().message
        waited_until = time.monotonic() + 5.0
        spin_until(probe, lambda t=waited_until: bool(got) or time.monotonic() > t)
        if got:
            break
    assert got, "no frame after 12 capture requests"
    settled = time.monotonic() + 0.5  # a frame rendered before ours may have come first
    spin_until(probe, lambda: time.monotonic() > settled)
    probe.destroy_subscription(sub)
    return max((m.header.stamp for m in got), key=lambda t: (t.sec, t.nanosec))


def send_goal(probe, row: float, col: float, stamp: Time, pose: PoseStamped | None = None) -> ExecutePick.Result | None:
    """The goal's result, or None if the executor refused the goal."""
    client = ActionClient(probe, ExecutePick, f"{NS}/execute_pick")
    spin_until(probe, client.server_is_ready)
    goal = ExecutePick.Goal(row=row, col=col, frame_stamp=stamp, pose=pose or PoseStamped())
    sent = client.send_goal_async(goal)
    spin_until(probe, sent.done)
    if not sent.result().accepted:
        client.destroy()
        return None
    result = sent.result().get_result_async()
    spin_until(probe, result.done)
    client.destroy()
    return result.result().result


def test_bad_goals_are_refused_with_a_reason_and_nothing_moves(graph):
    g, probe = graph
    executor = g.find(0, "executor")
    os.kill(g.find(0, "expert").popen.pid, signal.SIGSTOP)  # the actor must not act meanwhile
    try:
        reset(probe, seed=5)
        results = []
        probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100)
        stamp = latest_frame_stamp(probe)
        refused_before = executor.log_path.read_text().count("refused goal (")
        old = Time(sec=stamp.sec - 1, nanosec=stamp.nanosec)
        cases = [(160.0, 3.0, stamp, "160.0 is not a pixel"), (math.nan, 3.0, stamp, "nan is not a pixel")]
        cases += [(2.5, 3.0, stamp, "2.5 is not a pixel"), (40.0, 80.0, old, "stale frame")]
        for row, col, on, reason in cases:
            assert send_goal(probe, row, col, on) is None  # refused in the goal callback
            assert reason in executor.log_path.read_text()
        queue = QoSProfile(depth=100)  # this client keeps every answer too
        client = ActionClient(probe, ExecutePick, f"{NS}/execute_pick", goal_service_qos_profile=queue)
        spin_until(probe, client.server_is_ready)
        burst = [client.send_goal_async(ExecutePick.Goal(row=float(200 + i), col=3.0, frame_stamp=stamp)) for i in range(40)]
        spin_until(probe, lambda: all(f.done() for f in burst), 60, g)  # an answer for each
        assert not any(f.result().accepted for f in burst)
        client.destroy()
        spin_until(probe, lambda: True)
        assert not results  # no attempt happened
        assert executor.log_path.read_text().count("refused goal (") - refused_before == len(cases) + 40  # each logged
    finally:
        os.kill(g.find(0, "expert").popen.pid, signal.SIGCONT)


def test_bad_image_on_the_actor_input_is_logged_and_dropped(graph, twin_camera):
    """Bad frames from the probe are refused as another node's; from a node named like the
    camera, for what is wrong with them."""
    g, probe = graph
    expert = g.find(0, "expert")
    stray = probe.create_publisher(Image, f"{NS}/camera/color/image_raw", qos_profile_sensor_data)
    spin_until(probe, lambda: stray.publish(Image()) or "refused /cell_0/camera/color/image_raw from /probe" in expert.log_path.read_text())
    pub = twin_camera.create_publisher(Image, f"{NS}/camera/color/image_raw", qos_profile_sensor_data)
    bad = (
        Image(height=10, width=10, encoding="rgb8", step=30, data=bytes(300)),
        Image(height=160, width=160, encoding="mono8", step=160, data=bytes(25600)),
    )

    def logged() -> bool:
        for msg in bad:  # best effort: publish until the actor has seen both
            pub.publish(msg)
        text = expert.log_path.read_text()
        return "dropped rgb image: image is 10x10" in text and "'mono8'" in text

    spin_until(probe, logged, graph=g)
    assert expert.popen.poll() is None


def test_killed_actor_leaves_the_cell_running_and_a_restarted_one_continues(graph):
    g, probe = graph
    results = []
    probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100)
    episode = reset(probe, seed=6)
    spin_until(probe, lambda: len([r for r in results if r.episode == episode]) >= 5, 120, g)
    expert = g.find(0, "expert")
    expert.popen.send_signal(signal.SIGKILL)
    expert.popen.wait()
    g.processes.remove(expert)
    time.sleep(1.0)
    assert g.find(0, "executor").popen.poll() is None and g.find(0, "camera").popen.poll() is None
    done_before = len([r for r in results if r.episode == episode])
    g.spawn(0, "expert", [])
    spin_until(probe, lambda: len([r for r in results if r.episode == episode]) >= 42, 300, g)
    steps = [r.step for r in results if r.episode == episode]
    assert steps == list(range(42)) and done_before < 42  # continued, nothing repeated or lost
    assert results[-1].picked >= 41


def test_future_stamps_bad_poses_and_unrequested_frames_are_refused_and_the_episode_goes_on(graph, twin_camera):
    g, probe = graph
    expert, executor = g.find(0, "expert"), g.find(0, "executor")
    results = []
    probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100)
    parts = ("color", "depth", "segmentation")
    pubs = {part: twin_camera.create_publisher(Image, f"{NS}/{CAMERA_TOPICS[part]}", qos_profile_sensor_data) for part in parts}
    poses_pub = probe.create_publisher(ParcelPoses, f"{NS}/parcel_poses", 5)
    os.kill(expert.popen.pid, signal.SIGSTOP)  # the actor must not act meanwhile
    try:
        episode = reset(probe, seed=8)
        now = probe.get_clock().now().to_msg()  # a depth frame the executor never asked for
        unrequested = image_msg(np.full((160, 160), 0.5, np.float32), "32FC1", Header(stamp=now))
        for _ in range(3):
            pubs["depth"].publish(unrequested)
            spin_until(probe, lambda: True)
        assert send_goal(probe, 80.0, 80.0, now) is None and "stale frame" in executor.log_path.read_text()
    finally:
        os.kill(expert.popen.pid, signal.SIGCONT)
    far = Header(stamp=Time(sec=2**31 - 1))  # a frame from 2038 on every input, and poses short of one
    poisoned = [
        (pubs["color"], image_msg(np.zeros((160, 160, 3), np.uint8), "rgb8", far)),
        (pubs["depth"], image_msg(np.full((160, 160), 0.5, np.float32), "32FC1", far)),
        (pubs["segmentation"], image_msg(np.zeros((160, 160), np.int32), "32SC1", far)),
    ]
    short = ParcelPoses(header=Header(stamp=now), ids=[1, 2], poses=[Pose()])

    def logged() -> bool:
        for pub, msg in poisoned:
            pub.publish(msg)
        poses_pub.publish(short)
        text = expert.log_path.read_text()
        return "ahead of this node's clock" in text and "2 ids and 1 poses" in text and "ahead of" in executor.log_path.read_text()

    spin_until(probe, logged, graph=g)
    spin_until(probe, lambda: len([r for r in results if r.episode == episode]) >= 42, 300, g)
    mine = [r for r in results if r.episode == episode]
    assert [r.step for r in mine] == list(range(42)) and mine[-1].picked >= 41
    assert expert.popen.poll() is None and executor.popen.poll() is None


def test_a_parameter_set_at_run_time_takes_effect_or_is_refused(graph):
    """Every declared parameter of every node of the cell, set to the value it has: only
    those the node applies while it runs are accepted, the others are read-only."""
    _, probe = graph
    runtime = {"reward": {"lambda1", "lambda2", "style_on"}}
    for name in ("executor", "camera", "reward", "recorder", "expert"):
        check_parameter_sets(probe, f"{NS}/{name}", runtime.get(name, set()))


def test_the_reward_node_takes_all_of_an_atomic_set_or_none_of_it(graph):
    """A request with a value the node cannot take is refused whole, its good values unapplied."""
    _, probe = graph
    client = AsyncParameterClient(probe, f"{NS}/reward")
    spin_until(probe, client.services_are_ready)

    def answer(future):
        spin_until(probe, future.done)
        return future.result()

    refused = answer(client.set_parameters_atomically([Parameter("lambda2", value=1.5), Parameter("style_on", value="failures")]))
    assert not refused.result.successful and "style_on must be one of" in refused.result.reason
    assert [v.double_value for v in answer(client.get_parameters(["lambda2"])).values] == [0.0]
    taken = answer(client.set_parameters_atomically([Parameter("lambda2", value=1.5), Parameter("style_on", value="success")]))
    assert taken.result.successful, taken.result.reason
    assert [v.string_value for v in answer(client.get_parameters(["style_on"])).values] == ["success"]
    reset = answer(client.set_parameters_atomically([Parameter("lambda2", value=0.0), Parameter("style_on", value="all")]))
    assert reset.result.successful


def test_reward_requests_that_are_not_a_pick_transition_are_refused_with_a_reason(graph):
    _, probe = graph
    client = probe.create_client(ComputeReward, f"{NS}/compute_reward")
    spin_until(probe, client.service_is_ready)

    def ask(request: ComputeReward.Request) -> ComputeReward.Response:
        future = client.call_async(request)
        spin_until(probe, future.done)
        return future.result()

    def request(size: tuple[int, int] = (64, 64), outcome: int = PickResult.SUCCESS, error_m: float = 0.01) -> ComputeReward.Request:
        frame = image_msg(np.zeros((64, 64, 3), np.uint8), "rgb8", Header())
        r = ComputeReward.Request(state=frame, next_state=image_msg(np.zeros((*size, 3), np.uint8), "rgb8", Header()))
        r.result.outcome, r.result.accuracy_error_m = outcome, error_m
        return r

    good = ask(request())
    assert good.success and good.message == "" and math.isclose(good.task_reward, 1.0 - 2 * 0.01, rel_tol=1e-6)
    assert ask(request(outcome=PickResult.NO_CONTACT, error_m=math.nan)).success
    refused = {
        "rgb8 images of one square size": [ComputeReward.Request(), request(size=(32, 32))],
        "not the outcome of a pick": [request(outcome=PickResult.REJECTED), request(outcome=99)],
        "of a successful pick is not in": [request(error_m=e) for e in (5.0, -1.0, math.inf, math.nan)],
    }
    for reason, requests in refused.items():
        for r in requests:
            answer = ask(r)
            assert not answer.success and reason in answer.message and answer.task_reward == 0.0, answer.message


def test_a_launch_file_node_name_leaves_one_node_of_each_name(graph):
    """ros2 launch names a node with ``-r __node:=NAME``, a remap of every node of the
    process: the executor's camera-side helper keeps its own name."""
    g, probe = graph
    procs = [  # the executor waits for its camera's camera_info
        subprocess.Popen(
            [str(BIN / name), "--ros-args", "-r", "__ns:=/launched", "-r", f"__node:={name}"],
            env=processes.isolated_env(g.domain_id),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for name in ("camera", "executor")
    ]
    try:
        names = lambda: [n for n, ns in probe.get_node_names_and_namespaces() if ns == "/launched"]  # noqa: E731
        spin_until(probe, lambda: len(names()) >= 3, graph=g)
        assert sorted(names()) == ["_executor_camera_io", "camera", "executor"] and all(p.poll() is None for p in procs)
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=30)


def test_unknown_or_out_of_range_parameter_stops_the_node_with_its_name(tmp_path):
    env = processes.isolated_env(free_domain_id())
    proc = subprocess.run([str(BIN / "reward"), "--ros-args", "-p", "lambda_one:=2.0"], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "lambda_one" in proc.stderr
    proc = subprocess.run([str(BIN / "camera"), "--ros-args", "-p", "obs_size:=4"], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "obs_size" in proc.stderr
    proc = subprocess.run(
        [str(BIN / "camera"), "--ros-args", "-p", "render_path:=gpu"], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode != 0 and "render_path" in proc.stderr and "fast" in proc.stderr
    alone = [str(BIN / "executor"), "--ros-args", "-r", "__ns:=/nowhere", "-p", "camera_wait_s:=1.0", "-p", "obs_size:=64"]
    proc = subprocess.run(alone, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "'obs_size'" in proc.stderr  # the camera's alone
    proc = subprocess.run(alone[:-2], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no camera_info on /nowhere/camera/aligned_depth_to_color/camera_info within 1 s" in proc.stderr


@pytest.mark.slow
def test_two_cells_run_side_by_side_with_independent_scores(tmp_path):
    proc = subprocess.run(
        [
            str(BIN / "pickcell"),
            "up",
            "--cells",
            "2",
            "--episodes",
            "1",
            "--seed",
            "10",
            "--mode",
            "side_top",
            "--json",
            "--log-dir",
            str(tmp_path),
            "--domain-id",
            str(free_domain_id() + 1),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summaries = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert sorted((s["cell"], s["seed"]) for s in summaries) == [(0, 10), (1, 11)]
    for s in summaries:
        cell = PickingCell()
        local = run_episode(cell, "expert", s["seed"], "side_top")
        cell.close()
        assert [a["pixel"] for a in s["per_attempt"]] == [a["pixel"] for a in local["per_attempt"]]
        assert s["picked"] == local["picked"] and s["outcomes"] == local["outcomes"]


@pytest.mark.slow
def test_record_expert_writes_one_complete_bag_per_episode(tmp_path):
    """At 64 px, set on the camera alone: the executor and the expert take the size and the
    intrinsics from its camera_info, and pick as the in-process cell does at 64 px."""
    proc = subprocess.run(
        [
            str(BIN / "pickcell"),
            "record-expert",
            "--episodes",
            "2",
            "--obs-size",
            "64",
            "--out",
            str(tmp_path / "bags"),
            "--seed",
            "30",
            "--log-dir",
            str(tmp_path / "logs"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=processes.isolated_env(free_domain_id() + 2),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "recorded 2 episodes" in proc.stdout and "pick/s" in proc.stderr  # the progress bar
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    bags = sorted((tmp_path / "bags" / "cell_0").iterdir())
    assert [b.name for b in bags] == ["episode_0001_seed_30", "episode_0002_seed_31"]
    for seed, bag in zip((30, 31), bags, strict=True):
        messages = list(read_messages(bag, store))
        assert_episode_frames(
            [m for t, _, m in messages if t == f"{NS}/camera/color/image_raw"], [m for t, _, m in messages if t == f"{NS}/pick_result"]
        )
        assert is_complete(bag)
        frame = next(m for t, _, m in messages if t == f"{NS}/camera/color/image_raw")
        info = next(m for t, _, m in messages if t == f"{NS}/camera/color/camera_info")
        assert (frame.height, frame.width, info.height, info.width) == (64, 64, 64, 64)
        cell = PickingCell(64)
        local = run_episode(cell, "expert", seed, "side")
        cell.close()
        picks = [m for t, _, m in messages if t == f"{NS}/pick_result"]
        assert [[p.row, p.col] for p in picks] == [a["pixel"] for a in local["per_attempt"]]
        with Reader(bag) as reader:  # the publishers' QoS, for playback
            qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert [q.durability.name for q in qos[f"{NS}/episode"]] == ["TRANSIENT_LOCAL"]
        assert [q.reliability.name for q in qos[f"{NS}/camera/color/image_raw"]] == ["BEST_EFFORT"]


@pytest.mark.slow
def test_a_record_all_bag_has_the_viewer_topics_and_a_tf_tree_that_matches_pybullet(tmp_path):
    """robot_description, tf_static, tf, joint_states and the cell's clock in the bag with the
    publishers' QoS; read with the mcap reader: the tree connects base_link to the camera's
    optical frame and to the suction cup (frames prefixed cell_0/), whose pose from tf matches
    PyBullet's for the recorded joints within 1 mm at each pick. Recorded with --sim-time: every stamp and message time is
    the cell's simulated clock, frames and results stamped apart, and the episode is the
    in-process one."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from pickcell_core.sim.frames import CAMERA_FRAME, compose
    from pickcell_core.sim.world import World

    args = ["record-expert", "--episodes", "1", "--record-all", "--sim-time", "--seed", "40", "--out", str(tmp_path / "bags")]
    proc = subprocess.run(
        [str(BIN / "pickcell"), *args, "--log-dir", str(tmp_path / "logs")],
        capture_output=True,
        text=True,
        timeout=600,
        env=processes.isolated_env(free_domain_id() + 30),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (bag,) = (tmp_path / "bags" / "cell_0").iterdir()
    with Reader(bag) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    for topic in ("tf_static", "robot_description"):
        assert [q.durability.name for q in qos[f"{NS}/{topic}"]] == ["TRANSIENT_LOCAL"], topic
    assert [q.durability.name for q in qos[f"{NS}/tf"]] == ["VOLATILE"] and f"{NS}/joint_states" in qos
    messages: dict[str, list] = {}
    with next(bag.glob("*.mcap")).open("rb") as f:
        for _, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            messages.setdefault(channel.topic.removeprefix(f"{NS}/"), []).append((message.log_time, decoded))
    assert '<robot name="kr70">' in messages["robot_description"][0][1].data
    assert {m.header.frame_id for _, m in messages["camera/color/image_raw"]} == {f"cell_0/{CAMERA_FRAME}"}
    assert {m.header.frame_id for _, m in messages["pick_result"]} == {"cell_0/base_link"}
    assert {m.header.frame_id for _, m in messages["joint_states"]} == {""}  # joints, not a frame
    clock_ns = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in messages["clock"]]
    assert clock_ns == sorted(clock_ns) and 0 < clock_ns[-1] < 10**14  # simulated: hours at most, not the wall clock's 1.8e18 ns
    for topic in ("camera/color/image_raw", "pick_result"):
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in messages[topic]]
        assert stamps == sorted(set(stamps)) and stamps[-1] <= clock_ns[-1], topic  # one stamp per world state
    assert max(t for ts in messages.values() for t, _ in ts) < 10**14  # the recorder's times too
    cell = PickingCell()
    local = run_episode(cell, "expert", 40, "side")
    cell.close()
    assert [(m.row, m.col) for _, m in messages["pick_result"]] == [tuple(a["pixel"]) for a in local["per_attempt"]]

    def transforms(msg) -> list:  # (parent, child, ...) with the cell's frame prefix checked and taken off
        assert all(t.header.frame_id.startswith("cell_0/") and t.child_frame_id.startswith("cell_0/") for t in msg.transforms)
        return [
            (
                t.header.frame_id.removeprefix("cell_0/"),
                t.child_frame_id.removeprefix("cell_0/"),
                (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z),
                (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w),
            )
            for t in msg.transforms
        ]

    static = [t for _, m in messages["tf_static"] for t in transforms(m)]
    camera, _ = compose(static, CAMERA_FRAME)
    assert {(p, c) for p, c, _, _ in static} >= {("base_link", CAMERA_FRAME), ("flange", "suction_cup")}
    assert np.allclose(camera, [-0.205, 0.859, 1.764])
    picks = [t for t, _ in messages["pick_result"]]
    assert len(picks) == 42
    world = World()
    joints = {(m.header.stamp.sec, m.header.stamp.nanosec): m for _, m in messages["joint_states"]}
    checked = 0
    for pick_ns in picks:  # the arm's state last sent before each pick's result
        _, tf = max(((t, m) for t, m in messages["tf"] if t <= pick_ns), key=lambda x: x[0])
        stamp = tf.transforms[0].header.stamp
        state = joints[(stamp.sec, stamp.nanosec)]
        assert len(state.velocity) == 6
        world.reset_joints(np.array(state.position))
        cup = pb.getLinkState(world.robot_id, world.cup_link, computeForwardKinematics=True, physicsClientId=world.client_id)[4]
        from_tf, _ = compose(static + transforms(tf), "suction_cup")
        assert np.linalg.norm(from_tf - np.array(cup)) < 1e-3, (from_tf, cup)
        checked += 1
    world.close()
    assert checked == 42
