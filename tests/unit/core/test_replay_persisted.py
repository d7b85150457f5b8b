"""The replay memory saved beside a run's checkpoints and restored on resume."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from pickcell_core.learning import checkpoint
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.train import REPLAY_NAME, RLRun

SHAPE = (16, 16, 3)


def _frame(rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, 256, SHAPE).astype(np.uint8)


def _fill(replay: ReplayBuffer, steps: int, rng: np.random.Generator) -> None:
    """Two streams of short episodes, more transitions than the memory holds."""
    for stream in (0, 1):
        replay.start_episode(_frame(rng), stream)
    for t in range(steps):
        stream = t % 2
        end = t % 7 == 6
        replay.add((t % 16, 3), float(t), _frame(rng), terminated=end, truncated=False, stream=stream)
        if end:
            replay.start_episode(_frame(rng), stream)


def test_a_restored_replay_holds_and_samples_what_the_saved_one_did():
    replay = ReplayBuffer(20, SHAPE, seed=1)
    _fill(replay, 45, np.random.default_rng(0))
    tensors, meta = replay.state()
    restored = ReplayBuffer(20, SHAPE, seed=99)
    restored.load_state({k: v.clone() for k, v in tensors.items()}, meta)
    assert len(restored) == len(replay) == 20 and restored.frames == replay.frames
    for _ in range(3):
        a, b = replay.sample(8), restored.sample(8)
        for name in ("obs", "action", "reward", "next_obs", "terminated"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    with pytest.raises(RuntimeError, match="start_episode"):  # episodes in progress are not kept
        restored.add((0, 0), 0.0, _frame(np.random.default_rng(1)), False)


def test_a_replay_of_another_size_or_whose_parts_do_not_fit_is_refused():
    replay = ReplayBuffer(20, SHAPE)
    _fill(replay, 10, np.random.default_rng(0))
    tensors, meta = replay.state()
    with pytest.raises(ValueError, match="holds 20 transitions"):
        ReplayBuffer(30, SHAPE).load_state(tensors, meta)
    with pytest.raises(ValueError, match="do not fit"):
        ReplayBuffer(20, SHAPE).load_state(tensors | {"frame_lengths": tensors["frame_lengths"] * 100}, meta)


def test_a_resumed_run_gets_the_replay_of_its_checkpoint_and_a_stale_one_is_left(tmp_path, capsys):
    def run() -> RLRun:
        learner = DQL(DQLConfig(width=0.25, replay_size=20, seed_steps=1000), torch.device("cpu"))
        return RLRun(learner, tmp_path, checkpoint_every=5, obs_size=SHAPE[0], meta=dict)

    first, rng = run(), np.random.default_rng(0)
    first.start_episode(_frame(rng))
    for _ in range(10):
        first.step((1, 2), 0.5, _frame(rng), False, False, "success")
    first.log.close()
    second = run()
    assert second.learner.step == 10 and len(second.replay) == 10
    assert second.replay.frames == first.replay.frames
    np.testing.assert_array_equal(second.replay.sample(4).obs, first.replay.sample(4).obs)
    second.log.close()
    (tmp_path / f"{REPLAY_NAME}.json").write_text((tmp_path / f"{REPLAY_NAME}.json").read_text().replace('"step": 10', '"step": 5'))
    third = run()
    assert len(third.replay) == 0 and "the replay memory starts empty" in capsys.readouterr().out
    third.log.close()


def test_each_checkpoint_carries_the_runs_wall_time_over_the_processes_that_ran_it(tmp_path):
    def run() -> RLRun:
        learner = DQL(DQLConfig(width=0.25, replay_size=20, seed_steps=1000), torch.device("cpu"))
        return RLRun(learner, tmp_path, checkpoint_every=5, obs_size=SHAPE[0], meta=dict)

    rng = np.random.default_rng(0)
    first = run()
    first.start_episode(_frame(rng))
    for _ in range(7):  # checkpoints at 5; steps 6, 7 are lost with the process
        first.step((1, 2), 0.5, _frame(rng), False, False, "success")
    first.log.close()
    at_5 = checkpoint.read_meta(tmp_path / "step_00000005.safetensors")["train_wall_s"]
    start_s = time.monotonic()
    second = run()
    assert second.learner.step == 5
    second.start_episode(_frame(rng))
    for _ in range(5):
        second.step((1, 2), 0.5, _frame(rng), False, False, "success")
    second_s = time.monotonic() - start_s
    second.log.close()
    at_10 = checkpoint.read_meta(tmp_path / "step_00000010.safetensors")["train_wall_s"]
    assert 0 < at_5 < at_10 <= at_5 + second_s
