"""When the cells of a run over the node graph start episodes: the trainer's start-up
decision as pure functions of the cells' states (time passed in), and the rule of its wait
for the cells asked for."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pickcell_core.learning.cell_stream import CellStream
from pickcell_core.sim import constants as C

START, START_OVER = "start", "start_over"  # what the trainer does to a cell (``start_up``)


def backlog_full(cells: Sequence[CellStream]) -> bool:
    """More than an episode's results, of all cells together, wait for the learner: no cell
    starts one (the weights the cells act with stay close to the learner's, and a slow learner
    is not buried in cells that run ahead of it)."""
    return sum(len(cell.transitions.pending) for cell in cells) > C.ATTEMPTS_PER_EPISODE


def start_up(
    cells: Sequence[CellStream], now_s: float, stall_timeout_s: float, asked: int, begun: bool, can_start: Callable[[int], bool]
) -> list[tuple[str, int]]:
    """(START or START_OVER, cell index) for each cell to act on now, in cell order: none until
    ``asked`` cells are there (not gone), unless an episode was ``begun`` already; a cell that
    stalled (``CellStream.stalled``) starts over; an idle one not resetting starts an episode
    if ``can_start(c)`` (asked of those only: its reset service answers, a policy listens)."""
    if not begun and sum(not cell.gone for cell in cells) < asked:
        return []  # waiting for the cells asked for
    actions = []
    for c, cell in enumerate(cells):
        if cell.gone:
            continue
        if cell.stalled(now_s, stall_timeout_s):
            actions.append((START_OVER, c))
        elif cell.idle(now_s) and not cell.resetting and can_start(c):
            actions.append((START, c))
    return actions


class CellWait:
    """The run's wait for cells: it gives up once it has waited ``wait_s`` for the ``asked``
    cells to count (before they all did once) or, later, for any one cell that counts."""

    def __init__(self, asked: int, wait_s: float, now_s: float) -> None:
        self.asked, self.wait_s = asked, wait_s
        self.since_s = now_s  # since when the run waits
        self.assembled = False  # every cell asked for counted once

    def target(self) -> int:
        """How many cells must count now."""
        return 1 if self.assembled else self.asked

    def gave_up(self, have: int, now_s: float) -> bool:
        """``have`` cells count now: True once the run has waited ``wait_s`` for ``target()``."""
        if have >= self.target():
            self.assembled, self.since_s = True, now_s
            return False
        return now_s - self.since_s >= self.wait_s
