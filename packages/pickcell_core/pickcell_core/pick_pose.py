"""The pick as a pose in the robot's base frame: what a pixel means to an arm that knows no pixels.

The position is the pixel's depth point, deprojected with the camera's intrinsics and its pose
in the base frame (read from tf_static by a node, not from the simulator). The orientation's x
axis is the approach: into the surface, against its normal (estimated from the neighbouring
pixels' points, facing the camera), as RViz and Foxglove draw a pose's arrow; its y axis is
horizontal where it can be. A pose and a pixel agree when the pixel's point lies within
POSE_AGREEMENT_M of the pose's position.
"""

from __future__ import annotations

import numpy as np

from pickcell_core.sim.camera import Deprojector
from pickcell_core.sim.frames import quaternion_from_matrix

POSE_AGREEMENT_M = 0.01  # a goal's pose and pixel agree if the pixel's point is this close to the pose
UP = np.array([0.0, 0.0, 1.0])


def pixel_point(deprojector: Deprojector, depth_m: np.ndarray, row: int, col: int) -> np.ndarray | None:
    """The base-frame point of pixel (``row``, ``col``), or None where its depth is not finite."""
    d = float(depth_m[row, col])
    return deprojector.pixel_xyz(row, col, d) if np.isfinite(d) and d > 0.0 else None


def surface_normal(deprojector: Deprojector, depth_m: np.ndarray, row: int, col: int) -> np.ndarray:
    """The unit normal of the surface at a pixel, facing the camera (from the points of its
    neighbours; the ray back to the camera where they have no depth)."""
    h, w = depth_m.shape
    around = [pixel_point(deprojector, depth_m, r, c) for r, c in ((row, max(col - 1, 0)), (row, min(col + 1, w - 1)))]
    around += [pixel_point(deprojector, depth_m, r, col) for r in (max(row - 1, 0), min(row + 1, h - 1))]
    centre = pixel_point(deprojector, depth_m, row, col)
    to_camera = deprojector.position_m - centre
    to_camera /= np.linalg.norm(to_camera)
    if any(p is None for p in around):
        return to_camera
    normal = np.cross(around[1] - around[0], around[3] - around[2])
    length = float(np.linalg.norm(normal))
    if length < 1e-12:
        return to_camera
    normal /= length
    return normal if normal @ to_camera > 0.0 else -normal


def pick_pose(deprojector: Deprojector, depth_m: np.ndarray, row: int, col: int) -> tuple[np.ndarray, tuple] | None:
    """(position_m, quaternion_xyzw) of the pick at a pixel in the base frame (see the module);
    None where the pixel has no depth."""
    position = pixel_point(deprojector, depth_m, row, col)
    if position is None:
        return None
    approach = -surface_normal(deprojector, depth_m, row, col)
    side = np.cross(UP, approach)
    if np.linalg.norm(side) < 1e-6:  # approach straight up or down: y along the base's y
        side = np.cross(approach, np.array([1.0, 0.0, 0.0]))
    side /= np.linalg.norm(side)
    rotation = np.column_stack([approach, side, np.cross(approach, side)])
    return position, quaternion_from_matrix(rotation)


def approach_axis(quat_xyzw: tuple[float, float, float, float]) -> np.ndarray:
    """The x axis (the approach) of a pose's orientation."""
    x, y, z, w = quat_xyzw
    return np.array([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + z * w), 2.0 * (x * z - y * w)])
