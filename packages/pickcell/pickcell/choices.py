"""The choices of the command line's options."""

from __future__ import annotations

import enum


class Policy(enum.StrEnum):
    """Pick policies that run without a checkpoint."""

    expert = "expert"
    random = "random"


class Mode(enum.StrEnum):
    """Pick modes of the paper."""

    side = "side"
    side_top = "side_top"


class RenderPath(enum.StrEnum):
    """Camera render paths (they agree; fast renders only the crop)."""

    fast = "fast"
    full = "full"


class Actor(enum.StrEnum):
    """Actors of the node graph: the scripted expert, or the learned Q-map policy."""

    expert = "expert"
    learned = "learned"

    @property
    def node(self) -> str:
        """The executable of this actor."""
        return {"expert": "expert", "learned": "policy"}[self.value]


class Failure(enum.StrEnum):
    """What a failed attempt does to the wall (pickcell_core.task)."""

    discard = "discard"
    keep = "keep"


class Preset(enum.StrEnum):
    """Named learner configurations (pickcell_core.learning.presets)."""

    paper = "paper"
    cpu = "cpu"


class Critic(enum.StrEnum):
    """Q-learning critics."""

    clipped_double_q = "clipped_double_q"
    double_dqn = "double_dqn"


class Exploration(enum.StrEnum):
    """How a training pick is chosen from the Q map."""

    boltzmann = "boltzmann"
    epsilon = "epsilon"


class Loss(enum.StrEnum):
    """TD loss."""

    mse = "mse"
    huber = "huber"
