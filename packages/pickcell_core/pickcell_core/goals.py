"""When the executor refuses an ExecutePick goal: the rules, as pure predicates.

A goal is a pixel (row, col, sent as floats) and the stamp of the frame it was chosen on. It
cannot run with no episode or after the episode's end, for a pixel that is not an integer of
the image, for a frame that is not the one the executor last had the camera render, or (when
it runs) before that frame's depth image has arrived. Each predicate answers why ('' if the
goal can run); the executor checks the episode and the pixel first, then, once the latest
render is answered, the frame.
"""

from __future__ import annotations

import math

from pickcell_core.frames_kept import Stamp


def stamp_text(stamp: Stamp) -> str:
    """A stamp as 'sec.nanosec'."""
    return f"{stamp[0]}.{stamp[1]:09d}"


def goal_refusal(row: float, col: float, size_px: int, attempts: int | None, done: bool) -> str:
    """Why a goal for pixel (``row``, ``col``) of a ``size_px`` image cannot run in the episode
    as it stands ('' if it can): ``attempts`` is None with no episode, ``done`` once it ended."""
    if attempts is None:
        return "no episode: call reset_scene first"
    if done:
        return f"the episode is over ({attempts} attempts): call reset_scene"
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
