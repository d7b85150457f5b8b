"""The suction cup: grips a touched parcel with a fixed constraint, releases it, reports loss."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C
from pickcell_core.sim.world import World


def face_centre_error_m(tip_m: np.ndarray, approach_dir: np.ndarray, centre_m: np.ndarray, rot: np.ndarray) -> float:
    """Accuracy error: distance from the suction point to the parcel's centre, measured in
    the plane of the gripped face (the face whose outward normal opposes the approach)."""
    normals = np.concatenate([rot.T, -rot.T])  # the six outward face normals, world frame
    face = normals[np.argmin(normals @ approach_dir)]
    return float(np.linalg.norm(tip_m - (centre_m + face * C.PARCEL_EDGE_M / 2)))


class Suction:
    """The cup on the arm's flange; holds at most one parcel."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._constraint: int | None = None
        self._offset_pos: np.ndarray | None = None  # parcel centre in the tip frame

    @property
    def held(self) -> int | None:
        """Body id of the held parcel, or None."""
        return self.world.held_parcel

    def grip(self, parcel: int) -> None:
        """Attach ``parcel`` to the cup where it is now."""
        w, cid = self.world, self.world.client_id
        state = pb.getLinkState(w.robot_id, w.tool_link, computeForwardKinematics=True, physicsClientId=cid)
        inv_pos, inv_quat = pb.invertTransform(state[4], state[5])
        centre, quat = pb.getBasePositionAndOrientation(parcel, physicsClientId=cid)
        rel_pos, rel_quat = pb.multiplyTransforms(inv_pos, inv_quat, centre, quat)
        self._constraint = pb.createConstraint(
            w.robot_id,
            w.tool_link,
            parcel,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=rel_pos,
            childFramePosition=[0, 0, 0],
            parentFrameOrientation=rel_quat,
            physicsClientId=cid,
        )
        pb.changeConstraint(self._constraint, maxForce=C.SUCTION_MAX_FORCE_N, physicsClientId=cid)
        # The constraint holds the parcel against the cup; their contact would fight it.
        pb.setCollisionFilterPair(w.robot_id, parcel, w.cup_link, -1, 0, physicsClientId=cid)
        self._offset_pos = np.array(rel_pos)
        w.begin_hold(parcel)

    def release(self) -> int | None:
        """Let go; returns the parcel that was held (or None)."""
        parcel = self.world.held_parcel
        if self._constraint is not None:
            pb.removeConstraint(self._constraint, physicsClientId=self.world.client_id)
            pb.setCollisionFilterPair(self.world.robot_id, parcel, self.world.cup_link, -1, 1, physicsClientId=self.world.client_id)
        self._constraint, self._offset_pos = None, None
        if parcel is not None:
            self.world.end_hold()
        return parcel

    def forget(self) -> None:
        """Drop all state: the world is being rebuilt."""
        self._constraint, self._offset_pos = None, None

    def lost(self) -> bool:
        """True if the held parcel has slipped more than DROP_DISTANCE_M from its grip."""
        if self.world.held_parcel is None:
            return False
        tip_pos, tip_rot = self.world.tool_pose()
        centre, _ = self.world.parcel_pose(self.world.held_parcel)
        return float(np.linalg.norm(tip_pos + tip_rot @ self._offset_pos - centre)) > C.DROP_DISTANCE_M
