"""Evaluation of a pick policy on unseen scenes: % of parcels delivered."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from pickcell_core.episode import run_episode
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell
from pickcell_core.task import DEFAULT_FAILURE

EVAL_FIRST_SEED = 1_000_000  # demonstrations and training episodes draw their seeds below this


def check_unseen(seeds: Iterable[int], used: Iterable[int]) -> None:
    """ValueError if an evaluation seed was used for demonstrations or training."""
    overlap = sorted(set(seeds) & set(used))
    if overlap:
        raise ValueError(f"evaluation seeds {overlap[:10]} were used to make this checkpoint: choose --first-seed outside them")


def evaluate(
    act: Callable[[np.ndarray], tuple[int, int]],
    scenes: int,
    first_seed: int = EVAL_FIRST_SEED,
    mode: str = "side",
    obs_size: int = C.DEFAULT_OBS_SIZE_PX,
    on_scene: Callable[[dict], None] | None = None,
    failure: str = DEFAULT_FAILURE,
    mask: str = "none",
) -> dict:
    """Run ``scenes`` episodes (seeds first_seed, first_seed + 1, ...) with ``act`` (RGB
    observation -> pixel; with ``mask`` workspace, also given ``mask=`` the frame's workspace
    mask) under the failure rule ``failure``; parcels picked and the return (sum of f: the
    paper's Fig. 3), per scene and in total."""
    if scenes < 1:
        raise ValueError(f"scenes must be at least 1, got {scenes}")
    cell = PickingCell(obs_size)
    per_scene = []
    try:
        for seed in range(first_seed, first_seed + scenes):
            episode = run_episode(cell, act, seed, mode, failure=failure, mask=mask)
            row = {key: episode[key] for key in ("seed", "picked", "return", "attempts", "outcomes")}
            per_scene.append(row)
            if on_scene:
                on_scene(row)
    finally:
        cell.close()
    picked, parcels = sum(s["picked"] for s in per_scene), scenes * C.N_PARCELS
    return {
        "mode": mode,
        "failure": failure,
        "scenes": scenes,
        "first_seed": first_seed,
        "picked": picked,
        "parcels": parcels,
        "percent_picked": round(100.0 * picked / parcels, 2),
        "picked_per_scene": picked / scenes,
        "return_per_scene": sum(s["return"] for s in per_scene) / scenes,
        "per_scene": per_scene,
    }
