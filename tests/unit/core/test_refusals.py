"""What the trainer refuses of a cell's messages, before anything reaches the learner (no ROS)."""

from __future__ import annotations

import math

import pytest

from pickcell_core.learning.transitions import CellTransitions, PickRecord, record_refusal
from pickcell_core.refusals import Refusals
from pickcell_core.sim import constants as C
from pickcell_core.task import accuracy_error_problem, task_reward

SIZE_PX = 64


def _result(step: int, parcels_left: int, outcome: str = "success", episode: int = 1, **changes) -> PickRecord:
    """A result as a genuine executor sends it: f of its outcome and accuracy error."""
    fields = {
        "episode": episode,
        "step": step,
        "frame": (100 + step, 0),
        "pixel": (10, 20),
        "reward": task_reward(outcome == "success", 0.01),
        "outcome": outcome,
        "parcels_left": parcels_left,
        "accuracy_error_m": 0.01 if outcome == "success" else math.nan,
    }
    return PickRecord(**(fields | changes))


def test_a_genuine_episode_passes_every_check():
    cell = CellTransitions()
    cell.start(1)
    left = C.N_PARCELS
    for step in range(C.ATTEMPTS_PER_EPISODE):
        outcome = "success" if step % 3 else "no_contact"
        left -= 1  # discard: every attempt takes a parcel away
        record = _result(step, left, outcome)
        assert cell.refusal(record, SIZE_PX) is None, step
        cell.add_result(record)
    assert left == 0 and 1 in cell.closed
    assert cell.end_refusal(C.ATTEMPTS_PER_EPISODE) is None


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"pixel": (65535, 3)}, "row/col"),
        ({"pixel": (3, SIZE_PX)}, "row/col"),
        ({"reward": math.nan}, "task_reward"),
        ({"reward": math.inf}, "task_reward"),
        ({"reward": 1.0}, "task_reward"),  # not 1 - 2 * 0.01
        ({"outcome": "code 77"}, "outcome"),
        ({"step": 65535}, "step"),
        ({"parcels_left": 65535}, "parcels_left"),
        ({"frame": (5, 10**9)}, "frame_stamp"),
    ],
)
def test_a_bad_field_is_refused_and_named(changes, field):
    refusal = record_refusal(_result(**({"step": 0, "parcels_left": 41} | changes)), SIZE_PX)
    assert refusal is not None and refusal.field == field, refusal


@pytest.mark.parametrize("error_m", [-0.01, 0.51, 100.0, math.nan])
def test_a_success_with_an_accuracy_error_no_grip_has_is_refused(error_m):
    """Even with f = 1 - 2 * error sent consistently (a forged error of 100 m would be f = -199)."""
    record = _result(0, 41, accuracy_error_m=error_m, reward=task_reward(True, error_m))
    assert record_refusal(record, SIZE_PX).field == "accuracy_error_m"


@pytest.mark.parametrize("error_m", [0.0, 0.2577, 0.45])
def test_a_success_gripped_far_from_the_face_centre_passes(error_m):
    """0.2577 m: a real grip near a tilted parcel's rim (a run's reward server refused it
    when the bound was a parcel's edge, 0.25 m)."""
    assert record_refusal(_result(0, 41, accuracy_error_m=error_m, reward=task_reward(True, error_m)), SIZE_PX) is None
    assert accuracy_error_problem(True, error_m) == ""


def test_a_failure_that_claims_a_reward_is_refused():
    assert record_refusal(_result(0, 41, "no_contact", reward=0.5), SIZE_PX).field == "task_reward"


def test_results_its_episode_cannot_have_are_refused():
    cell = CellTransitions(removed_per_attempt=1)  # the failure rule discard: every attempt takes a parcel away
    cell.start(1)
    cell.add_result(_result(0, 41))
    cell.add_result(_result(1, 40))
    assert cell.refusal(_result(1, 40), SIZE_PX).field == "step"  # again
    assert cell.refusal(_result(0, 41), SIZE_PX).field == "step"  # back in time
    assert cell.refusal(_result(2, 41), SIZE_PX).field == "parcels_left"  # parcels came back
    assert cell.refusal(_result(2, 40), SIZE_PX).field == "parcels_left"  # an attempt that took none away
    assert cell.refusal(_result(5, 37), SIZE_PX).field == "parcels_left"  # four attempts (three results lost), three parcels
    assert cell.refusal(_result(5, 36), SIZE_PX) is None  # three results lost between
    assert cell.refusal(_result(2, 38), SIZE_PX) is None  # two parcels at once: the conveyor took one that fell onto it
    assert cell.refusal(_result(2, 0), SIZE_PX) is None  # the wall came down (a forged end is refused by its sender: the trainer)
    assert cell.end_refusal(0).field == "attempts"  # an end that cuts the episode
    assert cell.end_refusal(1).field == "attempts"  # fewer attempts than its results show
    assert cell.end_refusal(65535).field == "attempts"
    assert cell.end_refusal(2) is None


def test_under_keep_a_miss_leaves_the_parcels():
    cell = CellTransitions()  # the failure rule keep
    cell.start(1)
    cell.add_result(_result(0, 42, "no_contact", reward=0.0))
    assert cell.refusal(_result(1, 42, "no_contact", reward=0.0), SIZE_PX) is None
    assert cell.refusal(_result(1, 43), SIZE_PX).field == "parcels_left"  # more than the full wall


def test_nothing_of_an_episode_is_taken_after_its_last_result():
    cell = CellTransitions()
    cell.start(1)
    cell.add_result(_result(0, 0))  # the wall's last parcel
    assert cell.refusal(_result(1, 0), SIZE_PX).field == "episode"


def test_refusals_are_counted_every_time_and_logged_once_per_period():
    refusals = Refusals(period_s=5.0)
    logged = [refusals.note("/rogue", "pick_result row/col", t) for t in (0.0, 1.0, 4.9, 5.0, 6.0)]
    assert logged == [True, False, False, True, False]
    assert refusals.note("/rogue", "pick_result step", 6.0)  # another field: its own line
    assert refusals.total() == 6
    assert refusals.summary() == {"/rogue: pick_result row/col": 5, "/rogue: pick_result step": 1}
