"""frames_kept: the newest few frames of a stamped stream, by stamp or by arrival (no ROS)."""

from __future__ import annotations

from pickcell_core.frames_kept import keep_newest


def test_the_oldest_stamps_go_first_whatever_order_they_came_in():
    frames = {(5, 0): "e", (1, 0): "a", (3, 0): "c", (2, 999_999_999): "b", (3, 1): "d"}
    keep_newest(frames, 3)
    assert list(frames) == [(5, 0), (3, 0), (3, 1)]  # (1, 0) and (2, 999999999) were the oldest
    keep_newest(frames, 3)
    assert len(frames) == 3  # at the limit: nothing goes


def test_by_arrival_the_first_to_come_go_first_even_with_newer_stamps():
    frames = {(9, 0): "stray", (4, 0): "x", (5, 0): "y"}
    keep_newest(frames, 2, by_arrival=True)
    assert frames == {(4, 0): "x", (5, 0): "y"}


def test_none_kept_empties_and_fewer_than_kept_stay():
    few = {(1, 0): 1}
    keep_newest(few, 4)
    assert few == {(1, 0): 1}
    none = {(1, 0): 1, (2, 0): 2}
    keep_newest(none, 0)
    assert none == {}
