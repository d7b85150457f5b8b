"""learning.cell_stream: one cell's episodes as asked for and announced, with time passed in."""

from __future__ import annotations

from frames import flat_frame

EXECUTOR = b"P" * 12  # a participant (GUID prefix)
GID = EXECUTOR + b"\x00\x00\x01\x03"  # its episode publisher's GID


def _record(key: int, step: int, frame: int):
    from pickcell_core.learning.transitions import PickRecord
    from pickcell_core.sim import constants as C

    return PickRecord(key, step, (frame, 0), (step, step), 1.0, "success", C.N_PARCELS - step - 1)


def _playing(seed: int = 7, episode: int = 3, now_s: float = 11.0):
    """A stream whose reset to ``seed`` went out at 10 s and whose executor began it as ``episode``."""
    from pickcell_core.learning.cell_stream import CellStream

    cell = CellStream("/cell_0")
    cell.ask_reset(seed, 10.0)
    assert cell.on_started(episode, seed, GID)
    cell.begin(episode, EXECUTOR, now_s)
    return cell


def test_a_reset_then_the_executors_started_event_begin_an_episode_numbered_by_the_trainer():
    from pickcell_core.learning.cell_stream import CellStream

    cell = CellStream("/cell_0")
    assert cell.idle(0.0) and not cell.playing() and cell.key == 0
    cell.ask_reset(7, 10.0)
    assert cell.playing() and cell.resetting and (cell.seed, cell.key, cell.progress_s) == (7, 1, 10.0)
    assert cell.episode_key(3, 7) == 1 and cell.episode_key(3, 8) is None  # a result before the reset's answer counts
    assert cell.on_started(3, 7, GID)
    cell.begin(3, EXECUTOR, 11.5)
    assert not cell.resetting and cell.counted and cell.progress_s == 11.5 and cell.executor == EXECUTOR
    assert cell.keys == {(3, 7): 1} and cell.seeds == {1: 7} and cell.transitions.episode == 1
    assert cell.episode_key(3, 7) == 1 and cell.episode_key(4, 7) is None
    cell.ask_reset(8, 20.0)  # the next episode: the trainer's number 2, whatever the executor calls it
    assert cell.on_started(1, 8, b"Q" * 16)  # (a restarted executor counts from 1 again: a new publisher)
    cell.begin(1, b"Q" * 12, 21.0)
    assert cell.keys == {(3, 7): 1, (1, 8): 2} and cell.transitions.episode == 2


def test_only_a_started_event_of_the_seed_asked_for_newer_than_before_the_reset_begins_it():
    from pickcell_core.learning.cell_stream import CellStream

    cell = CellStream("/cell_0")
    assert not cell.on_started(5, 7, GID)  # no reset asked for: only noted
    assert cell.started == {GID: 5}
    cell.ask_reset(7, 10.0)
    assert cell.floor == {GID: 5}
    assert not cell.on_started(5, 7, GID)  # announced before the reset went out (latched)
    assert not cell.on_started(6, 8, GID)  # another seed
    assert cell.started == {GID: 6}
    assert cell.on_started(6, 7, GID)  # newer than the floor, of the seed asked for
    assert cell.on_started(1, 7, b"R" * 16)  # another publisher: its floor is 0


def test_an_end_event_counts_once_for_the_episode_being_played():
    cell = _playing()
    assert cell.ends(3, 7) and not cell.ends(3, 8) and not cell.ends(2, 7)
    cell.end(2, 20.0)
    assert cell.ended and (cell.ended_s, cell.attempts) == (20.0, 2) and not cell.playing()
    assert not cell.ends(3, 7)  # ended already


def test_an_ended_episode_is_idle_once_its_results_and_the_next_frame_came():
    cell = _playing()
    assert not cell.idle(12.0)  # it plays
    cell.transitions.add_frame((10, 0), flat_frame(10))
    cell.transitions.add_result(_record(1, 0, 10))
    cell.transitions.add_frame((11, 0), flat_frame(11))
    cell.transitions.add_result(_record(1, 1, 11))
    cell.end(2, 20.0)
    assert not cell.idle(20.0)  # the frame after the last result has not come
    cell.transitions.add_frame((12, 0), flat_frame(12))
    assert cell.idle(20.0)  # two results wait for the learner: within an episode's backlog


def test_an_ended_episode_whose_last_frame_or_results_never_come_is_idle_after_a_while():
    from pickcell_core.learning.cell_stream import LAST_FRAME_WAIT_S, RESULTS_LOST_S

    frame_lost = _playing()
    frame_lost.transitions.add_frame((10, 0), flat_frame(10))
    frame_lost.transitions.add_result(_record(1, 0, 10))
    frame_lost.end(1, 20.0)
    assert not frame_lost.idle(20.0 + LAST_FRAME_WAIT_S - 0.5) and frame_lost.idle(20.0 + LAST_FRAME_WAIT_S + 0.5)
    results_lost = _playing()  # its end says 2 attempts, one result came
    results_lost.transitions.add_frame((10, 0), flat_frame(10))
    results_lost.transitions.add_result(_record(1, 0, 10))
    results_lost.end(2, 20.0)
    assert not results_lost.idle(20.0 + LAST_FRAME_WAIT_S + 0.5)  # a result is missing, not only the frame
    assert not results_lost.idle(20.0 + RESULTS_LOST_S - 0.5) and results_lost.idle(20.0 + RESULTS_LOST_S + 0.5)


def test_a_playing_cell_stalls_after_the_timeout_without_progress():
    from pickcell_core.learning.cell_stream import CellStream

    cell = CellStream("/cell_0")
    assert not cell.stalled(1000.0, 30.0)  # not playing
    cell.ask_reset(7, 10.0)
    assert not cell.stalled(40.0, 30.0) and cell.stalled(40.5, 30.0)
    cell.on_started(3, 7, GID)
    cell.begin(3, EXECUTOR, 40.5)
    assert not cell.stalled(70.0, 30.0) and cell.stalled(71.0, 30.0)


def test_only_the_process_that_started_the_episode_may_speak_for_it():
    from pickcell_core.learning.cell_stream import CellStream

    fresh = CellStream("/cell_0")
    assert fresh.participant_refusal(EXECUTOR).field == "publisher"  # no STARTED yet names one
    cell = _playing()
    assert cell.participant_refusal(EXECUTOR) is None
    twin = cell.participant_refusal(b"T" * 12)
    assert twin.field == "publisher" and "episode 1" in twin.reason


def test_an_episode_given_up_on_is_forgotten_and_starts_over_or_leaves_its_seed():
    cell = _playing()
    cell.transitions.add_frame((10, 0), flat_frame(10))
    cell.transitions.add_result(_record(1, 0, 10))
    assert cell.give_up() == 1  # its one result not learned from
    assert cell.keys == {} and cell.seeds == {} and cell.executor is None and cell.episode_key(3, 7) is None
    cell.ask_reset(7, 50.0)  # started over
    assert cell.key == 2 and cell.give_up() is None  # lost while resetting: nothing was dropped
    assert cell.leave() == 7 and not cell.resetting and not cell.playing()


def test_a_dropped_cell_hands_back_the_seed_of_the_episode_it_played():
    from pickcell_core.learning.cell_stream import CellStream

    idle = CellStream("/h/cell_1")
    assert idle.drop() is None and idle.gone
    resetting = CellStream("/h/cell_1")
    resetting.ask_reset(9, 0.0)
    assert resetting.drop() == 9 and resetting.gone and not resetting.resetting and not resetting.playing()
    played = _playing(seed=4)
    played.end(1, 20.0)
    assert played.drop() is None  # its episode ended: nothing to hand back
