"""The task's rules (pickcell_core.task) on a real PyBullet cell: the failure rules discard and
keep, termination vs truncation, and the environment's flags."""

from __future__ import annotations

import numpy as np
import pytest

from pickcell_core.env import PickingEnv
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell
from pickcell_core.task import episode_end, may_be_last_attempt, parcel_to_discard, task_reward, validate_failure

MISS = (0, 0)  # the top-left pixel is the sky, 6 m away: out of the workspace


@pytest.fixture
def small_cell():
    c = PickingCell(obs_size_px=64)
    yield c
    c.close()


def test_rules_by_hand():
    assert task_reward(True, 0.05) == pytest.approx(0.9) and task_reward(False, 0.01) == 0.0
    assert task_reward(True, float("nan")) == 0.0
    assert episode_end(12, 0) == (True, False)  # the wall is empty: terminal
    assert episode_end(42, 5) == (False, True)  # the attempt budget: a time limit
    assert episode_end(41, 5) == (False, False)
    assert parcel_to_discard([7, 31, 12]) == 31 and parcel_to_discard([]) is None
    assert may_be_last_attempt(41, 20) and may_be_last_attempt(3, 1) and not may_be_last_attempt(3, 2)
    with pytest.raises(ValueError, match=r"failure rule must be one of \('discard', 'keep'\), got 'drop'"):
        validate_failure("drop")


def test_discard_takes_the_last_generated_parcel_and_the_image_changes(small_cell):
    first = small_cell.reset(0, "side", failure="discard").rgb.copy()
    parcels = list(small_cell.world.parcels)
    top_right = max(parcels, key=lambda b: (round(small_cell.world.parcel_pose(b)[0][2], 2), -small_cell.world.parcel_pose(b)[0][1]))
    attempt = small_cell.pick(MISS)
    assert attempt.result.outcome.value == "out_of_workspace" and attempt.reward == 0.0
    assert attempt.discarded_id == parcels[-1] == top_right  # spawned last: the top row's last column
    assert top_right not in small_cell.world.parcels and len(small_cell.world.parcels) == 41
    assert not np.array_equal(small_cell.frame.rgb, first)  # s' differs from s after a miss
    assert small_cell.world.at_rest and not small_cell.done


def test_a_policy_that_always_misses_empties_the_wall_in_42_attempts_under_discard():
    env = PickingEnv(obs_size=64, failure="discard")
    try:
        obs, _ = env.reset(seed=3)
        flags, changed = [], 0
        while not (flags and any(flags[-1])):
            nxt, _reward, terminated, truncated, info = env.step(np.array(MISS))
            changed += not np.array_equal(nxt["rgb"], obs["rgb"])
            flags.append((terminated, truncated))
            obs = nxt
        assert len(flags) == C.N_PARCELS and info["parcels_left"] == 0 and info["picked"] == 0
        assert flags[-1] == (True, False) and not any(any(f) for f in flags[:-1])
        assert changed == C.N_PARCELS  # every miss changed the image
    finally:
        env.close()


def test_keep_leaves_the_wall_and_truncates_after_42_attempts():
    env = PickingEnv(obs_size=64, failure="keep")
    try:
        obs, _ = env.reset(seed=3)
        for _ in range(C.ATTEMPTS_PER_EPISODE):
            nxt, _reward, terminated, truncated, info = env.step(np.array(MISS))
            assert np.array_equal(nxt["rgb"], obs["rgb"])  # a self-loop: nothing changed
        assert (terminated, truncated) == (False, True) and info["parcels_left"] == C.N_PARCELS
        with pytest.raises(ValueError, match="the episode is over"):
            env.step(np.array(MISS))
    finally:
        env.close()


def test_expert_clears_the_wall_under_discard_and_terminates(small_cell):
    from pickcell_core.episode import run_episode

    summary = run_episode(small_cell, "expert", 0, "side", failure="discard")
    assert summary["failure"] == "discard" and summary["parcels_left"] == 0 and small_cell.terminated
    assert summary["picked"] + summary["discarded"] == C.N_PARCELS and summary["picked"] >= 40
