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
