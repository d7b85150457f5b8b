"""The scripted expert's episode scores (the 10-seed figures come from bench/expert_scores.py)."""

from __future__ import annotations

import pytest

from pickcell_core.episode import run_episode
from pickcell_core.sim.cell import PickingCell

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(("mode", "seed", "at_least"), [("side", 0, 41), ("side", 1, 41), ("side_top", 0, 40), ("side_top", 1, 40)])
def test_expert_scores(mode, seed, at_least):
    cell = PickingCell()
    summary = run_episode(cell, "expert", seed, mode)
    cell.close()
    assert summary["attempts"] == 42 or summary["parcels_left"] == 0
    assert summary["picked"] >= at_least, summary["outcomes"]
    assert sum(summary["outcomes"].values()) == summary["attempts"]  # exactly one outcome each


def test_random_policy_scores_far_below_expert_on_the_same_scene():
    """Random pixels pick some parcels (the policy acts) but under half of what the expert
    picks on the same scene (random's mean over 10 unseen scenes: 10.8 of 42, expert's 41.9)."""
    cell = PickingCell(obs_size_px=64)
    random, expert = (run_episode(cell, policy, 0, "side") for policy in ("random", "expert"))
    cell.close()
    assert 1 <= random["picked"] <= expert["picked"] / 2, (random["picked"], expert["picked"])
