"""learning.transitions: results paired with their frames, in order, per episode."""

from __future__ import annotations

from frames import flat_frame


def _record(episode: int, step: int, frame: int, parcels_left: int = 30, outcome: str = "success"):
    from pickcell_core.learning.transitions import PickRecord

    return PickRecord(episode, step, (frame, 0), (step, step), 1.0 if outcome == "success" else 0.0, outcome, parcels_left)


def test_transitions_pair_each_result_with_its_frame_and_the_next_one_in_order():
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=4)
    cell.add_result(_record(1, 0, 10))  # before the reset's answer: kept for episode 1
    cell.start(1)
    cell.add_frame((10, 0), flat_frame(10))
    assert cell.ready() == [] and cell.waiting_for_frame()  # s' not in yet
    cell.add_frame((11, 0), flat_frame(11))
    cell.add_result(_record(1, 1, 11))
    cell.add_result(_record(0, 5, 11))  # an older episode, never started here: dropped
    assert cell.waiting_for_frame() and not cell.complete(2)  # the episode's last result waits for its s'
    first, *rest = cell.ready()
    assert first.first and first.obs[0, 0, 0] == 10 and first.next_obs[0, 0, 0] == 11 and not rest
    for frame in (12, 13, 14):  # frame 10 falls out of the kept four
        cell.add_frame((frame, 0), flat_frame(frame))
    cell.add_result(_record(1, 2, 12, parcels_left=0))  # the wall is empty: terminal
    second, third = cell.ready()
    assert not second.first and second.obs[0, 0, 0] == 11 and second.next_obs[0, 0, 0] == 12
    assert third.terminated and not third.truncated and third.last and third.next_obs[0, 0, 0] == 13
    assert cell.complete(3)
    cell.add_result(_record(1, 3, 14))  # episode 1 again: the next episode may start before the learner is through
    assert not cell.complete(4) and not cell.complete(4, backlog=100)  # s' of its last result is not in: no backlog allows it
    assert cell.waiting_for_frame() and not cell.complete(5)  # (and an end that says 5 attempts waits for a fifth result)
    cell.add_frame((14, 5), flat_frame(14))
    assert cell.complete(4) and not cell.complete(4, backlog=0)  # one result still waits for the learner
    cell.start(2)
    (late,) = cell.ready()  # still learned from, after the reset, before episode 2's
    assert late.record.episode == 1 and not late.first
    cell.add_result(_record(2, 41, 13, parcels_left=5))  # the attempt budget with parcels left: truncated
    cell.add_result(_record(2, 0, 10))  # its frame is no longer kept: dropped, counted
    (cut,) = cell.ready()
    assert cut.first and cut.truncated and not cut.terminated and cut.next_obs[0, 0, 0] == 14
    assert cell.dropped == 1 and not cell.pending


def test_transitions_of_an_episode_wait_for_its_start_even_with_both_frames_in():
    """The cell can answer its first pick before the learner reads the reset's answer."""
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=8)
    cell.start(1)
    for frame in (10, 11, 12):
        cell.add_frame((frame, 0), flat_frame(frame))
    cell.add_result(_record(1, 0, 10, parcels_left=0))  # episode 1 ends
    assert [t.record.episode for t in cell.ready()] == [1]
    cell.add_result(_record(2, 0, 11))  # episode 2's first result, its reset's answer still on its way
    assert cell.ready() == [] and len(cell.pending) == 1 and cell.dropped == 0
    cell.start(2)
    (first,) = cell.ready()
    assert first.first and first.record.episode == 2 and first.obs[0, 0, 0] == 11 and first.next_obs[0, 0, 0] == 12
    assert cell.complete(1) and cell.dropped == 0


def test_a_given_up_episode_leaves_its_results_out_and_the_one_started_over_begins_a_new_stream():
    """The trainer gives an episode up when its cell's executor died: what of it the learner has
    not had is dropped; the episode started again (a new number) is its own replay stream."""
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=8)
    cell.start(1)
    for frame in (10, 11, 12):
        cell.add_frame((frame, 0), flat_frame(frame))
    cell.add_result(_record(1, 0, 10))
    cell.add_result(_record(1, 1, 11))
    (learned,) = cell.ready(limit=1)
    assert learned.first and len(cell.pending) == 1
    assert cell.drop(1) == 1 and cell.episode is None and not cell.pending and cell.dropped == 1
    cell.start(2)
    cell.add_result(_record(2, 0, 12))
    cell.add_frame((13, 0), flat_frame(13))
    (again,) = cell.ready()
    assert again.first and again.record.episode == 2 and again.obs[0, 0, 0] == 12
    assert cell.drop(7) == 0 and cell.episode == 2  # an episode it does not have: nothing changes
