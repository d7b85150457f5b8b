"""The cell's coordinate frames as a transform tree (REP 103/105): the arm's links from
the URDF, driven by PyBullet's joint state, and the camera's optical frame.

Each transform is (parent, child, translation_m, quaternion_xyzw) of the child's frame in
the parent's: the URDF's joint tree (base_link -> link_1 -> ... -> flange -> suction_cup ->
suction_tip) and base_link -> camera_color_optical_frame (fixed). A ROS node publishes the
moving ones on /tf and the fixed ones on /tf_static.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C

BASE_FRAME = "base_link"
CAMERA_FRAME = "camera_color_optical_frame"
Transform = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


@dataclass(frozen=True)
class ArmTree:
    """The joint tree of the loaded arm, read from PyBullet once (it is the URDF's and does
    not change); ``transforms`` then costs one batched link-state query."""

    names: tuple[str, ...]  # child link of each joint, by PyBullet link index
    parents: tuple[str, ...]  # its parent link
    parent_index: tuple[int, ...]  # -1: the base
    fixed: tuple[bool, ...]
    base_offset: tuple[tuple, tuple]  # the base's URDF frame in its inertial frame

    @classmethod
    def of(cls, robot: int, client_id: int) -> ArmTree:
        infos = [pb.getJointInfo(robot, j, physicsClientId=client_id) for j in range(pb.getNumJoints(robot, physicsClientId=client_id))]
        names = tuple(info[12].decode() for info in infos)
        parent_index = tuple(info[16] for info in infos)
        parents = tuple(BASE_FRAME if i == -1 else names[i] for i in parent_index)
        local_pos, local_quat = pb.getDynamicsInfo(robot, -1, physicsClientId=client_id)[3:5]
        return cls(
            names, parents, parent_index, tuple(info[2] == pb.JOINT_FIXED for info in infos), pb.invertTransform(local_pos, local_quat)
        )

    def transforms(self, robot: int, client_id: int) -> tuple[list[Transform], list[Transform]]:
        """(moving, fixed) parent -> child transforms of the arm's joints, now."""
        inertial = pb.getBasePositionAndOrientation(robot, physicsClientId=client_id)
        states = pb.getLinkStates(robot, range(len(self.names)), computeForwardKinematics=True, physicsClientId=client_id)
        frames = [state[4:6] for state in states]  # each link's URDF frame in the world
        base = pb.multiplyTransforms(*inertial, *self.base_offset)
        moving, fixed = [], []
        for link, name in enumerate(self.names):
            parent = base if self.parent_index[link] == -1 else frames[self.parent_index[link]]
            pos, quat = pb.multiplyTransforms(*pb.invertTransform(*parent), *frames[link])
            (fixed if self.fixed[link] else moving).append((self.parents[link], name, tuple(pos), tuple(quat)))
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


def transform_between(transforms: list[Transform], child: str, parent: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(position_m, 3x3 rotation) of ``child``'s frame in ``parent``'s through the tree
    ``transforms`` (each child's last transform counts); None if the two are not in one tree
    (or the transforms loop, as a peer's might)."""
    parents = {c: (p, pos, quat) for p, c, pos, quat in transforms}

    def to_root(frame: str) -> tuple[str, tuple, tuple] | None:
        pos, quat, seen = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), {frame}
        while frame in parents:
            frame, p_pos, p_quat = parents[frame]
            if frame in seen:
                return None
            seen.add(frame)
            pos, quat = pb.multiplyTransforms(p_pos, p_quat, pos, quat)
        return frame, pos, quat

    ends = to_root(child), to_root(parent)
    if ends[0] is None or ends[1] is None or ends[0][0] != ends[1][0]:
        return None
    pos, quat = pb.multiplyTransforms(*pb.invertTransform(ends[1][1], ends[1][2]), ends[0][1], ends[0][2])
    return np.array(pos), np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)


def quaternion_from_matrix(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(rotation, float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    norm = float(np.linalg.norm(q))
    return tuple(float(v) / norm for v in q)
