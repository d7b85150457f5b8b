"""PickingEnv: the cell as a Gymnasium environment (the in-process fast path, no ROS).

An action is a pick pixel (row, col) of the current observation; the reward is the task
reward f = 1 - 2 * accuracy_error on success, else 0. An episode ends (terminated) when
no parcel is left, or is cut (truncated) after T = 42 attempts with parcels left. What a
failed attempt does is the failure rule (``failure``, see pickcell_core.task): under
``discard`` (the default, the paper's simulator) it takes a parcel away, so every episode
terminates within 42 attempts; under ``keep`` the wall stays and episodes can be truncated.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pickcell_core.policies.expert import ScriptedExpert
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Frame
from pickcell_core.sim.cell import Attempt, PickingCell
from pickcell_core.task import DEFAULT_FAILURE, validate_failure, validate_mode


class PickingEnv(gym.Env):
    """Sequential picking from pixels: 42 parcels, up to 42 attempts, one pixel per attempt."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        obs_size: int = C.DEFAULT_OBS_SIZE_PX,
        mode: str = "side",
        render_path: str = "fast",
        render_mode: str | None = None,
        failure: str = DEFAULT_FAILURE,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.mode, self.failure = validate_mode(mode), validate_failure(failure)
        self.render_mode = render_mode
        self.cell = PickingCell(obs_size, render_path)
        n = self.cell.obs_size_px
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (n, n, 3), np.uint8),
                "depth": spaces.Box(0.0, C.DEPTH_FAR_M, (n, n), np.float32),
            }
        )
        self.action_space = spaces.MultiDiscrete([n, n])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """New episode. ``options={"mode": "side" | "side_top"}`` picks the mode."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict such as {{'mode': 'side'}}, got {options!r}")
        options = options or {}
        unknown = set(options) - {"mode"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['mode']")
        mode = validate_mode(options.get("mode", self.mode))
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        super().reset(seed=seed)
        self.mode = mode
        episode_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        frame = self.cell.reset(episode_seed, self.mode, failure=self.failure)
        return self._obs(frame), {
            "seed": episode_seed,
            "mode": self.mode,
            "failure": self.failure,
            "picked": 0,
            "attempts": 0,
            "parcels_left": len(self.cell.world.parcels),
        }

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        """Pick at ``action`` = (row, col); ValueError (nothing moves) for a bad action."""
        attempt = self.cell.pick(action)
        return self._obs(self.cell.frame), float(attempt.reward), self.cell.terminated, self.cell.truncated, self._info(attempt)

    def expert_action(self) -> np.ndarray:
        """The scripted expert's pick for the current frame (privileged: labels, poses)."""
        pixel = ScriptedExpert(self.mode).act(self.cell.frame, self.cell.parcel_poses())
        return np.array(pixel if pixel is not None else (0, 0), dtype=np.int64)

    def render(self) -> np.ndarray | None:
        """The current colour observation (rgb_array)."""
        return None if self.render_mode is None or self.cell.frame is None else self.cell.frame.rgb.copy()

    def close(self) -> None:
        """Release the simulator."""
        self.cell.close()

    @staticmethod
    def _obs(frame: Frame) -> dict[str, np.ndarray]:
        return {"rgb": frame.rgb, "depth": np.clip(frame.depth_m, 0.0, C.DEPTH_FAR_M)}

    def _info(self, attempt: Attempt) -> dict[str, Any]:
        ep = self.cell.episode
        return {
            "outcome": attempt.result.outcome.value,
            "pick_type": attempt.result.pick_type,
            "accuracy_error_m": None if math.isnan(attempt.result.accuracy_error_m) else attempt.result.accuracy_error_m,
            "parcel_id": attempt.result.parcel_id,
            "point_m": attempt.point_m,
            "picked": ep.picked,
            "attempts": len(ep.attempts),
            "parcels_left": len(self.cell.world.parcels),
            "discarded_id": attempt.discarded_id,
        }
