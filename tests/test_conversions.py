"""Message checks of the nodes' inputs (pure message objects, no DDS)."""

from __future__ import annotations

import math

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from std_msgs.msg import Header

from pickcell.conversions import check_stamp, parcel_poses, pose_msg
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
        "not a unit quaternion": ParcelPoses(ids=[1], poses=[pose_msg((1.0, 0.0, 0.5), (0.0, 0.0, 0.0, 2.0))]),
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
