"""learning.cell_start: which cells the trainer starts, starts over or waits for."""

from __future__ import annotations

import pytest

GID = b"P" * 16


def _cells(n: int):
    from pickcell_core.learning.cell_stream import CellStream

    return [CellStream(f"/cell_{c}") for c in range(n)]


def _pending(cell, n: int) -> None:
    from pickcell_core.learning.transitions import PickRecord

    cell.transitions.pending += [PickRecord(1, step, (step, 0), (0, 0), 0.0, "miss", 30) for step in range(n)]


def test_no_cell_starts_while_more_than_an_episodes_results_wait_for_the_learner():
    from pickcell_core.learning.cell_start import backlog_full
    from pickcell_core.sim import constants as C

    cells = _cells(2)
    _pending(cells[0], C.ATTEMPTS_PER_EPISODE - 1)
    _pending(cells[1], 1)
    assert not backlog_full(cells)  # exactly an episode's worth, of both together
    _pending(cells[1], 1)
    assert backlog_full(cells)


def test_idle_cells_that_can_start_start_and_stalled_ones_start_over_in_cell_order():
    from pickcell_core.learning.cell_start import START, START_OVER, start_up

    cells = _cells(5)
    cells[1].ask_reset(3, 0.0)  # resetting since 0 s: stalled at 31 s
    cells[2].ask_reset(4, 20.0)  # resetting, not stalled: left alone
    cells[3].gone = True
    asked = []

    def can_start(c: int) -> bool:
        asked.append(c)
        return c != 4

    assert start_up(cells, 31.0, 30.0, 4, False, can_start) == [(START, 0), (START_OVER, 1)]
    assert asked == [0, 4]  # asked only of the idle cells, not of the gone one


def test_nothing_starts_before_the_cells_asked_for_are_there_unless_an_episode_began():
    from pickcell_core.learning.cell_start import START, start_up

    cells = _cells(3)
    cells[2].gone = True  # two are there, three asked for
    assert start_up(cells, 0.0, 30.0, 3, False, lambda c: True) == []
    assert start_up(cells, 0.0, 30.0, 2, False, lambda c: True) == [(START, 0), (START, 1)]
    assert start_up(cells, 0.0, 30.0, 3, True, lambda c: True) == [(START, 0), (START, 1)]  # one went away later


def test_an_ended_episode_waits_for_its_results_before_its_cell_starts_again():
    from pickcell_core.learning.cell_start import START, start_up

    (cell,) = _cells(1)
    cell.ask_reset(3, 0.0)
    cell.on_started(1, 3, GID)
    cell.begin(1, GID[:12], 1.0)
    assert start_up([cell], 2.0, 30.0, 1, True, lambda c: True) == []  # it plays
    cell.end(2, 2.0)  # two attempts, no result in yet
    assert start_up([cell], 3.0, 30.0, 1, True, lambda c: True) == []
    assert start_up([cell], 63.0, 30.0, 1, True, lambda c: True) == [(START, 0)]  # the results were lost


@pytest.mark.parametrize("wait_s", [10.0, 600.0])
def test_the_wait_for_cells_gives_up_after_wait_s_first_for_all_then_for_one(wait_s: float):
    from pickcell_core.learning.cell_start import CellWait

    wait = CellWait(asked=2, wait_s=wait_s, now_s=100.0)
    assert wait.target() == 2
    assert not wait.gave_up(1, 100.0 + wait_s - 0.1)
    assert CellWait(2, wait_s, 100.0).gave_up(1, 100.0 + wait_s)  # a second fresh wait: wait_s up
    assert not wait.gave_up(2, 105.0)  # both counted: from now on one cell is enough
    assert wait.assembled and wait.target() == 1
    assert not wait.gave_up(1, 300.0 + wait_s)  # one counts: the wait starts again there
    assert not wait.gave_up(0, 300.0 + 2 * wait_s - 0.1)
    assert wait.gave_up(0, 300.0 + 2 * wait_s)
