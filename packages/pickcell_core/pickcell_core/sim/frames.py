"""The cell's coordinate frames as a transform tree (REP 103/105): the arm's links from
the URDF, driven by PyBullet's joint state, and the camera's optical frame.

Each transform is (parent, child, translation_m, quaternion_xyzw) of the child's frame in
the parent's: the URDF's joint tree (base_link -> link_1 -> ... -> flange -> suction_cup ->
suction_tip) and base_link -> camera_color_optical_frame (fixed). A ROS node publishes the
moving ones on /tf and the fixed ones on /tf_static.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C

BASE_FRAME = "base_link"
CAMERA_FRAME = "camera_color_optical_frame"
Transform = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


def _link_frames(robot: int, client_id: int) -> dict[int, tuple[tuple, tuple]]:
    """World pose of every link's URDF frame, by link index (-1: the base)."""
    inertial_pos, inertial_quat = pb.getBasePositionAndOrientation(robot, physicsClientId=client_id)
    local_pos, local_quat = pb.getDynamicsInfo(robot, -1, physicsClientId=client_id)[3:5]
    inv_pos, inv_quat = pb.invertTransform(local_pos, local_quat)
    frames = {-1: pb.multiplyTransforms(inertial_pos, inertial_quat, inv_pos, inv_quat)}
    for link in range(pb.getNumJoints(robot, physicsClientId=client_id)):
        state = pb.getLinkState(robot, link, computeForwardKinematics=True, physicsClientId=client_id)
        frames[link] = (state[4], state[5])
    return frames


def arm_transforms(robot: int, client_id: int) -> tuple[list[Transform], list[Transform]]:
    """(moving, fixed) parent -> child transforms of the arm's joints, now."""
    frames = _link_frames(robot, client_id)
    moving, fixed = [], []
    for link in range(pb.getNumJoints(robot, physicsClientId=client_id)):
        info = pb.getJointInfo(robot, link, physicsClientId=client_id)
        parent_index = info[16]
        parent = BASE_FRAME if parent_index == -1 else pb.getJointInfo(robot, parent_index, physicsClientId=client_id)[12].decode()
        inv_pos, inv_quat = pb.invertTransform(*frames[parent_index])
        pos, quat = pb.multiplyTransforms(inv_pos, inv_quat, *frames[link])
        (fixed if info[2] == pb.JOINT_FIXED else moving).append((parent, info[12].decode(), tuple(pos), tuple(quat)))
    return moving, fixed


def camera_transform() -> Transform:
    """base_link -> the camera's optical frame (z forward, x right, y down), fixed."""
    return BASE_FRAME, CAMERA_FRAME, tuple(C.CAMERA_POSITION_M), tuple(pb.getQuaternionFromEuler(C.CAMERA_EULER))


def compose(transforms: list[Transform], child: str) -> tuple[np.ndarray, np.ndarray]:
    """(position_m, quaternion_xyzw) of ``child`` in the root frame of the tree ``transforms``."""
    parents = {c: (p, pos, quat) for p, c, pos, quat in transforms}
    pos, quat = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    while child in parents:
        parent, p_pos, p_quat = parents[child]
        pos, quat = pb.multiplyTransforms(p_pos, p_quat, pos, quat)
        child = parent
    return np.array(pos), np.array(quat)
