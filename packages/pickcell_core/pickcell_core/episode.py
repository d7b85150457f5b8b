"""Run whole episodes in-process with a named policy and summarise them."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from pickcell_core.policies.expert import ScriptedExpert
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.primitives import Outcome

POLICIES = ("expert", "random")


def make_policy(name: str, cell: PickingCell, mode: str, seed: int) -> Callable[[], tuple[int, int]]:
    """A callable giving the next pick pixel for ``cell`` under the named policy."""
    if name == "expert":
        expert = ScriptedExpert(mode)

        def act() -> tuple[int, int]:
            pixel = expert.act(cell.frame, cell.parcel_poses())
            return pixel if pixel is not None else (0, 0)

        return act
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda: (int(rng.integers(cell.obs_size_px)), int(rng.integers(cell.obs_size_px)))
    raise ValueError(f"policy must be one of {POLICIES}, got {name!r}")


def summarise(cell: PickingCell, wall_s: float, sim_steps: int) -> dict:
    """The episode summary printed by ``pickcell episode --json``."""
    ep = cell.episode
    counts = Counter(a.result.outcome.value for a in ep.attempts)
    return {
        "seed": ep.seed,
        "mode": ep.mode,
        "obs_size": cell.obs_size_px,
        "render_path": cell.camera.render_path,
        "picked": ep.picked,
        "attempts": len(ep.attempts),
        "parcels_left": len(cell.world.parcels),
        "outcomes": {o.value: counts.get(o.value, 0) for o in Outcome},
        "return": round(sum(a.reward for a in ep.attempts), 6),
        "wall_s": round(wall_s, 4),
        "sim_steps": sim_steps,
        "sim_steps_per_pick": round(sim_steps / max(1, len(ep.attempts)), 1),
        "per_attempt": [
            {"pixel": list(a.pixel), "outcome": a.result.outcome.value, "pick_type": a.result.pick_type,
             "accuracy_error_m": None if np.isnan(a.result.accuracy_error_m) else round(a.result.accuracy_error_m, 5),
             "parcel_id": a.result.parcel_id, "reward": round(a.reward, 6), "sim_steps": a.result.sim_steps}
            for a in ep.attempts
        ],
    }  # fmt: skip


def run_episode(cell: PickingCell, policy: str, seed: int, mode: str, on_frame: Callable | None = None) -> dict:
    """Reset ``cell`` with ``seed``/``mode``, run the episode with ``policy``, summarise it."""
    start_s = time.perf_counter()
    cell.reset(seed, mode)
    act = make_policy(policy, cell, mode, seed)
    if on_frame:
        on_frame(cell.frame)
    while not cell.done:
        cell.pick(act())
        if on_frame:
            on_frame(cell.frame)
    return summarise(cell, time.perf_counter() - start_s, cell.world.sim_steps)  # counted from the reset
