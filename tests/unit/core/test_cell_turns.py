"""learning.cell_turns: the cells' transitions learned from in turn."""

from __future__ import annotations

from frames import flat_frame


def _cell(steps: int, lost_frame: bool = False):
    """A cell's transitions with ``steps`` ready (frames 10, 11, ...), the first one's frame lost if asked."""
    from pickcell_core.learning.transitions import CellTransitions, PickRecord

    cell = CellTransitions()
    cell.start(1)
    for step in range(steps + 1):
        cell.add_frame((10 + step, 0), flat_frame(10 + step))
    for step in range(steps):
        frame = 5 if lost_frame and step == 0 else 10 + step
        cell.add_result(PickRecord(1, step, (frame, 0), (step, 0), 0.0, "miss", 30))
    return cell


def test_the_cells_take_turns_each_with_its_oldest_ready_transition():
    from pickcell_core.learning.cell_turns import CellTurns

    turns, cells = CellTurns(), [_cell(2), _cell(0), _cell(1)]
    order = []
    while (step := turns.next_transition(cells)) is not None:
        order.append((step[0], step[1].record.step))
    assert order == [(0, 0), (2, 0), (0, 1)]  # cell 1 has none: skipped
    assert turns.next_transition([]) is None


def test_the_turn_goes_on_from_the_cell_after_the_last_one_served():
    from pickcell_core.learning.cell_turns import CellTurns

    turns, cells = CellTurns(), [_cell(3), _cell(3)]
    assert turns.next_transition(cells)[0] == 0
    cells.append(_cell(1))  # a cell joins
    assert [turns.next_transition(cells)[0] for _ in range(4)] == [1, 2, 0, 1]


def test_a_lost_frame_is_counted_and_named_and_the_next_transition_still_comes():
    from pickcell_core.learning.cell_turns import CellTurns

    turns, lost = CellTurns(), []
    cells = [_cell(0), _cell(2, lost_frame=True)]
    c, t = turns.next_transition(cells, lost.append)
    assert (c, t.record.step) == (1, 1) and lost == [1] and turns.dropped == 1
