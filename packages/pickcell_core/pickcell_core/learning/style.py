"""URSfO's style term of the shaped reward, on numpy arrays or torch tensors alike
(the reward node computes it without torch)."""

from __future__ import annotations


def style_reward(scores):
    """max(0, 1 - (D - 1)^2 / 4): 1 at D = +1 (expert-like), 0 at D <= -1."""
    return (1.0 - 0.25 * (scores - 1.0) ** 2).clip(min=0.0)
