"""Which frame an actor of the cell acts on next, from the parts of frames it has received.

A frame is the set of parts (images, parcel poses) that carry one stamp; it is complete once
it has every part the actor takes. The newest ``kept`` stamps are kept (``frames_kept``), so
that a stray part with a newer stamp does not hide the real frame. A frame that came while
no episode ran (the last one of an episode) is never acted on, in the next episode either;
nor is one a goal was sent for. Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pickcell_core.frames_kept import Stamp, keep_newest

FRAMES_KEPT = 4  # the newest stamps whose parts are kept


@dataclass
class ActorFrames:
    """The parts received of the newest ``kept`` frames, and which of them were acted on."""

    parts: set[str] = field(default_factory=set)  # what a complete frame has
    kept: int = FRAMES_KEPT
    frames: dict[Stamp, dict] = field(default_factory=dict)  # stamp -> parts received so far
    between: set[Stamp] = field(default_factory=set)  # stamps of frames that came while no episode ran
    tried: set[Stamp] = field(default_factory=set)  # stamps of frames a goal was sent for

    def add(self, stamp: Stamp, part: str, value: object, running: bool) -> None:
        """``part`` of the frame of ``stamp``, received while an episode runs (``running``) or not."""
        self.frames.setdefault(stamp, {})[part] = value
        if not running:
            self.between.add(stamp)
        keep_newest(self.frames, self.kept)
        self.between &= self.frames.keys()
        self.tried &= self.frames.keys()

    def actable(self) -> Stamp | None:
        """The newest complete frame not acted on yet and not from between episodes, if any."""
        done = self.between | self.tried
        ready = [k for k, parts in self.frames.items() if self.parts <= parts.keys() and k not in done]
        return max(ready, default=None)

    def acted_on(self, stamp: Stamp) -> None:
        """A goal was sent for the frame of ``stamp``: it is not acted on again."""
        self.tried.add(stamp)

    def forget(self) -> None:
        """Drop every frame received (the camera changed: their size is not the new one's)."""
        self.frames.clear()
