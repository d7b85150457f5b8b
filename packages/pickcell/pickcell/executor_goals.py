"""What the executor makes of an ExecutePick goal: the pixel it picks and the point it picks at.

A pixel goal picks the pixel's point in the depth image of its frame; a pose goal (a pose in the
executor's base frame, row = col = NO_PIXEL) picks the pose's position, at the pixel it projects
to; a goal with both picks the pose's position once the pixel's point agrees with it
(pickcell_core.goals). ``goal_check`` says which, or why the goal cannot run. The orientation is
checked, not used: the simulated primitive approaches as the episode's mode says.
"""

from __future__ import annotations

import numpy as np

from pickcell.conversions import check_pose
from pickcell.executor_camera import CameraLink, stamp_key
from pickcell_core.goals import NO_PIXEL, agreement_refusal, frame_refusal, goal_refusal, pose_pixel
from pickcell_core.sim.camera import Deprojector
from pickcell_core.sim.cell import PickingCell
from pickcell_interfaces.action import ExecutePick


def goal_text(goal: ExecutePick.Goal) -> str:
    """A goal as a log line names it: its pixel and, if it has one, its pose's position."""
    pose = goal.pose
    where = f" pose ({pose.pose.position.x:.3f}, {pose.pose.position.y:.3f}, {pose.pose.position.z:.3f})" if pose.header.frame_id else ""
    return f"({goal.row}, {goal.col}){where}"


def goal_position(goal: ExecutePick.Goal, base_frame: str) -> tuple[np.ndarray | None, str]:
    """The position of the goal's pose (None if it has none), or why the pose cannot be used."""
    pose = goal.pose
    if not pose.header.frame_id:
        return None, ""
    if pose.header.frame_id != base_frame:
        return None, f"the pose is in frame {pose.header.frame_id[:100]!r}: this executor takes poses in {base_frame!r}"
    try:
        check_pose("the goal's pose", pose.pose.position, pose.pose.orientation)
    except ValueError as err:
        return None, str(err)
    p = pose.pose.position
    return np.array([p.x, p.y, p.z]), ""


def goal_pixel(
    goal: ExecutePick.Goal, position_m: np.ndarray | None, deprojector: Deprojector, xyz_m: np.ndarray | None
) -> tuple[tuple[int, int] | None, str]:
    """The pixel a checked goal picks (its own, or its pose's), or why not: a pose out of view,
    or (given the frame's points ``xyz_m``) a pixel whose point is far from the pose."""
    if position_m is None:
        return (int(goal.row), int(goal.col)), ""
    if goal.row == NO_PIXEL and goal.col == NO_PIXEL:
        return pose_pixel(deprojector, position_m)
    pixel = int(goal.row), int(goal.col)
    reason = "" if xyz_m is None else agreement_refusal(pixel, xyz_m[pixel], position_m)
    return (None, reason) if reason else (pixel, "")


def goal_check(goal: ExecutePick.Goal, cell: PickingCell, camera: CameraLink, base_frame: str, depth_needed: bool) -> tuple[tuple, str]:
    """((pixel, pose position or None), why ``goal`` cannot run now in ``cell`` on the frames of
    ``camera``: '' if it can; pickcell_core.goals). ``depth_needed``: the frame's depth image must be
    in (when the goal runs; when it comes in, the image may still be on its way)."""
    episode = cell.episode
    attempts = None if episode is None else len(episode.attempts)
    position, reason = goal_position(goal, base_frame)
    done = episode is not None and cell.done
    reason = reason or goal_refusal(goal.row, goal.col, cell.obs_size_px, attempts, done, position is not None)
    if reason:
        return (None, None), reason
    camera.wait_rendered()  # the latest frame's stamp may be on its way
    chosen_on = stamp_key(goal.frame_stamp)
    reason = frame_refusal(chosen_on, camera.latest, not depth_needed or chosen_on in camera.depth_frames)
    pixel, why = goal_pixel(goal, position, camera.deprojector, camera.depth_frames.get(chosen_on))
    return (pixel, position), reason or why
