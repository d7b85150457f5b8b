"""Linear schedules: the style weight lambda2(t) of URSfO and the exploration epsilon(t)."""

from __future__ import annotations

LAMBDA2_SCHEDULES = ("v1", "v2", "none")


def linear(step: int, start: float, end: float, horizon_steps: int) -> float:
    """``start`` at step 0 to ``end`` at ``horizon_steps``, constant after."""
    if horizon_steps <= 0:
        return end
    frac = min(max(step, 0) / horizon_steps, 1.0)
    return start + frac * (end - start)


def lambda2(step: int, schedule: str, horizon_steps: int, peak: float = 2.0) -> float:
    """URSfO's style weight: v1 rises 0 -> peak, v2 falls peak -> 0, linearly over the horizon."""
    if schedule == "v1":
        return linear(step, 0.0, peak, horizon_steps)
    if schedule == "v2":
        return linear(step, peak, 0.0, horizon_steps)
    if schedule == "none":
        return 0.0
    raise ValueError(f"lambda2 schedule must be one of {LAMBDA2_SCHEDULES}, got {schedule!r}")
