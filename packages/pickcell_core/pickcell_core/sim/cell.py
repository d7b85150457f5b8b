"""One picking cell: the world, its wall, camera and pick primitive, and the episode.

The task of the paper: up to T = 42 pick attempts, each chosen as a pixel of the current
observation; the score is the number of parcels delivered to the conveyor. Parcels
that fall stay in the world; what a failed attempt does is the failure rule (task.py:
``discard`` takes the last-generated parcel away, ``keep`` leaves the wall as it is). A
pixel goes to a robot-frame point through the depth at that pixel (the frame it was
chosen on), then to a side or top pick by mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Camera, Frame
from pickcell_core.sim.primitives import SETTLE_BUDGET_STEPS, Outcome, PickPrimitive, PickResult
from pickcell_core.sim.scene import spawn_wall
from pickcell_core.sim.suction import Suction
from pickcell_core.sim.world import World
from pickcell_core.task import DEFAULT_FAILURE, episode_end, parcel_to_discard, task_reward, validate_failure, validate_mode


def validate_pixel(pixel: object, size_px: int) -> tuple[int, int]:
    """(row, col) as ints, or ValueError naming the bad value and the valid range."""
    valid = f"(row, col) integers in [0, {size_px - 1}]"
    if isinstance(pixel, np.ndarray):
        if pixel.shape != (2,):
            raise ValueError(f"pick pixel must have shape (2,), got shape {pixel.shape}; expected {valid}")
        pixel = pixel.tolist()
    if not isinstance(pixel, (tuple, list)) or len(pixel) != 2:
        raise ValueError(f"pick pixel must be a pair {valid}, got {pixel!r}")
    for name, v in zip(("row", "col"), pixel, strict=True):
        if isinstance(v, (float, np.floating)) and math.isnan(v):
            raise ValueError(f"pick {name} is NaN; expected {valid}")
    out = []
    for name, v in zip(("row", "col"), pixel, strict=True):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"pick {name} must be an integer, got {v!r} ({type(v).__name__}); expected {valid}")
        if not 0 <= int(v) < size_px:
            raise ValueError(f"pick {name} = {int(v)} is outside the image; expected {valid}")
        out.append(int(v))
    return out[0], out[1]


@dataclass
class Attempt:
    """One pick of an episode, as the summary reports it."""

    pixel: tuple[int, int]
    point_m: tuple[float, float, float]
    result: PickResult
    reward: float
    discarded_id: int = -1  # the parcel the failure rule took away after this attempt (-1: none)


@dataclass
class EpisodeState:
    """Bookkeeping of the episode in progress."""

    seed: int
    mode: str
    failure: str = DEFAULT_FAILURE
    attempts: list[Attempt] = field(default_factory=list)
    discarded: list[int] = field(default_factory=list)  # parcels the failure rule took away

    @property
    def picked(self) -> int:
        """Parcels delivered so far."""
        return sum(a.result.outcome == Outcome.SUCCESS for a in self.attempts)


class PickingCell:
    """A simulated cell that runs episodes of up to 42 pixel picks."""

    def __init__(self, obs_size_px: int = C.DEFAULT_OBS_SIZE_PX, render_path: str = "fast") -> None:
        self.world = World()
        self.camera = Camera(self.world.client_id, obs_size_px, render_path)
        self.suction = Suction(self.world)
        self.primitive = PickPrimitive(self.world, self.suction)
        self.episode: EpisodeState | None = None
        self.frame: Frame | None = None

    @property
    def obs_size_px(self) -> int:
        """Side of the square observation (pixels)."""
        return self.camera.obs_size_px

    def reset(self, seed: int, mode: str = "side", capture: bool = True, failure: str = DEFAULT_FAILURE) -> Frame | None:
        """Start an episode: a new seeded wall, the arm out of view; returns the first frame
        (``capture=False``: the frames come from elsewhere, e.g. the camera node).
        ``failure`` is the failure rule of the episode (task.py)."""
        mode, failure = validate_mode(mode), validate_failure(failure)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.suction.forget()
        self.world.rebuild()
        self.primitive.home()
        spawn_wall(self.world, np.random.default_rng(int(seed)))
        self.episode = EpisodeState(int(seed), mode, failure)
        self.frame = self.camera.capture() if capture else None
        return self.frame

    @property
    def terminated(self) -> bool:
        """True once no parcel is left: the task is over."""
        return episode_end(len(self._require_episode().attempts), len(self.world.parcels))[0]

    @property
    def truncated(self) -> bool:
        """True once the attempts are spent with parcels left (a time limit)."""
        return episode_end(len(self._require_episode().attempts), len(self.world.parcels))[1]

    @property
    def done(self) -> bool:
        """True once the episode is over: terminated or truncated."""
        return self.terminated or self.truncated

    def pick(
        self,
        pixel: object,
        on_waypoint: Callable[[str], None] | None = None,
        xyz_m: np.ndarray | None = None,
        on_view_clear: Callable[[], None] | None = None,
        point_m: np.ndarray | None = None,
    ) -> Attempt:
        """Attempt the pick at ``pixel`` (row, col). The point comes from ``xyz_m``, the
        robot-frame points of the frame the pixel was chosen on (default: the cell's own
        current frame, which is then captured anew as soon as the arm is out of view).
        ``on_view_clear`` is called once the next frame can be taken (at the drop pose, see
        PickPrimitive.execute, or after the attempt and the failure rule): the camera node
        renders then, during the rest of the motion where it can. A failure that comes after
        the view was cleared changes the wall under ``discard``: the view is cleared again.
        ``point_m``: the point to pick at instead of the pixel's (a pose goal's position)."""
        ep = self._require_episode()
        row, col = validate_pixel(pixel, self.obs_size_px)
        if self.done:
            raise ValueError(f"the episode is over ({len(ep.attempts)} attempts, {len(self.world.parcels)} parcels left): reset first")
        own_frame = xyz_m is None
        if own_frame and self.frame is None:
            raise RuntimeError("no frame to pick on: reset with capture, or pass xyz_m")
        point = (self.frame.xyz_m if own_frame else xyz_m)[row, col].astype(float) if point_m is None else np.asarray(point_m, float)

        def view_clear() -> None:
            if own_frame:
                self.frame = self.camera.capture()
            if on_view_clear is not None:
                on_view_clear()

        result = self.primitive.execute(point, ep.mode, on_waypoint, view_clear)
        success = result.outcome == Outcome.SUCCESS
        discarded = None if success or ep.failure == "keep" else self.discard()
        if not result.view_cleared or discarded is not None:
            view_clear()
        reward = task_reward(success, result.accuracy_error_m)
        attempt = Attempt((row, col), tuple(float(v) for v in point), result, reward, -1 if discarded is None else discarded)
        ep.attempts.append(attempt)
        return attempt

    def discard(self) -> int | None:
        """The failure rule ``discard``: take the last-generated parcel away, let the wall
        settle; the parcel's id (None if none was left)."""
        body = parcel_to_discard(self.world.parcels)
        if body is not None:
            self.world.discard_parcel(body)
            self.world.settle(SETTLE_BUDGET_STEPS)
            self._require_episode().discarded.append(body)
        return body

    def parcel_poses(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Privileged: the true pose of every parcel in the world (for the expert)."""
        return {b: self.world.parcel_pose(b) for b in self.world.parcels}

    def _require_episode(self) -> EpisodeState:
        if self.episode is None:
            raise RuntimeError("no episode: call reset(seed, mode) first")
        return self.episode

    def close(self) -> None:
        """Release the PyBullet client."""
        self.world.close()
