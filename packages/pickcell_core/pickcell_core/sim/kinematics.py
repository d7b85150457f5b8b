"""Closed-form kinematics of the arm (6R, spherical wrist), in numpy.

The arm of assets/kr70.urdf: A1 about z; A2, A3 about y in the arm's plane; a wrist
whose axes A4 (x), A5 (y), A6 (x) meet at the wrist centre. Its IK is exact: the wrist
centre gives A1..A3 (elbow up), the remaining rotation gives A4..A6 (the branch nearest
the seed, so paths stay continuous). Unlike PyBullet's iterative IK, it never stalls
near the wrist singularity (A5 = 0, the tool level with the forearm, which is every
straight side pick) and says plainly when a pose is out of reach or out of limits.
The tests check it against PyBullet's forward kinematics of the URDF.
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C

ROBOT_URDF = "kr70.urdf"
ARM_JOINTS = ("a1", "a2", "a3", "a4", "a5", "a6")
TOOL_LINK = "suction_tip"
# Geometry of the URDF (metres).
BASE_TO_A2_Z_M = 0.80
A1_TO_A2_X_M = 0.10
UPPER_ARM_M = 1.05
FOREARM_M = 1.05  # A3 to the wrist centre
WRIST_TO_TIP_M = 0.25  # wrist centre -> flange (0.12) -> suction tip (0.13)

LOWER_RAD = np.array(C.JOINT_LOWER_RAD)
UPPER_RAD = np.array(C.JOINT_UPPER_RAD)


def urdf_path() -> str:
    """Filesystem path of the arm's URDF (shipped in the package's assets)."""
    return str(resources.files("pickcell_core.sim") / "assets" / ROBOT_URDF)


def link_indices(body: int, client_id: int) -> tuple[list[int], dict[str, int]]:
    """(arm joint indices in ARM_JOINTS order, link index by link name) of a loaded arm."""
    infos = [pb.getJointInfo(body, j, physicsClientId=client_id) for j in range(pb.getNumJoints(body, physicsClientId=client_id))]
    joints = {info[1].decode(): info[0] for info in infos}
    return [joints[n] for n in ARM_JOINTS], {info[12].decode(): info[0] for info in infos}


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_matrix(euler: tuple[float, float, float]) -> np.ndarray:
    """Rotation of Euler XYZ angles as PyBullet reads them (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return rot_z(euler[2]) @ rot_y(euler[1]) @ rot_x(euler[0])


def tool_pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position_m, rotation) of the suction tip for joint angles ``q``."""
    r_arm = rot_z(q[0]) @ rot_y(q[1])
    shoulder = rot_z(q[0]) @ np.array([A1_TO_A2_X_M, 0.0, 0.0]) + np.array([0.0, 0.0, BASE_TO_A2_Z_M])
    elbow = shoulder + r_arm @ np.array([UPPER_ARM_M, 0.0, 0.0])
    r_fore = r_arm @ rot_y(q[2])
    wrist = elbow + r_fore @ np.array([FOREARM_M, 0.0, 0.0])
    rot = r_fore @ rot_x(q[3]) @ rot_y(q[4]) @ rot_x(q[5])
    return wrist + rot[:, 0] * WRIST_TO_TIP_M, rot


def _nearest_turn(angle: float, ref: float, lo: float, hi: float) -> float | None:
    """``angle`` + 2k*pi closest to ``ref`` inside [lo, hi], or None."""
    best = None
    for k in (-1, 0, 1):
        a = angle + 2 * math.pi * k
        if lo <= a <= hi and (best is None or abs(a - ref) < abs(best - ref)):
            best = a
    return best


def solve_ik(pos_m: np.ndarray, rot: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
    """Joint angles (elbow up, wrist branch nearest ``seed``) for a tip pose, or None."""
    seed = np.asarray(seed, float)
    wrist = np.asarray(pos_m, float) - rot[:, 0] * WRIST_TO_TIP_M
    a1 = math.atan2(wrist[1], wrist[0])
    r = math.hypot(wrist[0], wrist[1]) - A1_TO_A2_X_M
    h = wrist[2] - BASE_TO_A2_Z_M
    cos3 = (r * r + h * h - UPPER_ARM_M**2 - FOREARM_M**2) / (2 * UPPER_ARM_M * FOREARM_M)
    if abs(cos3) > 1.0:
        return None  # the wrist centre is out of reach
    a3 = math.acos(cos3)  # elbow up: A3 > 0, as in KUKA's home (A2 = -90, A3 = +90 deg)
    a2 = -(math.atan2(h, r) + math.atan2(FOREARM_M * math.sin(a3), UPPER_ARM_M + FOREARM_M * cos3))
    m = (rot_z(a1) @ rot_y(a2 + a3)).T @ rot  # = Rx(a4) Ry(a5) Rx(a6)
    a5 = math.acos(float(np.clip(m[0, 0], -1.0, 1.0)))
    candidates = []
    if a5 < 1e-6:  # singular: only a4 + a6 is defined; keep a4 where it was
        total = math.atan2(m[2, 1], m[1, 1])
        candidates.append((seed[3], 0.0, total - seed[3]))
    else:
        for b in (a5, -a5):
            sb = math.sin(b)
            candidates.append((math.atan2(m[1, 0] / sb, -m[2, 0] / sb), b, math.atan2(m[0, 1] / sb, m[0, 2] / sb)))
    best = None
    for a4, b, a6 in candidates:
        a4 = _nearest_turn(a4, seed[3], LOWER_RAD[3], UPPER_RAD[3])
        a6 = None if a4 is None else _nearest_turn(a6, seed[5], LOWER_RAD[5], UPPER_RAD[5])
        if a6 is None:
            continue
        q = np.array([a1, a2, a3, a4, b, a6])
        if np.all(q >= LOWER_RAD) and np.all(q <= UPPER_RAD):
            cost = float(np.abs(q - seed).sum())
            if best is None or cost < best[0]:
                best = (cost, q)
    return None if best is None else best[1]
