"""URSfO's shaped reward and its style term, on numpy arrays or torch tensors alike (the
reward node computes them without torch)."""

from __future__ import annotations


def style_reward(scores):
    """max(0, 1 - (D - 1)^2 / 4): 1 at D = +1 (expert-like), 0 at D <= -1."""
    return (1.0 - 0.25 * (scores - 1.0) ** 2).clip(min=0.0)


def shaped_reward(task_reward, style, lambda1: float, lambda2: float):
    """r_tot = lambda1 * f + lambda2 * style."""
    return lambda1 * task_reward + lambda2 * style
