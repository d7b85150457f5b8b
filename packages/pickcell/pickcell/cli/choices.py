"""The choices of the command line's options."""

from __future__ import annotations

import enum

from pickcell.cell_nodes import IMAGE_TRANSPORTS
from pickcell.weights import TRANSPORTS
from pickcell_core.data.playback import PACES
from pickcell_core.learning.bco import INVERSE_FROM
from pickcell_core.learning.mask import MASKS
from pickcell_core.learning.presets import CRITICS, EXPLORATIONS, LOSSES, PRESETS
from pickcell_core.learning.schedules import LAMBDA2_SCHEDULES
from pickcell_core.learning.style import STYLE_ON
from pickcell_core.task import FAILURE_RULES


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


def _choices(name: str, values: tuple[str, ...], doc: str) -> type[enum.StrEnum]:
    """A StrEnum of the core's own tuple of valid values (one place says what is valid)."""
    choices = enum.StrEnum(name, {v: v for v in values})
    choices.__doc__ = doc
    return choices


Failure = _choices("Failure", FAILURE_RULES, "What a failed attempt does to the wall (pickcell_core.task).")
Preset = _choices("Preset", tuple(PRESETS), "Named learner configurations (pickcell_core.learning.presets).")
Critic = _choices("Critic", CRITICS, "Q-learning critics.")
Exploration = _choices("Exploration", EXPLORATIONS, "How a training pick is chosen from the Q map.")
Loss = _choices("Loss", LOSSES, "TD loss.")
Mask = _choices("Mask", MASKS, "Which pixels a learner may pick: every one, or those whose depth lies in the workspace.")
Lambda2Schedule = _choices("Lambda2Schedule", LAMBDA2_SCHEDULES, "How URSfO's lambda2 changes over the run.")
StyleOn = _choices("StyleOn", STYLE_ON, "The transitions that earn URSfO's style term.")
InverseFrom = _choices("InverseFrom", INVERSE_FROM, "The cell's own transitions BCO's inverse model learns from.")
WeightsTransport = _choices("WeightsTransport", TRANSPORTS, "How the trainer sends weights to the policy nodes (pickcell.weights).")
ImageTransport = _choices("ImageTransport", IMAGE_TRANSPORTS, "How colour frames reach the trainer: raw, or PNG (lossless).")
Pace = _choices("Pace", PACES, "How a bag is played: at its recorded gaps, or as fast as its consumer answers.")
