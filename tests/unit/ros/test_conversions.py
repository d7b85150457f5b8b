"""Message checks of the nodes' inputs (pure message objects, no DDS)."""

from __future__ import annotations

import math
import zlib

import cv2
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from std_msgs.msg import Header

from pickcell.conversions import check_stamp, parcel_poses, pose_msg
from pickcell.images import compressed_array, compressed_msg, depth_array_m, depth_msg, image_msg
from pickcell_interfaces.msg import ParcelPoses

NOW_NS = 1_700_000_000 * 10**9


def test_a_stamp_more_than_a_second_ahead_or_with_bad_nanoseconds_is_refused():
    check_stamp(Time(sec=1_700_000_000, nanosec=900_000_000), NOW_NS)  # 0.9 s ahead: clock skew, kept
    check_stamp(Time(sec=0), NOW_NS)  # the past is not refused here
    with pytest.raises(ValueError, match="ahead of this node's clock"):
        check_stamp(Time(sec=2**31 - 1), NOW_NS)
    with pytest.raises(ValueError, match="nanosec"):
        check_stamp(Time(sec=1_700_000_000, nanosec=10**9), NOW_NS)


def test_parcel_poses_must_match_their_ids_be_finite_and_unit():
    good = ParcelPoses(ids=[3, 4], poses=[pose_msg((1.0, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0))] * 2)
    assert sorted(parcel_poses(good)) == [3, 4]
    nan = pose_msg((math.nan, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0))
    cases = {
        "2 ids and 1 poses": ParcelPoses(ids=[1, 2], poses=[Pose()]),
        "distinct": ParcelPoses(ids=[1, 1], poses=[pose_msg((1.0, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0))] * 2),
        "not finite": ParcelPoses(ids=[1], poses=[nan]),
        "has no unit quaternion": ParcelPoses(ids=[1], poses=[pose_msg((1.0, 0.0, 0.5), (0.0, 0.0, 0.0, 2.0))]),
    }
    for reason, msg in cases.items():
        with pytest.raises(ValueError, match=reason):
            parcel_poses(msg)


def test_camera_info_gives_the_image_size_and_intrinsics_or_a_reason():
    from pickcell.conversions import camera_info_msg, camera_intrinsics
    from pickcell_core.sim.camera import observation_intrinsics

    k = observation_intrinsics(64)
    assert camera_intrinsics(camera_info_msg(k, Header())) == k
    for bad, reason in (
        (dict(height=64, width=80), "square"),
        (dict(height=8, width=8), "16-1024"),
        (dict(k=[math.nan, 0.0, 32.0, 0.0, 50.0, 32.0, 0.0, 0.0, 1.0]), "no pinhole"),
        (dict(k=[-5.0, 0.0, 32.0, 0.0, 50.0, 32.0, 0.0, 0.0, 1.0]), "no pinhole"),
        (dict(k=[50.0, 0.0, 900.0, 0.0, 50.0, 32.0, 0.0, 0.0, 1.0]), "no pinhole"),
    ):
        msg = camera_info_msg(k, Header())
        for field, value in bad.items():
            setattr(msg, field, value)
        with pytest.raises(ValueError, match=reason):
            camera_intrinsics(msg)


def test_png_frames_carry_the_same_pixels_and_anything_else_is_refused_before_decoding():
    rgb = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    msg = compressed_msg(rgb, Header(frame_id="cam"))
    assert msg.format == "rgb8; png compressed bgr8" and np.array_equal(compressed_array(msg, 64), rgb)  # lossless
    with pytest.raises(ValueError, match="at most"):
        compressed_array(msg, 32)  # more bytes than a 32 px frame can take
    with pytest.raises(ValueError, match="expected 32x32"):
        compressed_array(compressed_msg(np.zeros((64, 64, 3), np.uint8), Header()), 32)  # the size in its header, read first
    bomb = compressed_msg(np.zeros((1024, 1024, 3), np.uint8), Header())  # small on the wire, large when inflated
    assert len(bomb.data) < 64 * 64 * 3
    with pytest.raises(ValueError, match="expected 64x64"):
        compressed_array(bomb, 64)
    for bad_format in ("jpeg", "rgb8; jpeg compressed bgr8", ""):
        msg.format = bad_format
        with pytest.raises(ValueError, match="format"):
            compressed_array(msg, 64)
    msg.format = "rgb8; png compressed bgr8"
    for data in (b"", b"\x89PNG\r\n\x1a\n" + b"\0" * 40, bytes(2 * 64 * 64 * 3 + 5000)):
        msg.data = data
        with pytest.raises(ValueError, match="not a PNG"):
            compressed_array(msg, 64)
    good = compressed_msg(rgb, Header()).data
    msg.data = bytes(good[:200])  # a truncated PNG whose header says 64x64
    with pytest.raises(ValueError, match="inflate to -1 bytes"):
        compressed_array(msg, 64)
    for grey in (np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint16)):  # OpenCV would decode them as colour
        msg.data = cv2.imencode(".png", grey)[1].tobytes()
        with pytest.raises(ValueError, match="not a plain 8-bit RGB PNG"):
            compressed_array(msg, 64)
    forged = bytearray(bomb.data)  # a 1024 px body under a 64 px header (with its CRC): refused before decoding
    forged[16:24] = (64).to_bytes(4, "big") * 2
    forged[29:33] = zlib.crc32(bytes(forged[12:29])).to_bytes(4, "big")
    msg.data = bytes(forged)
    with pytest.raises(ValueError, match=f"inflate to {64 * (1 + 3 * 64) + 1} bytes"):
        compressed_array(msg, 64)


def test_depth_goes_as_metres_or_driver_millimetres_and_reads_back_in_metres():
    depth_m = np.array([[0.25, 1.2345], [np.nan, 70.0]], np.float32)
    as_float = depth_array_m(depth_msg(depth_m, "32FC1", Header()), 2)
    assert np.array_equal(as_float, depth_m, equal_nan=True)
    mm = depth_msg(depth_m, "16UC1", Header())
    assert mm.encoding == "16UC1" and mm.step == 4 and len(mm.data) == 8
    back = depth_array_m(mm, 2)
    assert back.dtype == np.float32 and abs(back[0, 1] - 1.2345) <= 0.0005 + 1e-6 and back[0, 0] == 0.25
    assert math.isnan(back[1, 0]) and back[1, 1] == 65.535  # 0: no depth; beyond 65.535 m: the largest value
    with pytest.raises(ValueError, match="expected one of 32FC1, 16UC1"):
        depth_array_m(image_msg(np.zeros((2, 2, 3), np.uint8), "rgb8", Header()), 2)
    with pytest.raises(ValueError, match="is not one of"):
        depth_msg(depth_m, "mono16", Header())
