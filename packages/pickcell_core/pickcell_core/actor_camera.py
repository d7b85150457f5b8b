"""The camera an actor of the cell acts with, from the camera_info messages it receives.

A camera_info is taken serialised and read only when its bytes differ from the last one's
read (a flood of one message costs a comparison each); one over MAX_CAMERA_INFO_BYTES, or
one that does not parse (no pinhole camera), is refused. Once an image has shown the
camera's size during an episode, a camera_info that changes the camera is refused until
the episode ends: the executor's frames keep their size. Pure Python: the parser of the
bytes is passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pickcell_core.sim.camera import Intrinsics

MAX_CAMERA_INFO_BYTES = 4096  # a pinhole camera_info (5 distortion coefficients) is ~400 bytes serialised


def camera_text(k: Intrinsics) -> str:
    """A camera's size and focal length, as logs name it."""
    return f"{k.width_px} px, fx {k.fx_px:.2f} px"


@dataclass
class ActorCamera:
    """The intrinsics an actor acts with (None: no usable camera yet), and what it read last."""

    intrinsics: Intrinsics | None = None  # the camera's, once its camera_info came and was accepted
    raw: bytes = b""  # the last camera_info read (serialised): the same bytes again are not read
    seen: bool = False  # an image of the camera's intrinsics came: they hold until the episode's end

    def offer(self, raw: bytes, parse: Callable[[bytes], Intrinsics], episode: int | None) -> tuple[Intrinsics | None, str]:
        """Judge the camera_info ``raw`` (``parse`` reads it: ValueError or RuntimeError if it
        cannot) while episode number ``episode`` runs (None: none runs). (intrinsics, refusal):
        (None, '') nothing new, (None, why) refused, (the new camera's, '') a camera to set up
        for (then set ``intrinsics`` to it, or to None if the actor cannot act on it)."""
        if raw == self.raw:
            return None, ""
        try:
            if len(raw) > MAX_CAMERA_INFO_BYTES:
                raise ValueError(f"{len(raw)} bytes, a pinhole camera's is at most {MAX_CAMERA_INFO_BYTES}")
            intrinsics = parse(raw)
        except (ValueError, RuntimeError) as err:  # (rclpy's RMWError for bytes that are no CameraInfo is a RuntimeError)
            return None, str(err)
        if intrinsics == self.intrinsics:
            self.raw = raw
            return None, ""
        if episode is not None and self.seen:
            return None, f"{camera_text(intrinsics)} instead of {camera_text(self.intrinsics)} (its images') during episode {episode}"
        self.raw, self.seen = raw, False
        return intrinsics, ""
