"""The camera as a depth-camera driver's, and the pick as a pose (issue 20).

The cell's camera topics renamed to a realsense-ros driver's (``/camera/camera/...``) by
remapping alone, depth sent as 16UC1 millimetres: an expert episode through the graph is the
in-process one, every pick's published PoseStamped (from depth, camera_info and tf_static only)
lies within 2 mm of the simulator's point for that pixel (its ray met with the true parcel poses), and a pose goal picks the parcel the
pixel goal picked.
"""

from __future__ import annotations

import copy
import os
import signal

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from visualization_msgs.msg import MarkerArray

from pickcell.conversions import pose_arrays
from pickcell.graph import processes
from pickcell.qos import LATCHED
from pickcell_core.episode import run_episode
from pickcell_core.pick_pose import approach_axis
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector, observation_intrinsics
from pickcell_core.sim.cell import PickingCell
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC, DEPTH_INFO_TOPIC, DEPTH_TOPIC
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses, PickResult

from .conftest import free_domain_id, running_graph, spin_until
from .test_graph import NS, latest_frame_stamp, reset, send_goal

DRIVER = "/camera/camera"  # realsense-ros 4.x: its node "camera" in namespace /camera
DRIVER_TOPICS = {t: f"{DRIVER}/{t.removeprefix('camera/')}" for t in (COLOR_TOPIC, COLOR_INFO_TOPIC, DEPTH_TOPIC, DEPTH_INFO_TOPIC)}
REMAPS = [arg for t, driver in DRIVER_TOPICS.items() for arg in ("-r", f"{t}:={driver}")]
SEED = 4


def surface_point(deproject: Deprojector, row: int, col: int, wall: ParcelPoses) -> np.ndarray:
    """The simulator's point of a pixel: where its ray first meets a parcel of the frame's true
    poses (a cube of PARCEL_EDGE_M; the slab method), with no depth image involved."""
    origin = deproject.position_m
    direction = deproject.pixel_xyz(row, col, 1.0) - origin
    nearest = np.inf
    for pose in wall.poses:
        centre, rotation = pose_arrays(pose)
        o, d = rotation.T @ (origin - centre), rotation.T @ direction
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-C.PARCEL_EDGE_M / 2 - o) / d, (C.PARCEL_EDGE_M / 2 - o) / d
        enter, leave = np.nanmax(np.minimum(t1, t2)), np.nanmin(np.maximum(t1, t2))
        if enter <= leave and enter > 0:
            nearest = min(nearest, enter)
    assert np.isfinite(nearest), f"the ray of pixel ({row}, {col}) meets no parcel"
    return origin + nearest * direction


@pytest.fixture(scope="module")
def driver_graph(tmp_path_factory):
    domain = free_domain_id() + 18
    node_args = {"camera": [*REMAPS, "-p", "depth_encoding:=16UC1"], "executor": REMAPS, "expert": REMAPS}
    logs = tmp_path_factory.mktemp("logs")
    yield from running_graph(processes.Graph(cells=1, actor="expert", domain_id=domain, log_dir=logs, node_args=node_args))


def test_a_driver_named_16uc1_camera_gives_the_in_process_episode_and_every_pick_as_a_pose_within_2_mm(driver_graph):
    g, probe = driver_graph
    results, ended, poses, markers, depth, walls_seen = [], [], [], [], [], []
    probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, 100)
    probe.create_subscription(EpisodeEvent, f"{NS}/episode", ended.append, LATCHED)
    probe.create_subscription(Image, DRIVER_TOPICS[DEPTH_TOPIC], depth.append, qos_profile_sensor_data)
    subs = [probe.create_subscription(ParcelPoses, f"{NS}/parcel_poses", walls_seen.append, 100)]
    subs += [probe.create_subscription(PoseStamped, f"{NS}/expert/pick_pose", poses.append, 100)]
    subs += [probe.create_subscription(MarkerArray, f"{NS}/expert/markers", markers.append, 100)]
    spin_until(probe, lambda: all(sub.get_publisher_count() >= 1 for sub in subs), 60, g)  # matched: none of the first is lost
    episode = reset(probe, seed=SEED)
    spin_until(probe, lambda: any(e.episode == episode and e.event == e.ENDED for e in ended), 300, g)
    try:
        spin_until(probe, lambda: len(poses) >= 42, 30, g)
    except AssertionError:
        raise AssertionError(f"{len(poses)} poses, {len(results)} results, {len(markers)} markers") from None
    topics = dict(probe.get_topic_names_and_types())
    assert all(driver in topics for driver in DRIVER_TOPICS.values()) and not any(f"{NS}/{t}" in topics for t in DRIVER_TOPICS)
    assert depth and depth[0].encoding == "16UC1"

    cell = PickingCell()
    local = run_episode(cell, "expert", SEED, "side")
    cell.close()
    codes = {"success": PickResult.SUCCESS}
    picks = [r for r in results if r.episode == episode]
    assert [(r.row, r.col, r.outcome) for r in picks] == [(*a["pixel"], codes.get(a["outcome"], -1)) for a in local["per_attempt"]]

    assert len(poses) == 42 and all(p.header.frame_id == "cell_0/base_link" for p in poses)
    assert [(p.header.stamp.sec, p.header.stamp.nanosec) for p in poses] == [(r.frame_stamp.sec, r.frame_stamp.nanosec) for r in picks]
    deproject = Deprojector(observation_intrinsics(160))  # the simulator's camera
    walls = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in walls_seen}
    points = [surface_point(deproject, r.row, r.col, walls[(r.frame_stamp.sec, r.frame_stamp.nanosec)]) for r in picks]
    gaps_m = [
        np.linalg.norm([p.pose.position.x - q[0], p.pose.position.y - q[1], p.pose.position.z - q[2]])
        for p, q in zip(poses, points, strict=True)
    ]
    assert max(gaps_m) < 0.002, f"the published poses lie up to {max(gaps_m) * 1000:.2f} mm from the simulator's points"
    approach = approach_axis(tuple(getattr(poses[0].pose.orientation, k) for k in "xyzw"))
    assert approach[0] > 0.9  # side picks: into the wall, along the base's +x
    arrows = [m for array in markers for m in array.markers if m.ns == "pick"]
    cubes = {m.id for m in markers[0].markers if m.ns == "parcels"}
    assert len(arrows) == 42 and len(cubes) == 42  # the first frame: the whole wall

    expert = g.find(0, "expert")
    os.kill(expert.popen.pid, signal.SIGSTOP)  # the test is the actor now
    try:
        reset(probe, seed=SEED)  # the same wall: the first pick's pose, sent as a pose goal, picks its parcel
        stamp = latest_frame_stamp(probe, DRIVER_TOPICS[DEPTH_TOPIC])
        far = send_goal(probe, 5.0, 5.0, stamp, poses[0])  # refused at once, or when it runs if the depth was on its way
        assert far is None or far.outcome == PickResult.REJECTED, "a pose and a pixel that disagree must be refused"
        elsewhere = copy.deepcopy(poses[0])
        elsewhere.header.frame_id = "cell_0/camera_color_optical_frame"
        assert send_goal(probe, -1.0, -1.0, stamp, elsewhere) is None, "a pose in another frame must be refused"
        posed = send_goal(probe, -1.0, -1.0, stamp, poses[0])
        assert posed is not None and posed.parcel_id == picks[0].parcel_id and posed.outcome == PickResult.SUCCESS
    finally:
        os.kill(expert.popen.pid, signal.SIGCONT)
    log = g.find(0, "executor").log_path.read_text()
    assert "disagree" in log and "this executor takes poses in 'cell_0/base_link'" in log
