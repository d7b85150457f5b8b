"""actor_camera: which camera_info an actor takes, and when one is refused (no ROS)."""

from __future__ import annotations

import json

from pickcell_core.actor_camera import MAX_CAMERA_INFO_BYTES, ActorCamera, camera_text
from pickcell_core.sim.camera import Intrinsics


def _raw(size_px: int, fx_px: float) -> bytes:
    return json.dumps({"size": size_px, "fx": fx_px}).encode()


def _parse(raw: bytes) -> Intrinsics:
    """The test's stand-in for a serialised camera_info: JSON of its size and focal length."""
    try:
        d = json.loads(raw)
    except json.JSONDecodeError as err:
        raise RuntimeError("not a camera_info") from err
    if d["fx"] <= 0:
        raise ValueError(f"fx {d['fx']} is not a focal length")
    return Intrinsics(d["fx"], d["fx"], d["size"] / 2 - 0.5, d["size"] / 2 - 0.5, d["size"], d["size"])


def test_a_first_camera_is_taken_and_the_same_bytes_again_are_not_read():
    cam = ActorCamera()
    k, why = cam.offer(_raw(64, 50.0), _parse, episode=None)
    assert why == "" and k.width_px == 64 and cam.raw == _raw(64, 50.0)
    cam.intrinsics = k
    assert cam.offer(_raw(64, 50.0), lambda raw: 1 / 0, episode=None) == (None, "")  # not parsed again


def test_other_bytes_of_the_same_camera_change_nothing():
    cam = ActorCamera(intrinsics=_parse(_raw(64, 50.0)), raw=_raw(64, 50.0), seen=True)
    same = json.dumps({"fx": 50.0, "size": 64}).encode()
    assert cam.offer(same, _parse, episode=3) == (None, "") and cam.raw == same and cam.seen


def test_bytes_that_are_no_camera_or_too_many_are_refused():
    cam = ActorCamera()
    assert cam.offer(b"\x00\x01", _parse, None) == (None, "not a camera_info")
    assert cam.offer(_raw(64, -1.0), _parse, None) == (None, "fx -1.0 is not a focal length")
    big = b" " * (MAX_CAMERA_INFO_BYTES + 1)
    assert cam.offer(big, _parse, None) == (None, f"{MAX_CAMERA_INFO_BYTES + 1} bytes, a pinhole camera's is at most 4096")
    assert cam.raw == b"" and cam.intrinsics is None


def test_a_change_of_camera_is_refused_during_an_episode_once_an_image_showed_the_camera():
    k64 = _parse(_raw(64, 50.0))
    cam = ActorCamera(intrinsics=k64, raw=_raw(64, 50.0), seen=True)
    k, why = cam.offer(_raw(32, 30.0), _parse, episode=7)
    assert k is None and why == "32 px, fx 30.00 px instead of 64 px, fx 50.00 px (its images') during episode 7"
    assert cam.raw == _raw(64, 50.0)  # the refused one is read again next time


def test_a_change_of_camera_is_taken_between_episodes_or_before_any_image():
    cam = ActorCamera(intrinsics=_parse(_raw(64, 50.0)), raw=_raw(64, 50.0), seen=True)
    k, why = cam.offer(_raw(32, 30.0), _parse, episode=None)
    assert why == "" and k.width_px == 32 and not cam.seen  # its images are still to come
    unseen = ActorCamera(intrinsics=_parse(_raw(64, 50.0)), raw=_raw(64, 50.0), seen=False)
    assert unseen.offer(_raw(32, 30.0), _parse, episode=7)[0].width_px == 32


def test_a_camera_reads_as_its_size_and_focal_length():
    assert camera_text(Intrinsics(123.456, 1.0, 0.0, 0.0, 160, 160)) == "160 px, fx 123.46 px"
