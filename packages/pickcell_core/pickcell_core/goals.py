"""When the executor refuses an ExecutePick goal: the rules, as pure predicates.

A goal is a pixel (row, col, sent as floats; NO_PIXEL for none) and the stamp of the frame it
was chosen on, and may carry a pose (a pose goal: its pixel is the one its position projects to).
It cannot run with no episode or after the episode's end, with neither pixel nor pose, for a
pixel that is not an integer of the image, a pose the camera does not see or one that lies
farther than POSE_AGREEMENT_M from the point of the goal's pixel, for a frame that is not the
one the executor last had the camera render, or (when it runs) before that frame's depth image
has arrived. Each predicate answers why ('' if the goal can run); the executor checks the
episode, the pixel and the pose first, then, once the latest render is answered, the frame and
(with its depth) the agreement.
"""

from __future__ import annotations

import math

import numpy as np

from pickcell_core.frames_kept import Stamp
from pickcell_core.pick_pose import POSE_AGREEMENT_M
from pickcell_core.sim.camera import Deprojector

NO_PIXEL = -1.0  # row and col of a goal that gives only a pose


def stamp_text(stamp: Stamp) -> str:
    """A stamp as 'sec.nanosec'."""
    return f"{stamp[0]}.{stamp[1]:09d}"


def goal_refusal(row: float, col: float, size_px: int, attempts: int | None, done: bool, has_pose: bool = False) -> str:
    """Why a goal for pixel (``row``, ``col``) of a ``size_px`` image (NO_PIXEL for none, if it
    ``has_pose``) cannot run in the episode as it stands ('' if it can): ``attempts`` is None
    with no episode, ``done`` once it ended."""
    if attempts is None:
        return "no episode: call reset_scene first"
    if done:
        return f"the episode is over ({attempts} attempts): call reset_scene"
    if row == NO_PIXEL and col == NO_PIXEL:
        return "" if has_pose else "a goal needs a pixel or a pose: row = col = -1 and pose.header.frame_id is empty"
    for name, value in (("row", row), ("col", col)):
        v = float(value)
        if not math.isfinite(v) or not v.is_integer() or not 0 <= v < size_px:
            return f"pick {name} = {v} is not a pixel: expected an integer in [0, {size_px - 1}]"
    return ""


def frame_refusal(chosen_on: Stamp, latest: Stamp | None, depth_arrived: bool = True) -> str:
    """Why a goal chosen on the frame of ``chosen_on`` cannot run when the world's latest
    frame is ``latest`` (None: none rendered yet) ('' if it can); ``depth_arrived``: the
    chosen frame's depth image is in (pass True where it may still be on its way)."""
    latest_text = "none" if latest is None else stamp_text(latest)
    if chosen_on != latest:
        return f"stale frame: the goal was chosen on frame {stamp_text(chosen_on)}, the world's latest frame is {latest_text}"
    if not depth_arrived:
        return f"the depth image of frame {stamp_text(chosen_on)} has not arrived"
    return ""


def pose_pixel(deprojector: Deprojector, position_m: np.ndarray) -> tuple[tuple[int, int] | None, str]:
    """The pixel (row, col) a pose's position projects to (the nearest), or why there is none."""
    rows_cols = deprojector.project(np.asarray(position_m, float))
    in_front = float((np.asarray(position_m, float) - deprojector.position_m) @ deprojector.rotation[:, 2]) > 0.0
    row, col = (int(np.floor(v + 0.5)) for v in rows_cols)
    k = deprojector.intrinsics
    if not in_front or not (0 <= row < k.height_px and 0 <= col < k.width_px):
        return None, f"the pose at {np.round(position_m, 3).tolist()} m is not in the camera's view"
    return (row, col), ""


def agreement_refusal(pixel: tuple[int, int], pixel_point_m: np.ndarray, position_m: np.ndarray) -> str:
    """Why a goal's pixel and pose disagree ('' if the pixel's point is within POSE_AGREEMENT_M of the pose)."""
    gap_m = float(np.linalg.norm(np.asarray(pixel_point_m, float) - np.asarray(position_m, float)))
    if math.isfinite(gap_m) and gap_m <= POSE_AGREEMENT_M:
        return ""
    return f"pixel {pixel} and the pose disagree: its point is {gap_m:.3f} m from the pose (at most {POSE_AGREEMENT_M} m)"
