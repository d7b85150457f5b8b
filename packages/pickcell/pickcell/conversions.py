"""numpy <-> ROS messages for the cell's images, camera info and poses."""

from __future__ import annotations

import importlib
import math
import zlib

import cv2
import numpy as np
import pybullet as pb
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion, TransformStamped, Vector3
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Intrinsics
from pickcell_core.sim.frames import Transform
from pickcell_core.sim.primitives import Outcome
from pickcell_interfaces.msg import ParcelPoses, PickResult

ENCODINGS = {"rgb8": (np.uint8, 3), "32FC1": (np.float32, 1), "32SC1": (np.int32, 1)}
FUTURE_STAMP_TOLERANCE_S = 1.0  # a frame stamped later than the receiver's clock by more is refused
UNIT_QUATERNION_TOLERANCE = 1e-3
# image_transport's compressed plugin: the topic's suffix and the format of a lossless rgb8 frame
COMPRESSED_SUFFIX = "/compressed"
PNG_FORMAT = "rgb8; png compressed bgr8"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_RGB8 = bytes((8, 2, 0, 0, 0))  # IHDR: bit depth 8, colour type 2 (RGB), deflate, adaptive filters, no interlace


OUTCOME_CODES = {o.value: getattr(PickResult, o.name) for o in Outcome}  # name -> PickResult constant
OUTCOME_NAMES = {code: name for name, code in OUTCOME_CODES.items()} | {PickResult.REJECTED: "rejected"}


def image_msg(array: np.ndarray, encoding: str, header: Header) -> Image:
    """sensor_msgs/Image of an H x W (x C) array in one of ENCODINGS."""
    dtype, channels = ENCODINGS[encoding]
    data = np.ascontiguousarray(array, dtype=dtype)
    height, width = data.shape[:2]
    return Image(
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * data.itemsize,
        data=data.tobytes(),
    )


def image_array(msg: Image, encoding: str, size_px: int) -> np.ndarray:
    """The array of an Image, or ValueError saying what is wrong with it."""
    if msg.encoding != encoding:
        raise ValueError(f"image encoding is {msg.encoding!r}, expected {encoding!r}")
    if (msg.height, msg.width) != (size_px, size_px):
        raise ValueError(f"image is {msg.height}x{msg.width}, expected {size_px}x{size_px}")
    dtype, channels = ENCODINGS[encoding]
    expected = size_px * size_px * channels * np.dtype(dtype).itemsize
    if len(msg.data) != expected or msg.step != size_px * channels * np.dtype(dtype).itemsize:
        raise ValueError(f"image has {len(msg.data)} bytes with step {msg.step}, expected {expected}")
    array = np.frombuffer(bytes(msg.data), dtype=dtype)
    return array.reshape((size_px, size_px, channels) if channels > 1 else (size_px, size_px))


def compressed_msg(rgb: np.ndarray, header: Header) -> CompressedImage:
    """sensor_msgs/CompressedImage of an H x W x 3 uint8 RGB array, PNG (lossless: the
    receiver gets the same pixels), as image_transport's compressed plugin writes it."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR))
    assert ok, "OpenCV failed to encode a PNG"
    return CompressedImage(header=header, format=PNG_FORMAT, data=png.tobytes())


def compressed_array(msg: CompressedImage, size_px: int) -> np.ndarray:
    """The RGB array of a PNG CompressedImage of size_px x size_px, or ValueError saying
    what is wrong with it. The size in its header is checked before it is decoded (no
    image is inflated that is not the one expected)."""
    if msg.format != PNG_FORMAT:
        raise ValueError(f"compressed image format is {msg.format[:60]!r}, expected {PNG_FORMAT!r}")
    data = bytes(msg.data)
    limit = 2 * size_px * size_px * 3 + 4096  # PNG of the worst (random) image stays well below
    if len(data) > limit or len(data) < 33 or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError(f"compressed image of {len(data)} bytes is not a PNG of at most {limit} bytes")
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if (height, width) != (size_px, size_px):
        raise ValueError(f"compressed image is {height}x{width}, expected {size_px}x{size_px}")
    if data[24:29] != PNG_RGB8:
        raise ValueError(f"compressed image is not a plain 8-bit RGB PNG (IHDR depth, colour type, methods {list(data[24:29])})")
    inflated = png_inflated_bytes(data, size_px * (1 + 3 * size_px))
    if inflated != size_px * (1 + 3 * size_px):
        raise ValueError(f"compressed image's pixel data inflate to {inflated} bytes, not the {size_px * (1 + 3 * size_px)} of its size")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape != (size_px, size_px, 3):
        raise ValueError("compressed image does not decode to a colour image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def png_inflated_bytes(png: bytes, expected: int) -> int:
    """How many bytes the IDAT chunks of ``png`` inflate to, counting no further than
    ``expected`` + 1 (a small body that inflates to far more is not decoded); -1 if its
    chunks or its zlib stream are broken."""
    body, at = b"", 8
    while at + 8 <= len(png):
        length, kind = int.from_bytes(png[at : at + 4], "big"), png[at + 4 : at + 8]
        if at + 12 + length > len(png):
            return -1
        body += png[at + 8 : at + 8 + length] if kind == b"IDAT" else b""
        at += 12 + length
        if kind == b"IEND":
            break
    try:
        return len(zlib.decompressobj().decompress(body, expected + 1))
    except zlib.error:
        return -1


def received_image(msg: Image, encoding: str, size_px: int, now_ns: int) -> np.ndarray:
    """The array of an Image that arrived at a node whose clock reads ``now_ns``, or
    ValueError saying what is wrong with it (its stamp, see ``check_stamp``, or its contents)."""
    check_stamp(msg.header.stamp, now_ns)
    return image_array(msg, encoding, size_px)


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
        p, q = pose.position, pose.orientation
        values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"the pose of parcel {i} is not finite")
        if abs(math.hypot(q.x, q.y, q.z, q.w) - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise ValueError(f"the orientation of parcel {i} is not a unit quaternion")
    return {i: pose_arrays(pose) for i, pose in zip(msg.ids, msg.poses, strict=True)}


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
