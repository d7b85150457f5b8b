"""The cell's episode: bad input, determinism, bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from pickcell_core.episode import run_episode
from pickcell_core.sim.cell import PickingCell


@pytest.mark.parametrize(
    ("pixel", "message"),
    [
        ((160, 3), "row = 160 is outside the image"),
        ((3, -1), "col = -1 is outside the image"),
        ((float("nan"), 3), "row is NaN"),
        ((3.5, 3), "row must be an integer"),
        (("a", 3), "row must be an integer"),
        ((1, 2, 3), "must be a pair"),
        (np.zeros((2, 2), int), "shape (2,)"),
        (None, "must be a pair"),
        ((True, 3), "row must be an integer"),
    ],
)
def test_bad_pick_raises_and_changes_nothing(cell, pixel, message):
    steps, frame = cell.world.sim_steps, cell.frame.rgb.copy()
    poses = {b: p[0].copy() for b, p in cell.parcel_poses().items()}
    with pytest.raises(ValueError, match=r"\[0, 159\]") as err:
        cell.pick(pixel)
    assert message in str(err.value)
    assert cell.world.sim_steps == steps and not cell.episode.attempts
    assert np.array_equal(cell.frame.rgb, frame)
    assert all(np.array_equal(cell.world.parcel_pose(b)[0], p) for b, p in poses.items())


def test_unknown_mode_and_bad_seed_are_refused(cell):
    with pytest.raises(ValueError, match=r"mode must be one of .*'side_top'.*got 'top'"):
        cell.reset(0, "top")
    with pytest.raises(ValueError, match="seed must be a non-negative integer, got -1"):
        cell.reset(-1, "side")


def test_pick_before_reset_is_an_error():
    c = PickingCell(obs_size_px=32)
    with pytest.raises(RuntimeError, match="call reset"):
        c.pick((0, 0))
    c.close()


def test_same_seed_same_first_frame_and_outcomes():
    summaries, frames = [], []
    for _ in range(2):
        c = PickingCell()
        first = []
        summaries.append(run_episode(c, "expert", 7, "side", on_frame=lambda f, first=first: first.append(f) if not first else None))
        frames.append(first[0])
        c.close()
    assert np.array_equal(frames[0].rgb, frames[1].rgb) and np.array_equal(frames[0].depth_m, frames[1].depth_m)
    a, b = summaries
    assert [x["outcome"] for x in a["per_attempt"]] == [x["outcome"] for x in b["per_attempt"]]
    assert [x["pixel"] for x in a["per_attempt"]] == [x["pixel"] for x in b["per_attempt"]]
    assert a["sim_steps"] == b["sim_steps"] and a["return"] == b["return"]


def test_different_seeds_give_different_walls():
    c = PickingCell(obs_size_px=64)
    a = c.reset(1, "side").rgb.copy()
    b = c.reset(2, "side").rgb.copy()
    c.close()
    assert not np.array_equal(a, b)


def test_out_of_workspace_pixel_is_refused_before_any_motion(cell):
    cell.reset(0, "side", failure="keep")  # under discard the miss takes a parcel away (test_task.py)
    steps, joints = cell.world.sim_steps, cell.world.joint_positions()
    attempt = cell.pick((0, 0))  # background: the sky, 6 m away
    assert attempt.result.outcome.value == "out_of_workspace" and attempt.result.sim_steps == 0
    assert cell.world.sim_steps == steps and np.array_equal(cell.world.joint_positions(), joints)
    assert len(cell.episode.attempts) == 1  # it counts as an attempt


def test_unknown_mode_leaves_the_episode_untouched(cell):
    steps, frame = cell.world.sim_steps, cell.frame.rgb.copy()
    with pytest.raises(ValueError):
        cell.reset(0, "top")
    assert cell.world.sim_steps == steps and np.array_equal(cell.frame.rgb, frame) and cell.episode.mode == "side"


def test_nan_is_named_whichever_coordinate_it_is(cell):
    with pytest.raises(ValueError, match="col is NaN"):
        cell.pick(np.array([1.0, np.nan]))
