"""URSfO's shaped reward and its style term, on numpy arrays or torch tensors alike (the
reward node computes them without torch)."""

from __future__ import annotations

# Which transitions earn the style term: ``all`` (the paper's), or only those whose task
# reward is positive, ``success``. Under ``discard`` a failed pick takes a top parcel away,
# the change an expert's pick makes, and the discriminator rates failures at least as
# expert-like as successes (experiments/style_diagnostics.py): ``all`` then pays for misses.
STYLE_ON = ("all", "success")


def style_reward(scores):
    """max(0, 1 - (D - 1)^2 / 4): 1 at D = +1 (expert-like), 0 at D <= -1."""
    return (1.0 - 0.25 * (scores - 1.0) ** 2).clip(min=0.0)


def shaped_reward(task_reward, style, lambda1: float, lambda2: float, style_on: str = "all"):
    """r_tot = lambda1 * f + lambda2 * style (``success``: the style term only where f > 0)."""
    if style_on not in STYLE_ON:
        raise ValueError(f"style_on must be one of {STYLE_ON}, got {style_on!r}")
    if style_on == "success":
        style = style * (task_reward > 0)
    return lambda1 * task_reward + lambda2 * style
