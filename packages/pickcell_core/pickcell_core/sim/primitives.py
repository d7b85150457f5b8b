"""The pick primitive: a robot-frame point -> side or top pick through the paper's waypoints.

out-of-camera -> pre-pick (0.5 m before the point along the approach) -> guarded
approach until the cup touches -> grip -> post-pick -> up to z = 1.5 -> turn to the top
orientation -> drop pose -> guarded descent onto the conveyor -> release ->
out-of-camera. IK is closed-form with joint limits (kinematics.py); joints follow
interpolated position (PD) targets. Every motion has a budget in simulation steps. Each attempt ends with exactly
one ``Outcome`` and leaves the arm out of the camera's view with the parcels at rest.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim import kinematics
from pickcell_core.sim.suction import Suction, face_centre_error_m
from pickcell_core.sim.world import World

JOINT_REACHED_TOL_RAD = 0.003
LINE_STEP_M = 0.02
# Guarded moves run fast until SLOW_ZONE_M before the expected contact, then slowly.
FAST_SPEED_MPS = 1.5
CONTACT_SPEED_MPS = 0.5
SLOW_ZONE_M = 0.05
HOLD_BUDGET_STEPS = 240  # steps allowed past a trajectory's end to converge
RELEASE_STEPS = 12
SETTLE_BUDGET_STEPS = 480
SLIP_CHECK_EVERY_STEPS = 4


class Outcome(enum.StrEnum):
    """How one pick attempt ended."""

    SUCCESS = "success"
    OUT_OF_WORKSPACE = "out_of_workspace"
    NO_CONTACT = "no_contact"
    UNREACHABLE = "unreachable"
    DROPPED = "dropped"
    TIMEOUT = "timeout"


@dataclass
class PickResult:
    """What one attempt did."""

    outcome: Outcome
    pick_type: str  # "side" or "top"
    accuracy_error_m: float = math.nan  # set once a parcel was gripped
    parcel_id: int = -1
    sim_steps: int = 0
    view_cleared: bool = False  # on_view_clear was called during the attempt


def pick_type_for(z_m: float, mode: str) -> str:
    """Side or top pick for a point at height ``z_m`` in ``mode``."""
    if mode not in C.MODES:
        raise ValueError(f"mode must be one of {C.MODES}, got {mode!r}")
    if mode == "side_top" and z_m < C.TOP_PICK_BELOW_Z_M + C.MODE_Z_TOLERANCE_M:
        return "top"
    return "side"


def inside_workspace(points_m: np.ndarray) -> np.ndarray:
    """Bool array over the leading axes of robot-frame points (..., 3): True where a point
    is finite and inside the safety workspace (bounds included). The one bounds test of
    the cell: ``in_workspace`` and the learners' pixel mask (learning/mask.py) both use it."""
    p = np.asarray(points_m, float)
    return np.all(np.isfinite(p) & (p >= C.WORKSPACE_MIN_M) & (p <= C.WORKSPACE_MAX_M), axis=-1)


def in_workspace(point_m: np.ndarray) -> bool:
    """True if a pick point lies inside the safety workspace."""
    return bool(np.all(inside_workspace(point_m)))


class _AttemptError(Exception):
    """Ends an attempt early with an outcome."""

    def __init__(self, outcome: Outcome) -> None:
        super().__init__(outcome.value)
        self.outcome = outcome


class PickPrimitive:
    """Runs pick attempts on one world's arm and suction cup."""

    def __init__(self, world: World, suction: Suction) -> None:
        self.world, self.suction = world, suction
        self._max_step_rad = np.array(C.JOINT_MAX_SPEED_RADPS) * C.TIME_STEP_S
        self._q_cmd = world.joint_positions()
        q_out = self.solve_ik(np.array(C.OUT_OF_CAMERA_POSE[0]), C.OUT_OF_CAMERA_POSE[1], np.array(C.REST_JOINTS_RAD))
        if q_out is None:
            raise RuntimeError("the out-of-camera pose is unreachable: check the URDF")
        self.q_out_of_camera = q_out

    # --- kinematics --------------------------------------------------------------------
    def solve_ik(self, pos_m: np.ndarray, euler: tuple[float, float, float], seed: np.ndarray) -> np.ndarray | None:
        """Joint angles that put the tip at ``pos_m``/``euler`` (None if unreachable)."""
        return kinematics.solve_ik(pos_m, kinematics.euler_matrix(euler), seed)

    def plan_line(
        self, start_m: np.ndarray, end_m: np.ndarray, euler: tuple[float, float, float], seed: np.ndarray
    ) -> list[np.ndarray] | None:
        """IK solutions every LINE_STEP_M along a straight tool path, or None if any fails."""
        n = max(1, math.ceil(np.linalg.norm(end_m - start_m) / LINE_STEP_M))
        path, q = [], seed
        for k in range(1, n + 1):
            q = self.solve_ik(start_m + (end_m - start_m) * k / n, euler, q)
            if q is None:
                return None
            path.append(q)
        return path

    def plan_guarded(
        self,
        start_m: np.ndarray,
        contact_m: np.ndarray,
        direction: np.ndarray,
        overshoot_m: float,
        euler: tuple[float, float, float],
        seed: np.ndarray,
    ) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
        """Fast and slow IK paths of a guarded move towards an expected contact point."""
        slow_from = contact_m - SLOW_ZONE_M * direction
        fast = self.plan_line(start_m, slow_from, euler, seed)
        slow = None if fast is None else self.plan_line(slow_from, contact_m + overshoot_m * direction, euler, fast[-1])
        return None if slow is None else (fast, slow)

    def follow_guarded(self, lines: tuple[list[np.ndarray], list[np.ndarray]], guard: Callable[[], bool]) -> bool:
        """Run a planned guarded move; True if ``guard`` fired."""
        return self.follow_line(lines[0], FAST_SPEED_MPS, guard) or self.follow_line(lines[1], CONTACT_SPEED_MPS, guard)

    def _solve_or_abort(self, pos_m: np.ndarray, euler: tuple[float, float, float]) -> np.ndarray:
        q = self.solve_ik(pos_m, euler, self._q_cmd)
        if q is None:
            raise _AttemptError(Outcome.UNREACHABLE)
        return q

    # --- motion ------------------------------------------------------------------------
    def _step(self) -> None:
        self.world.step()
        if self.suction.held is not None and self.world.sim_steps % SLIP_CHECK_EVERY_STEPS == 0 and self.suction.lost():
            raise _AttemptError(Outcome.DROPPED)

    def move_joints(self, q_target: np.ndarray, guard: Callable[[], bool] | None = None, steps_per_segment: int | None = None) -> bool:
        """Follow an interpolated joint path to ``q_target``; True if ``guard`` fired first."""
        q0 = self._q_cmd
        n = steps_per_segment or max(1, math.ceil(np.max(np.abs(q_target - q0) / self._max_step_rad)))
        for k in range(1, n + 1):
            self._q_cmd = q0 + (q_target - q0) * (k / n)
            self.world.command_joints(self._q_cmd)
            self._step()
            if guard is not None and guard():
                self._q_cmd = self.world.joint_positions()
                self.world.command_joints(self._q_cmd)
                return True
        return False

    def converge(self) -> None:
        """Hold the last target until the joints reach it (budgeted)."""
        for _ in range(HOLD_BUDGET_STEPS):
            if np.max(np.abs(self.world.joint_positions() - self._q_cmd)) < JOINT_REACHED_TOL_RAD:
                return
            self._step()
        raise _AttemptError(Outcome.TIMEOUT)

    def go(self, q_target: np.ndarray) -> None:
        """Unguarded joint move that must arrive."""
        self.move_joints(q_target)
        self.converge()

    def follow_line(self, path: list[np.ndarray], speed_mps: float, guard: Callable[[], bool] | None) -> bool:
        """Straight-line move through ``path``; True if ``guard`` fired."""
        steps = max(1, round(LINE_STEP_M / speed_mps / C.TIME_STEP_S))
        return any(self.move_joints(q, guard, steps) for q in path)

    # --- the pick ----------------------------------------------------------------------
    def execute(
        self,
        target_m: np.ndarray,
        mode: str,
        on_waypoint: Callable[[str], None] | None = None,
        on_view_clear: Callable[[], None] | None = None,
    ) -> PickResult:
        """Try to pick the parcel at ``target_m`` and deliver it to the conveyor.

        ``on_view_clear`` is called at the drop pose if the wall is at rest there (the arm
        and its parcel are over the conveyor, out of the camera's view, and nothing in view
        moves again during the attempt): a frame taken then overlaps the rest of the motion.
        ``result.view_cleared`` says whether it was; if not, the caller takes the next
        frame itself once the attempt is over (the cell does, after its failure rule)."""
        notify = on_waypoint or (lambda name: None)
        view_clear = on_view_clear or (lambda: None)
        start = self.world.sim_steps
        target_m = np.asarray(target_m, float)
        kind = pick_type_for(float(target_m[2]), mode)
        result = PickResult(Outcome.SUCCESS, kind)
        if not in_workspace(target_m):
            result.outcome = Outcome.OUT_OF_WORKSPACE
            return result
        euler = C.SIDE_PICK_EULER if kind == "side" else C.TOP_PICK_EULER
        approach = np.array([1.0, 0.0, 0.0]) if kind == "side" else np.array([0.0, 0.0, -1.0])
        pre_pick = target_m - C.PRE_PICK_DISTANCE_M * approach
        q_pre = self.solve_ik(pre_pick, euler, self._q_cmd)
        lines = None if q_pre is None else self.plan_guarded(pre_pick, target_m, approach, C.APPROACH_OVERSHOOT_M, euler, q_pre)
        if lines is None or not self.carry_reachable(target_m, kind, lines[1][-1]):  # refused before the robot moves
            result.outcome = Outcome.UNREACHABLE
            return result
        try:
            notify("pre_pick")
            self.go(q_pre)
            tip = self._approach_and_grip(lines, target_m, approach, result, notify)
            self._carry_to_conveyor(tip, kind, euler, result, notify, view_clear)
        except _AttemptError as abort:
            result.outcome = abort.outcome
            self.suction.release()
        self.clear_belt()
        notify("out_of_camera")
        self._return_out_of_camera()
        self.world.settle(SETTLE_BUDGET_STEPS)
        result.sim_steps = self.world.sim_steps - start
        return result

    def _approach_and_grip(
        self, lines, target_m: np.ndarray, approach: np.ndarray, result: PickResult, notify: Callable[[str], None]
    ) -> np.ndarray:
        """The guarded approach from the pre-pick pose; on contact with a parcel, grip the one
        nearest the target and note it and the accuracy error in ``result``; the tip, m."""
        notify("approach")
        touched = self.follow_guarded(lines, lambda: bool(self.world.cup_contacts()))
        parcels = [b for b in self.world.cup_contacts() if self.world.is_parcel(b)]
        if not touched or not parcels:
            raise _AttemptError(Outcome.NO_CONTACT)
        notify("grip")
        tip, _ = self.world.tool_pose()
        parcel = min(parcels, key=lambda b: float(np.linalg.norm(self.world.parcel_pose(b)[0] - target_m)))
        centre, rot = self.world.parcel_pose(parcel)
        result.parcel_id = parcel
        result.accuracy_error_m = face_centre_error_m(tip, approach, centre, rot)
        self.suction.grip(parcel)
        return tip

    def _carry_to_conveyor(
        self,
        tip: np.ndarray,
        kind: str,
        euler: tuple[float, float, float],
        result: PickResult,
        notify: Callable[[str], None],
        view_clear: Callable[[], None],
    ) -> None:
        """Post-pick retreat, lift, turn, drop pose (``view_clear`` there if the wall is at
        rest), guarded descent onto the belt and release; DROPPED in ``result`` if the
        parcel does not lie on the belt."""
        offset = C.SIDE_POST_PICK_OFFSET_M if kind == "side" else C.TOP_POST_PICK_OFFSET_M
        post = tip + np.array(offset)
        notify("post_pick")
        retreat = self.plan_line(tip, post, euler, self._q_cmd)
        if retreat is None:
            raise _AttemptError(Outcome.UNREACHABLE)
        self.follow_line(retreat, FAST_SPEED_MPS, guard=None)
        self.converge()
        lift = np.array([post[0], post[1], C.LIFT_Z_M])
        notify("lift")
        self.go(self._solve_or_abort(lift, euler))
        notify("turn")
        self.go(self._solve_or_abort(lift, C.TOP_PICK_EULER))
        drop = np.array(C.DROP_POSE[0])
        notify("drop")
        self.go(self._solve_or_abort(drop, C.DROP_POSE[1]))
        notify("descent")
        if self.world.at_rest:
            view_clear()
            result.view_cleared = True
        held = self.suction.held
        belt_z = C.CONVEYOR_CENTER_M[2] + C.CONVEYOR_HALF_EXTENTS_M[2]
        centre, rot = self.world.parcel_pose(held)
        bottom_z = centre[2] - C.PARCEL_EDGE_M / 2 * np.abs(rot[2]).sum()
        contact = drop - np.array([0.0, 0.0, bottom_z - belt_z])
        lines = self.plan_guarded(drop, contact, np.array([0.0, 0.0, -1.0]), C.APPROACH_OVERSHOOT_M, C.DROP_POSE[1], self._q_cmd)
        if lines is None:
            raise _AttemptError(Outcome.UNREACHABLE)
        self.follow_guarded(lines, lambda: self.world.conveyor_id in self.world.body_contacts(held))
        notify("release")
        self.suction.release()
        self.world.step(RELEASE_STEPS)
        if self.world.conveyor_id not in self.world.body_contacts(held):
            result.outcome = Outcome.DROPPED

    def carry_reachable(self, target_m: np.ndarray, kind: str, q_grip: np.ndarray) -> bool:
        """True if post-pick, lift, turn and drop are reachable from a grip at ``target_m``
        (planned before the robot moves, so no parcel is let go in mid-air for want of IK)."""
        euler = C.SIDE_PICK_EULER if kind == "side" else C.TOP_PICK_EULER
        offset = C.SIDE_POST_PICK_OFFSET_M if kind == "side" else C.TOP_POST_PICK_OFFSET_M
        post = target_m + np.array(offset)
        retreat = self.plan_line(target_m, post, euler, q_grip)
        if retreat is None:
            return False
        lift = np.array([post[0], post[1], C.LIFT_Z_M])
        q = retreat[-1]
        for pos, orientation in ((lift, euler), (lift, C.TOP_PICK_EULER), (np.array(C.DROP_POSE[0]), C.DROP_POSE[1])):
            q = self.solve_ik(pos, orientation, q)
            if q is None:
                return False
        return True

    def clear_belt(self) -> None:
        """The conveyor carries away whatever lies on it (delivered or dropped there)."""
        for body in [b for b in self.world.parcels if self.world.conveyor_id in self.world.body_contacts(b)]:
            self.world.remove_parcel(body)

    def _return_out_of_camera(self) -> None:
        try:
            self.go(self.q_out_of_camera)
        except _AttemptError:  # stuck: recover by placing the arm back, as an operator would
            self.world.reset_joints(self.q_out_of_camera)
            self._q_cmd = self.q_out_of_camera.copy()

    def home(self) -> None:
        """Put the arm at the out-of-camera pose at once (episode start)."""
        self.world.reset_joints(self.q_out_of_camera)
        self._q_cmd = self.q_out_of_camera.copy()
