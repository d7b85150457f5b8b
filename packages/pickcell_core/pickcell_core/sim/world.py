"""The physics world of one cell: a PyBullet client with floor, arm, conveyor, parcels.

The world owns PyBullet and time. Every PyBullet call names this world's client id,
so several worlds live in one process. Time advances only through ``step``, counted
in simulation steps, never by the wall clock: a seed gives the same episode anywhere.

Parcels are maximal-coordinate rigid bodies (about 5x cheaper to simulate than
PyBullet's default multibodies when the wall is awake) and are put to sleep as soon
as they are at rest, so a step of a resting wall costs microseconds, not milliseconds.
Their collision boxes are PARCEL_COLUMN_GAP_M narrower in y than they look, so the
columns do not touch: each column is its own physics island, and touching one parcel
wakes its column, not the whole wall.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C
from pickcell_core.sim.kinematics import TOOL_LINK, link_indices, urdf_path

REST_SPEED_MPS = 0.02
REST_SPIN_RADPS = 0.1
REST_CHECK_EVERY_STEPS = 4
REST_CHECKS_NEEDED = 2


def _floor_grid(x_m: range, y_m: range) -> tuple[list[list[float]], list[int]]:
    """Vertices and triangle indices of a flat grid of 1 m squares at z = 0."""
    nx = len(x_m)
    vertices = [[float(x), float(y), 0.0] for y in y_m for x in x_m]
    indices = []
    for j in range(len(y_m) - 1):
        for i in range(nx - 1):
            a = j * nx + i
            indices += [a, a + 1, a + nx + 1, a, a + nx + 1, a + nx]
    return vertices, indices


FLOOR_VERTICES, FLOOR_INDICES = _floor_grid(range(-3, 7), range(-5, 6))


class World:
    """A headless PyBullet world holding the static cell and the arm."""

    def __init__(self) -> None:
        self.client_id = pb.connect(pb.DIRECT)
        # Called every ``observe_every`` physics steps (a node publishes the arm's state at a
        # steady rate of simulated time); kept across rebuilds.
        self.observer: Callable[[], None] | None = None
        self.observe_every = 1
        self.rebuild()

    def rebuild(self) -> None:
        """Empty the simulation and build the static cell anew, so that an episode never
        depends on what ran before it (body ids, contact caches, solver warm starts)."""
        cid = self.client_id
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -C.GRAVITY_MPS2, physicsClientId=cid)
        pb.setTimeStep(C.TIME_STEP_S, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            numSolverIterations=C.SOLVER_ITERATIONS,
            deterministicOverlappingPairs=1,
            contactBreakingThreshold=C.CONTACT_BREAKING_M,
            physicsClientId=cid,
        )
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        # The floor is drawn as a mesh of 1 m squares: TinyRenderer interpolates depth
        # poorly over triangles many metres long, and the two render paths would disagree.
        plane_vis = pb.createVisualShape(
            pb.GEOM_MESH, vertices=FLOOR_VERTICES, indices=FLOOR_INDICES, rgbaColor=[0.55, 0.55, 0.55, 1.0], physicsClientId=cid
        )
        self.floor_id = pb.createMultiBody(0.0, plane, plane_vis, physicsClientId=cid)
        belt = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=C.CONVEYOR_HALF_EXTENTS_M, physicsClientId=cid)
        belt_vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=C.CONVEYOR_HALF_EXTENTS_M, rgbaColor=[0.2, 0.25, 0.3, 1.0], physicsClientId=cid
        )
        self.conveyor_id = pb.createMultiBody(0.0, belt, belt_vis, C.CONVEYOR_CENTER_M, physicsClientId=cid)
        self.robot_id = pb.loadURDF(urdf_path(), useFixedBase=True, physicsClientId=cid)
        self.arm_joints, links = link_indices(self.robot_id, cid)
        self.tool_link = links[TOOL_LINK]
        self.cup_link = links["suction_cup"]
        self.reset_joints(C.REST_JOINTS_RAD)
        half = C.PARCEL_EDGE_M / 2
        collision_half = [half, half - C.PARCEL_COLUMN_GAP_M / 2, half]
        self._parcel_shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=collision_half, physicsClientId=cid)
        self.parcels: list[int] = []
        self.parcel_rgba: dict[int, tuple[float, float, float, float]] = {}
        self.held_parcel: int | None = None  # set through begin_hold / end_hold
        self.sim_steps = 0  # since the last rebuild, i.e. since the episode's reset
        self._resting_checks = 0
        self._maybe_moving = False

    # --- time --------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` steps; put the parcels to sleep once they are at rest."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client_id)
            self.sim_steps += 1
            if self._maybe_moving and self.sim_steps % REST_CHECK_EVERY_STEPS == 0:
                self._sleep_if_at_rest()
            if self.observer is not None and self.sim_steps % self.observe_every == 0:
                self.observer()

    def begin_hold(self, parcel: int) -> None:
        """The cup took ``parcel``."""
        self.held_parcel = parcel
        self.mark_moving()

    def end_hold(self) -> None:
        """The cup let go."""
        self.held_parcel = None
        self.mark_moving()

    def _touches_parcels(self, body: int) -> bool:
        return any(self.is_parcel(p[2]) for p in pb.getContactPoints(bodyA=body, physicsClientId=self.client_id))

    def mark_moving(self) -> None:
        """Something touched the parcels: watch them until they are at rest again."""
        self._maybe_moving = True
        self._resting_checks = 0

    @property
    def at_rest(self) -> bool:
        """True while every parcel not held is at rest (asleep): nothing moves in the wall."""
        return not self._maybe_moving

    def settle(self, max_steps: int) -> bool:
        """Step until every parcel is at rest (and asleep) or ``max_steps`` are spent."""
        start = self.sim_steps
        while self._maybe_moving and self.sim_steps - start < max_steps:
            self.step()
        return self.at_rest

    def _sleep_if_at_rest(self) -> None:
        held = self.held_parcel
        if held is not None and self._touches_parcels(held):
            self._resting_checks = 0
            return
        for body in self.parcels:
            if body == held:
                continue
            lin, ang = pb.getBaseVelocity(body, physicsClientId=self.client_id)
            if np.dot(lin, lin) > REST_SPEED_MPS**2 or np.dot(ang, ang) > REST_SPIN_RADPS**2:
                self._resting_checks = 0
                return
        self._resting_checks += 1
        if self._resting_checks >= REST_CHECKS_NEEDED:
            for body in self.parcels:
                if body != held:
                    pb.changeDynamics(body, -1, activationState=pb.ACTIVATION_STATE_SLEEP, physicsClientId=self.client_id)
            self._maybe_moving = False

    # --- parcels -----------------------------------------------------------------------
    def add_parcel(self, position_m: np.ndarray, rgba: tuple[float, float, float, float]) -> int:
        """Add one parcel cube (sleeping allowed) and return its body id."""
        cid = self.client_id
        half = [C.PARCEL_EDGE_M / 2] * 3
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
        body = pb.createMultiBody(C.PARCEL_MASS_KG, self._parcel_shape, vis, position_m, useMaximalCoordinates=True, physicsClientId=cid)
        pb.changeDynamics(body, -1, lateralFriction=0.6, activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=cid)
        self.parcels.append(body)
        self.parcel_rgba[body] = tuple(rgba)
        self.mark_moving()
        return body

    def remove_parcel(self, body: int) -> None:
        """Take a parcel out of the world (the conveyor carried it away)."""
        pb.removeBody(body, physicsClientId=self.client_id)
        self.parcels.remove(body)
        del self.parcel_rgba[body]

    def discard_parcel(self, body: int) -> None:
        """Take a parcel away (the failure rule ``discard``) and wake the others, so that none
        is left floating where it rested on the one removed."""
        self.remove_parcel(body)
        for other in self.parcels:
            pb.changeDynamics(other, -1, activationState=pb.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.client_id)
        self.mark_moving()

    def clear_parcels(self) -> None:
        """Remove every parcel."""
        for body in list(self.parcels):
            self.remove_parcel(body)

    def is_parcel(self, body: int) -> bool:
        """True if ``body`` is a parcel of this world."""
        return body in self.parcels

    def parcel_quat(self, body: int) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """(position_m, quaternion xyzw) of a parcel."""
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=self.client_id)
        return np.array(pos), quat

    def mirror(self, joints_rad: np.ndarray, parcels: dict[int, tuple[np.ndarray, tuple, tuple]]) -> None:
        """Put this world into another world's state, for rendering only: the arm's
        joints and each parcel's pose; ``parcels`` maps id -> (position, quat, rgba).
        Parcels are created in id order after a rebuild, so ids match the source's."""
        for body in [b for b in self.parcels if b not in parcels]:
            self.remove_parcel(body)
        for body in sorted(b for b in parcels if b not in self.parcels):
            created = self.add_parcel(parcels[body][0], parcels[body][2])
            if created != body:
                raise ValueError(f"parcel ids differ from the source world's ({created} != {body}): rebuild first")
        for body, (pos, quat, _) in parcels.items():
            pb.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.client_id)
        for j, q in zip(self.arm_joints, joints_rad, strict=True):
            pb.resetJointState(self.robot_id, j, float(q), 0.0, physicsClientId=self.client_id)

    def parcel_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """(position_m, 3x3 rotation) of a parcel."""
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=self.client_id)
        return np.array(pos), np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)

    # --- robot -------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """Current arm joint angles (rad)."""
        states = pb.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self.client_id)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        """Current arm joint speeds (rad/s)."""
        states = pb.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self.client_id)
        return np.array([s[1] for s in states])

    def reset_joints(self, joints_rad: np.ndarray) -> None:
        """Teleport the arm to ``joints_rad`` at rest and hold it there."""
        for j, q in zip(self.arm_joints, joints_rad, strict=True):
            pb.resetJointState(self.robot_id, j, q, 0.0, physicsClientId=self.client_id)
        self.command_joints(joints_rad)

    def command_joints(self, joints_rad: np.ndarray) -> None:
        """Set the joint position (PD) targets."""
        pb.setJointMotorControlArray(
            self.robot_id,
            self.arm_joints,
            pb.POSITION_CONTROL,
            targetPositions=list(joints_rad),
            forces=C.JOINT_MAX_FORCE_NM,
            positionGains=[0.3] * 6,
            velocityGains=[1.0] * 6,
            physicsClientId=self.client_id,
        )

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position_m, 3x3 rotation) of the suction tip in the simulation now."""
        state = pb.getLinkState(self.robot_id, self.tool_link, computeForwardKinematics=True, physicsClientId=self.client_id)
        return np.array(state[4]), np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def cup_contacts(self) -> list[int]:
        """Body ids the suction cup touches now."""
        points = pb.getContactPoints(bodyA=self.robot_id, linkIndexA=self.cup_link, physicsClientId=self.client_id)
        return sorted({p[2] for p in points})

    def body_contacts(self, body: int) -> list[int]:
        """Body ids that ``body`` touches now."""
        return sorted({p[2] for p in pb.getContactPoints(bodyA=body, physicsClientId=self.client_id)})

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        if self.client_id >= 0:
            pb.disconnect(physicsClientId=self.client_id)
            self.client_id = -1
