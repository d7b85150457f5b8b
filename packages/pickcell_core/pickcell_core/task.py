"""The picking task itself, in one place: the task reward f, the pick modes, what a failed
attempt does to the wall (the failure rule) and how an episode ends.

The cell, the Gymnasium environment, the reward node and URSfO all take these from here.

Failure rules:

- ``discard`` (the paper's public simulator, ``task.py``; its text is silent): a failed
  attempt of any kind (a pixel off the workspace, no suction contact, an unreachable
  point, a dropped parcel, a stuck arm) removes the last-generated parcel still in the
  world. Every attempt so takes one parcel away, the image changes after every attempt,
  a miss costs the reward of that parcel for good, and the episode ends when the wall is
  empty (at most 42 attempts): a true terminal state.
- ``keep``: parcels stay where they are after a miss; the episode is cut after 42
  attempts, a time limit the image does not show (truncated, not terminal).
"""

from __future__ import annotations

import math

from pickcell_core.sim import constants as C

FAILURE_RULES = ("discard", "keep")
DEFAULT_FAILURE = "discard"


# The largest accuracy error a successful pick can have: where f reaches 0. The cup touches
# the parcel somewhere on its 0.13 m x 0.06 m cylinder (at most 0.14 m from the tip) and
# every point of a parcel's surface lies within e * sqrt(3/2) = 0.31 m of a face centre:
# a real grip's error stays under 0.45 m. (A parcel's edge, 0.25 m, is not a bound: a
# tilted parcel gripped near its rim gives more.)
MAX_ACCURACY_ERROR_M = 1.0 / C.ACCURACY_WEIGHT


def accuracy_error_problem(success: bool, accuracy_error_m: float) -> str:
    """Why a pick result's accuracy error cannot be a real one ('' if it can): a success's
    lies in [0, MAX_ACCURACY_ERROR_M] (so f in [0, 1]); another outcome's is not read."""
    if success and not (math.isfinite(accuracy_error_m) and 0.0 <= accuracy_error_m <= MAX_ACCURACY_ERROR_M):
        return f"accuracy error {accuracy_error_m} m of a successful pick is not in [0, {MAX_ACCURACY_ERROR_M}]"
    return ""


def task_reward(success: bool, accuracy_error_m: float) -> float:
    """f(s, a) = 1 - w * accuracy_error on success, else 0 (w = 2)."""
    if not success or not math.isfinite(accuracy_error_m):
        return 0.0
    return 1.0 - C.ACCURACY_WEIGHT * accuracy_error_m


def validate_mode(mode: object) -> str:
    """The mode, or ValueError naming the bad value and the valid ones."""
    if mode not in C.MODES:
        raise ValueError(f"mode must be one of {C.MODES}, got {repr(mode)[:100]}")
    return str(mode)


def validate_failure(rule: object) -> str:
    """The failure rule, or ValueError naming the bad value and the valid ones."""
    if rule not in FAILURE_RULES:
        raise ValueError(f"failure rule must be one of {FAILURE_RULES}, got {rule!r}")
    return str(rule)


def parcel_to_discard(parcels: list[int]) -> int | None:
    """The parcel a failed attempt removes under ``discard``: the last-generated one still in
    the world (body ids grow in the order the wall was spawned, bottom row first), or None."""
    return max(parcels) if parcels else None


def episode_end(attempts: int, parcels_left: int) -> tuple[bool, bool]:
    """(terminated, truncated) after ``attempts`` attempts with ``parcels_left`` parcels in the
    world: terminated when the wall is empty (nothing left to pick: no value beyond), truncated
    when the attempt budget is spent with parcels left (a time limit: bootstrapping goes on)."""
    terminated = parcels_left == 0
    return terminated, not terminated and attempts >= C.ATTEMPTS_PER_EPISODE


def may_be_last_attempt(attempts: int, parcels_left: int) -> bool:
    """True if the next attempt can end the episode: the attempt budget's last one, or one on
    the wall's last parcel (a success takes it; under ``discard`` a miss does too)."""
    return attempts >= C.ATTEMPTS_PER_EPISODE - 1 or parcels_left <= 1
