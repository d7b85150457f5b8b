"""learning.replay: next states within an episode, never across; eviction. Small networks and images: seconds."""

from __future__ import annotations

import numpy as np
import pytest
from frames import flat_frame

from pickcell_core.learning.replay import ReplayBuffer


def test_replay_keeps_next_state_equal_to_the_next_state_within_an_episode_never_across():
    replay = ReplayBuffer(100, (8, 8, 3), seed=0)
    value = 0
    for length in (3, 4):  # two episodes; frame values count up
        replay.start_episode(flat_frame(value))
        for t in range(length):
            value += 1
            replay.add((t, t), float(value), flat_frame(value), terminated=t == length - 1)
        value += 10  # the next episode starts on a frame no transition of this one ends on
    assert len(replay) == 7 and len(replay.frames) == 7 + 2  # each frame stored once
    batch = replay.sample(200)
    for s, s_next in zip(batch.obs[:, 0, 0, 0], batch.next_obs[:, 0, 0, 0], strict=True):
        assert s_next == s + 1  # consecutive frames of one episode
    assert set(batch.obs[:, 0, 0, 0]) == {0, 1, 2, 13, 14, 15, 16}
    with pytest.raises(RuntimeError, match="start_episode"):
        replay.add((0, 0), 0.0, flat_frame(1), False)  # after an episode's last step, a new episode must start


def test_replay_evicts_the_oldest_and_frees_their_frames():
    replay = ReplayBuffer(5, (8, 8, 3))
    replay.start_episode(flat_frame(0))
    for v in range(1, 13):
        replay.add((0, 0), 0.0, flat_frame(v), terminated=False)
    assert len(replay) == 5 and len(replay.frames) == 6
    assert set(replay.sample(100).obs[:, 0, 0, 0]) == {7, 8, 9, 10, 11}
    with pytest.raises(ValueError, match="uint8"):
        replay.add((0, 0), 0.0, np.zeros((8, 8, 3), np.float32), False)
