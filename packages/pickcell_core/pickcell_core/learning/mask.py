"""The workspace mask: which pixels of a frame a learner may pick.

A pixel is masked in when its robot-frame point, deprojected from the frame's depth with
the camera model (``Deprojector.xyz``, the conversion the executor makes before it picks),
is finite and inside the safety workspace (``primitives.inside_workspace``, the test the
primitive makes before the robot moves). A pick at a masked-out pixel is one the cell
refuses as out_of_workspace. The mask is computed from the depth image alone, never from
the simulator's state, so it works the same on a real camera's depth: a missing reading
(NaN, inf) is masked out, and so is depth 0, whose point is the camera's own position,
outside the workspace.

The authors' public code (VittorioGiammarino/RL-for-unloading-from-pixels, commit 5fcf5d1)
builds its ``safety_mask`` the same way, per pixel in a Python loop (agents/DQN.py,
``compute_safety_mask``, lines 158-180, on the point cloud of sequential_picking_task/task.py
``update_point_cloud``, lines 95-97) with the robot's workspace bounds of
sequential_picking_task/robot.py line 45, ours too. It uses the mask for acting only: uniform
exploration over the valid pixels (falling back to every pixel when there is none, DQN.py
lines 225-232 and 256-263), and +200 added to the logits of valid pixels before Boltzmann
sampling (line 266) and before the greedy arg-max (lines 202-204). Its Q-learning target
takes the arg-max over every next-state pixel, masked or not (``act_batch`` and
``update_critic``, lines 292-307; the replay holds no point clouds). ``learning/policy.py``
applies a mask from here the same way, but as a hard mask (see ``choose_pixel``).
"""

from __future__ import annotations

import functools

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector, observation_intrinsics
from pickcell_core.sim.primitives import inside_workspace

MASKS = ("none", "workspace")  # what a learner may pick: every pixel, or the workspace's


def workspace_mask(depth_m: np.ndarray, deprojector: Deprojector) -> np.ndarray:
    """(H, W) bool: True where the pixel's robot-frame point, from ``depth_m`` (float, metres
    along the optical axis, H x W as the deprojector's intrinsics) is finite and inside the
    safety workspace."""
    if not isinstance(deprojector, Deprojector):
        raise ValueError(f"deprojector must be a camera.Deprojector, got {type(deprojector).__name__}")
    if not isinstance(depth_m, np.ndarray) or not np.issubdtype(depth_m.dtype, np.floating):
        kind = depth_m.dtype if isinstance(depth_m, np.ndarray) else type(depth_m).__name__
        raise ValueError(f"depth_m must be a float array of metres, got {kind}")
    size_px = (deprojector.intrinsics.height_px, deprojector.intrinsics.width_px)
    if depth_m.shape != size_px:
        raise ValueError(f"depth_m is {depth_m.shape}, the deprojector's camera gives {size_px} (H, W)")
    with np.errstate(invalid="ignore", over="ignore"):  # a missing reading (NaN, inf) gives a non-finite point: masked out
        return inside_workspace(deprojector.xyz(depth_m))


@functools.lru_cache(maxsize=8)
def deprojector_for(obs_size_px: int) -> Deprojector:
    """The (shared, cached) deprojector of the cell's observation of ``obs_size_px`` pixels square."""
    if not isinstance(obs_size_px, int) or isinstance(obs_size_px, bool) or not C.MIN_OBS_SIZE_PX <= obs_size_px <= C.MAX_OBS_SIZE_PX:
        raise ValueError(f"obs_size_px must be an integer in [{C.MIN_OBS_SIZE_PX}, {C.MAX_OBS_SIZE_PX}], got {obs_size_px!r}")
    return Deprojector(observation_intrinsics(obs_size_px))


def mask_of(kind: str, depth_m: np.ndarray) -> np.ndarray | None:
    """The mask of ``kind`` (MASKS) for an observation's depth: None for ``none``."""
    if kind not in MASKS:
        raise ValueError(f"mask must be one of {MASKS}, got {kind!r}")
    return observation_mask(depth_m) if kind == "workspace" else None


def checkpoint_mask(chosen: str, meta: dict | None) -> str:
    """The mask a policy acts with: ``chosen`` (one of MASKS) if given, else the one its
    checkpoint was trained with (``meta["mask"]``; none if it has none, or with no checkpoint,
    ``meta`` None), so that a learned policy acts as it learned. ValueError for any other value."""
    kind = chosen or (meta or {}).get("mask", "none")
    if kind not in MASKS:
        source = "" if chosen else " (the checkpoint's)"
        raise ValueError(f"mask must be one of {MASKS}, got {kind!r}{source}")
    return kind


def observation_mask(depth_m: np.ndarray) -> np.ndarray:
    """``workspace_mask`` of a square observation's depth, with the cell camera's model at its size."""
    shape = getattr(depth_m, "shape", ())
    if len(shape) != 2 or shape[0] != shape[1]:
        raise ValueError(f"an observation's depth is square (H == W), got shape {shape}")
    return workspace_mask(depth_m, deprojector_for(int(shape[0])))
