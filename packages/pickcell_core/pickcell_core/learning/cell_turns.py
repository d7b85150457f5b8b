"""The order in which a run over several cells learns from their transitions: the cells in
turn, each its oldest transition whose s' has arrived, so that no cell waits behind another."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pickcell_core.learning.transitions import CellTransitions, Transition


class CellTurns:
    """Round-robin over the cells' transitions; counts those dropped for a lost frame."""

    def __init__(self) -> None:
        self.turn = 0  # the cell whose transition goes first next time
        self.dropped = 0  # transitions dropped so far, over every cell

    def next_transition(
        self, cells: Sequence[CellTransitions], on_lost: Callable[[int], None] | None = None
    ) -> tuple[int, Transition] | None:
        """(cell index, transition) of the next cell in turn with one ready; None if none has.
        A cell that dropped transitions meanwhile (a frame was lost) goes to ``on_lost``."""
        for _ in cells:
            c, self.turn = self.turn, (self.turn + 1) % len(cells)
            transitions = cells[c]
            dropped = transitions.dropped
            ready = transitions.ready(limit=1)
            if transitions.dropped > dropped:
                self.dropped += transitions.dropped - dropped
                if on_lost is not None:
                    on_lost(c)
            if ready:
                return c, ready[0]
        return None
