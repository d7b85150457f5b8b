"""Run whole episodes in-process with a named policy and summarise them."""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from pickcell_core.learning.mask import mask_of
from pickcell_core.policies.expert import ScriptedExpert
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.primitives import Outcome, PickResult
from pickcell_core.task import DEFAULT_FAILURE

POLICIES = ("expert", "random")


def make_policy(name: str, cell: PickingCell, mode: str, seed: int) -> Callable[[], tuple[int, int]]:
    """A callable giving the next pick pixel for ``cell`` under the named policy."""
    if name == "expert":
        expert = ScriptedExpert(mode)

        def act() -> tuple[int, int]:
            pixel = expert.act(cell.frame, cell.parcel_poses())
            # Nothing pickable in view: spend the attempt on the top-left pixel, which is
            # background (out of the workspace), as a policy without a choice would.
            return pixel if pixel is not None else (0, 0)

        return act
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda: (int(rng.integers(cell.obs_size_px)), int(rng.integers(cell.obs_size_px)))
    raise ValueError(f"policy must be one of {POLICIES}, got {name!r}")


def attempt_record(pixel: tuple[int, int], result: PickResult, reward: float, discarded_id: int = -1) -> dict:
    """One attempt as the episode summary lists it (``discarded_id``: the parcel the failure
    rule took away after it, -1 for none)."""
    return {
        "pixel": list(pixel),
        "outcome": result.outcome.value,
        "pick_type": result.pick_type,
        "accuracy_error_m": None if math.isnan(result.accuracy_error_m) else round(result.accuracy_error_m, 5),
        "parcel_id": result.parcel_id,
        "reward": round(reward, 6),
        "sim_steps": result.sim_steps,
        "discarded_id": discarded_id,
    }


def summary(episode: dict, per_attempt: list[dict], parcels_left: int, wall_s: float, sim_steps: int) -> dict:
    """The episode summary printed by ``pickcell episode --json`` and ``pickcell up --json``.

    ``episode`` holds seed, mode, failure, obs_size and render_path."""
    counts = Counter(a["outcome"] for a in per_attempt)
    return {
        **episode,
        "picked": counts.get(Outcome.SUCCESS.value, 0),
        "attempts": len(per_attempt),
        "parcels_left": parcels_left,
        "outcomes": {o.value: counts.get(o.value, 0) for o in Outcome},
        "return": round(sum(a["reward"] for a in per_attempt), 6),
        "discarded": sum(a.get("discarded_id", -1) >= 0 for a in per_attempt),
        "wall_s": round(wall_s, 4),
        "sim_steps": sim_steps,
        "sim_steps_per_pick": round(sim_steps / max(1, len(per_attempt)), 1),
        "per_attempt": per_attempt,
    }


def summarise(cell: PickingCell, wall_s: float) -> dict:
    """Summary of the cell's current episode."""
    ep = cell.episode
    info = {"seed": ep.seed, "mode": ep.mode, "failure": ep.failure, "obs_size": cell.obs_size_px, "render_path": cell.camera.render_path}
    records = [attempt_record(a.pixel, a.result, a.reward, a.discarded_id) for a in ep.attempts]
    return summary(info, records, len(cell.world.parcels), wall_s, cell.world.sim_steps)  # steps counted from the reset


def run_episode(
    cell: PickingCell,
    policy: str | Callable[[np.ndarray], tuple[int, int]],
    seed: int,
    mode: str,
    on_frame: Callable | None = None,
    failure: str = DEFAULT_FAILURE,
    mask: str = "none",
) -> dict:
    """Reset ``cell`` with ``seed``/``mode``/``failure``, run the episode with ``policy`` (a name
    of POLICIES, or a callable from the RGB observation to a pixel; with ``mask`` workspace,
    it is also given ``mask=`` the frame's workspace mask), summarise it."""
    start_s = time.perf_counter()
    cell.reset(seed, mode, failure=failure)
    mask_of(mask, cell.frame.depth_m)  # a bad name fails before the first pick
    if not callable(policy):
        act = make_policy(policy, cell, mode, seed)
    elif mask == "none":
        act = lambda: policy(cell.frame.rgb)  # noqa: E731
    else:
        act = lambda: policy(cell.frame.rgb, mask=mask_of(mask, cell.frame.depth_m))  # noqa: E731
    if on_frame:
        on_frame(cell.frame)
    while not cell.done:
        cell.pick(act())
        if on_frame:
            on_frame(cell.frame)
    return summarise(cell, time.perf_counter() - start_s)
