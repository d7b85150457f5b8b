"""numpy <-> ROS messages for the cell's camera info, stamps, poses and transforms (images: pickcell.images)."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pybullet as pb
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion, TransformStamped, Vector3
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Intrinsics
from pickcell_core.sim.frames import Transform
from pickcell_core.sim.primitives import Outcome
from pickcell_interfaces.msg import ParcelPoses, PickResult

FUTURE_STAMP_TOLERANCE_S = 1.0  # a frame stamped later than the receiver's clock by more is refused
UNIT_QUATERNION_TOLERANCE = 1e-3
MAX_TF_TRANSFORMS = 1000  # in one TFMessage (the cell's static tree has a handful)
MAX_FRAME_ID_CHARS = 256


OUTCOME_CODES = {o.value: getattr(PickResult, o.name) for o in Outcome}  # name -> PickResult constant
OUTCOME_NAMES = {code: name for name, code in OUTCOME_CODES.items()} | {PickResult.REJECTED: "rejected"}


def check_stamp(stamp: Time, now_ns: int) -> None:
    """ValueError if ``stamp`` is malformed or lies more than FUTURE_STAMP_TOLERANCE_S after
    ``now_ns`` (the receiver's clock): a frame from the future would stay the newest for good."""
    if not 0 <= stamp.nanosec < 10**9:
        raise ValueError(f"stamp nanosec = {stamp.nanosec} is not in [0, 1e9)")
    ahead_s = (stamp.sec * 10**9 + stamp.nanosec - now_ns) / 1e9
    if ahead_s > FUTURE_STAMP_TOLERANCE_S:
        raise ValueError(f"stamp {stamp.sec}.{stamp.nanosec:09d} is {ahead_s:.1f} s ahead of this node's clock")


def parcel_poses(msg: ParcelPoses) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Parcel id -> (position_m, 3x3 rotation) of a ParcelPoses, or ValueError saying what is
    wrong with it (lengths, repeated ids, non-finite values, a quaternion that is not unit)."""
    if len(msg.ids) != len(msg.poses):
        raise ValueError(f"parcel poses have {len(msg.ids)} ids and {len(msg.poses)} poses")
    if len(msg.ids) > C.N_PARCELS or len(set(msg.ids)) != len(msg.ids):
        raise ValueError(f"parcel poses name {len(msg.ids)} ids, {len(set(msg.ids))} distinct (the wall has {C.N_PARCELS})")
    for i, pose in zip(msg.ids, msg.poses, strict=True):
        check_pose(f"the pose of parcel {i}", pose.position, pose.orientation)
    return {i: pose_arrays(pose) for i, pose in zip(msg.ids, msg.poses, strict=True)}


def check_pose(what: str, position, orientation) -> None:
    """ValueError naming ``what`` unless the position (x, y, z: a Point or Vector3) and the
    orientation (a Quaternion) are finite and the orientation is a unit quaternion."""
    p, q = position, orientation
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)):
        raise ValueError(f"{what} is not finite")
    if abs(math.hypot(q.x, q.y, q.z, q.w) - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise ValueError(f"{what} has no unit quaternion")


def tf_transforms(msg: TFMessage) -> list[Transform]:
    """The (parent, child, translation_m, quaternion_xyzw) transforms of a TFMessage, or
    ValueError saying what is wrong with one (too many, a frame id too long or empty, not
    finite, no unit quaternion)."""
    if len(msg.transforms) > MAX_TF_TRANSFORMS:
        raise ValueError(f"{len(msg.transforms)} transforms in one message (at most {MAX_TF_TRANSFORMS})")
    out = []
    for t in msg.transforms:
        parent, child = t.header.frame_id, t.child_frame_id
        if not 0 < len(parent) <= MAX_FRAME_ID_CHARS or not 0 < len(child) <= MAX_FRAME_ID_CHARS:
            raise ValueError(f"a transform's frame ids have {len(parent)} and {len(child)} characters (1-{MAX_FRAME_ID_CHARS})")
        r, q = t.transform.translation, t.transform.rotation
        check_pose(f"the transform {parent[:80]} -> {child[:80]}", r, q)
        out.append((parent, child, (r.x, r.y, r.z), (q.x, q.y, q.z, q.w)))
    return out


def camera_info_msg(k: Intrinsics, header: Header) -> CameraInfo:
    """sensor_msgs/CameraInfo of pinhole intrinsics (no distortion)."""
    fx, fy, cx, cy = k.fx_px, k.fy_px, k.cx_px, k.cy_px
    return CameraInfo(
        header=header,
        height=k.height_px,
        width=k.width_px,
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def camera_intrinsics(msg: CameraInfo) -> Intrinsics:
    """The pinhole intrinsics of a camera_info, the one source of the cell's image size;
    ValueError unless it is a square image of 16-1024 px with finite, positive focal
    lengths and a principal point inside the image."""
    size = int(msg.width)
    if msg.height != msg.width or not C.MIN_OBS_SIZE_PX <= size <= C.MAX_OBS_SIZE_PX:
        raise ValueError(f"camera_info is {msg.height}x{msg.width}: expected a square image of {C.MIN_OBS_SIZE_PX}-{C.MAX_OBS_SIZE_PX} px")
    fx, cx, fy, cy = (float(msg.k[i]) for i in (0, 2, 4, 5))
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0 or not (0 <= cx <= size and 0 <= cy <= size):
        raise ValueError(f"camera_info has K = {list(msg.k)}: no pinhole camera of {size} px")
    return Intrinsics(fx, fy, cx, cy, size, size)


def camera_info_intrinsics(raw: bytes) -> Intrinsics:
    """The intrinsics of a serialised camera_info (ValueError, or rclpy's RuntimeError, if it has none)."""
    return camera_intrinsics(deserialize_message(raw, CameraInfo))


def tf_message(transforms: list[Transform], stamp: Time, prefix: str = "") -> TFMessage:
    """tf2_msgs/TFMessage of (parent, child, translation_m, quaternion_xyzw) transforms, the
    frame ids prefixed with ``prefix``."""
    msg = TFMessage()
    for parent, child, (x, y, z), (qx, qy, qz, qw) in transforms:
        t = TransformStamped(header=Header(stamp=stamp, frame_id=prefix + parent), child_frame_id=prefix + child)
        t.transform.translation = Vector3(x=float(x), y=float(y), z=float(z))
        t.transform.rotation = Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw))
        msg.transforms.append(t)
    return msg


def pose_msg(position_m: np.ndarray, quat_xyzw: tuple[float, float, float, float]) -> Pose:
    """geometry_msgs/Pose."""
    pose = Pose()
    pose.position = Point(x=float(position_m[0]), y=float(position_m[1]), z=float(position_m[2]))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(q) for q in quat_xyzw)
    return pose


def pose_arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position_m, 3x3 rotation) of a Pose."""
    q = pose.orientation
    rot = np.array(pb.getMatrixFromQuaternion([q.x, q.y, q.z, q.w])).reshape(3, 3)
    return np.array([pose.position.x, pose.position.y, pose.position.z]), rot


def message_type(name: str) -> type:
    """The rclpy message class of a ROS type name (``sensor_msgs/msg/Image``), as a graph or a bag names it."""
    package, kind, msg = name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), msg)
