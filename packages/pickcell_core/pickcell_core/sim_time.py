"""The simulated clock of a cell, as its executor counts it from the world's physics steps.

Time is physics steps of ``C.TIME_STEP_S``: those of the episodes before this one, this
episode's so far, plus one step for each reset and attempt (a change that takes no physics
step, such as a discarded parcel, must not share a stamp with the frame before it). It only
runs forward. Pure Python: the executor passes in the world's step count.
"""

from __future__ import annotations

from dataclasses import dataclass

from pickcell_core.sim import constants as C


@dataclass
class SimClock:
    """Counts the steps of the episodes before this one and the changes (resets, attempts)."""

    steps_before: int = 0  # physics steps of the episodes before this one
    changes: int = 0  # resets and attempts: one clock step each

    def reset(self, episode_steps: int) -> None:
        """A new episode: the one before took ``episode_steps`` physics steps; the reset is a change."""
        self.steps_before += episode_steps
        self.changes += 1

    def change(self) -> None:
        """An attempt: one clock step of its own, before its physics steps."""
        self.changes += 1

    def time_ns(self, episode_steps: int) -> int:
        """The clock, in nanoseconds, with ``episode_steps`` physics steps of this episode done."""
        steps = self.steps_before + episode_steps + self.changes
        return round(steps * C.TIME_STEP_S * 1e9)


def steps_between_states(state_rate_hz: float) -> int:
    """Physics steps between two sends of the arm's state at ``state_rate_hz`` of simulated
    time (0: at each waypoint only, but the clock still goes out once a simulated second)."""
    rate_hz = state_rate_hz if state_rate_hz > 0 else 1.0
    return max(1, round(1.0 / (rate_hz * C.TIME_STEP_S)))
