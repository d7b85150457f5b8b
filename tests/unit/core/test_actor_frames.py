"""actor_frames: which frame an actor acts on next (no ROS)."""

from __future__ import annotations

from pickcell_core.actor_frames import ActorFrames


def _frames() -> ActorFrames:
    return ActorFrames(parts={"rgb", "depth"}, kept=3)


def test_only_a_complete_frame_is_actable_and_the_newest_one_wins():
    f = _frames()
    f.add((10, 0), "rgb", "rgb10", running=True)
    assert f.actable() is None  # no depth yet
    f.add((10, 0), "depth", "depth10", running=True)
    assert f.actable() == (10, 0) and f.frames[(10, 0)] == {"rgb": "rgb10", "depth": "depth10"}
    f.add((11, 0), "rgb", "rgb11", running=True)  # a newer frame, not complete: the complete one still wins
    assert f.actable() == (10, 0)
    f.add((11, 0), "depth", "depth11", running=True)
    assert f.actable() == (11, 0)


def test_a_frame_acted_on_is_not_acted_on_again():
    f = _frames()
    for part in ("rgb", "depth"):
        f.add((10, 0), part, 0, running=True)
        f.add((11, 0), part, 0, running=True)
    f.acted_on((11, 0))
    assert f.actable() == (10, 0)  # (an older frame not yet tried: the executor refuses it as stale)
    f.acted_on((10, 0))
    assert f.actable() is None


def test_a_frame_that_came_between_episodes_is_never_acted_on():
    f = _frames()
    f.add((10, 0), "rgb", 0, running=False)  # the last frame of an episode, after its end
    f.add((10, 0), "depth", 0, running=True)  # its other part after the next start: still between episodes
    assert f.actable() is None and f.between == {(10, 0)}


def test_only_the_newest_stamps_are_kept_and_their_marks_go_with_them():
    f = _frames()
    f.add((1, 0), "rgb", 0, running=False)
    f.add((2, 0), "rgb", 0, running=True)
    f.acted_on((2, 0))
    for sec in (3, 4):
        f.add((sec, 0), "rgb", 0, running=True)
    assert sorted(f.frames) == [(2, 0), (3, 0), (4, 0)] and f.between == set() and f.tried == {(2, 0)}
    f.add((0, 5), "depth", 0, running=True)  # older than every kept one: dropped at once
    assert (0, 5) not in f.frames and len(f.frames) == 3


def test_a_new_camera_forgets_the_frames():
    f = _frames()
    for part in ("rgb", "depth"):
        f.add((10, 0), part, 0, running=True)
    f.forget()
    assert f.actable() is None and f.frames == {}
