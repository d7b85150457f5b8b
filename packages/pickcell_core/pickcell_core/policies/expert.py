"""The scripted expert: a pick policy with privileged information (labels, poses).

Highest row first; within a row from -y to +y (the post-pick moves 0.15 m towards -y,
where the row is already empty); the pick pixel is the parcel's visible pixel nearest
to the centre of its front face, or of its top face where the mode picks from the top.
"""

from __future__ import annotations

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Frame
from pickcell_core.sim.primitives import pick_type_for

MIN_VISIBLE_PX = 4
# A face centre outside the workspace is moved this far inside. The bottom row's face
# centres (z 0.125 m) lie below the 0.14 m floor, so only the face's band 0.14-0.25 m can be
# picked; aiming at its middle (0.195 m) leaves a learner +-2 px of error there (3 cm inside
# left 1 px, and BC from one demo missed the bottom row: 88.6 % instead of 100 %).
WORKSPACE_MARGIN_M = (C.PARCEL_EDGE_M - C.WORKSPACE_MIN_M[2]) / 2.0  # 0.055 m


def face_centre_m(centre_m: np.ndarray, rot: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Centre of the parcel face whose outward normal is closest to ``outward``."""
    normals = np.concatenate([rot.T, -rot.T])
    return centre_m + normals[np.argmax(normals @ outward)] * C.PARCEL_EDGE_M / 2


class ScriptedExpert:
    """Chooses the pick pixel from a frame and the true parcel poses."""

    def __init__(self, mode: str) -> None:
        if mode not in C.MODES:
            raise ValueError(f"mode must be one of {C.MODES}, got {mode!r}")
        self.mode = mode

    def target_point_m(self, centre_m: np.ndarray, rot: np.ndarray, clip: bool = True) -> np.ndarray:
        """The face centre the expert aims at, kept inside the safety workspace (the
        bottom row's face centres, at 0.125 m, lie below its 0.14 m floor)."""
        front = face_centre_m(centre_m, rot, np.array([-1.0, 0.0, 0.0]))
        if pick_type_for(float(front[2]), self.mode) == "top":
            front = face_centre_m(centre_m, rot, np.array([0.0, 0.0, 1.0]))
        if not clip:
            return front
        return np.clip(front, np.add(C.WORKSPACE_MIN_M, WORKSPACE_MARGIN_M), np.subtract(C.WORKSPACE_MAX_M, WORKSPACE_MARGIN_M))

    def reachable(self, centre_m: np.ndarray, rot: np.ndarray) -> bool:
        """True if the parcel's target face lies over the workspace (in x and y)."""
        target = self.target_point_m(centre_m, rot, clip=False)
        return bool(np.all(target[:2] >= C.WORKSPACE_MIN_M[:2]) and np.all(target[:2] <= C.WORKSPACE_MAX_M[:2]))

    def act(self, frame: Frame, poses: dict[int, tuple[np.ndarray, np.ndarray]]) -> tuple[int, int] | None:
        """Pick pixel (row, col) for the next parcel, or None if no parcel is visible."""
        ids, counts = np.unique(frame.segmentation, return_counts=True)
        visible = [
            int(i) for i, n in zip(ids, counts, strict=True) if int(i) in poses and n >= MIN_VISIBLE_PX and self.reachable(*poses[int(i)])
        ]
        if not visible:
            return None
        layer = {b: round((poses[b][0][2] - C.PARCEL_EDGE_M / 2) / C.PARCEL_EDGE_M) for b in visible}
        body = min(visible, key=lambda b: (-layer[b], poses[b][0][1]))
        target = self.target_point_m(*poses[body])
        rows, cols = np.nonzero(frame.segmentation == body)
        err = np.linalg.norm(frame.xyz_m[rows, cols] - target, axis=1)
        k = int(np.argmin(err))
        return int(rows[k]), int(cols[k])
