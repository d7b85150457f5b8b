"""BCO's inverse model, labels, cloned policy and checkpoints (pickcell_core.learning.bco)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pickcell_core.learning.bco import BCO, BCOConfig
from pickcell_core.learning.replay import ReplayBuffer

SIZE_PX = 32
CELL_PX = 8  # the hand-made wall: a 4 x 4 grid of 8 px cells, a 6 x 6 px parcel face in some of them
FACE_PX = 6
BACKGROUND = (40, 40, 40)


def wall_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, tuple[slice, slice]]:
    """A frame of a few parcel faces, the same frame with one face removed (background
    where it was), and the rows/cols of the removed face."""
    frame = np.full((SIZE_PX, SIZE_PX, 3), BACKGROUND, np.uint8)
    cells = rng.choice(16, size=rng.integers(3, 9), replace=False)
    faces = []
    for cell in cells:
        top, left = (cell // 4) * CELL_PX + 1, (cell % 4) * CELL_PX + 1
        face = (slice(top, top + FACE_PX), slice(left, left + FACE_PX))
        frame[face] = rng.integers(90, 255, 3)
        faces.append(face)
    removed = faces[int(rng.integers(len(faces)))]
    after = frame.copy()
    after[removed] = BACKGROUND
    return frame, after, removed


def inside(pixel: np.ndarray, face: tuple[slice, slice]) -> bool:
    return face[0].start <= pixel[0] < face[0].stop and face[1].start <= pixel[1] < face[1].stop


def test_the_inverse_model_labels_a_removed_parcel_with_a_pixel_of_its_face():
    """Trained on pairs where a pick at a random pixel of a face removed it, the inverse
    model's label of unseen pairs lies on the removed face."""
    rng = np.random.default_rng(0)
    learner = BCO(BCOConfig(width=0.25, lr=1e-3, seed=0), torch.device("cpu"))
    for _ in range(150):  # (all 40 on their face from 50 updates on, 1 thread, Xeon @ 2.00 GHz)
        pairs = [wall_pair(rng) for _ in range(16)]
        pixels = np.array([(rng.integers(f[0].start, f[0].stop), rng.integers(f[1].start, f[1].stop)) for _, _, f in pairs])
        learner.update_inverse(np.stack([p[0] for p in pairs]), pixels, np.stack([p[1] for p in pairs]))
    unseen = [wall_pair(np.random.default_rng(1000 + i)) for i in range(40)]
    labels = learner.inverse.label(np.stack([p[0] for p in unseen]), np.stack([p[1] for p in unseen]))
    hits = [inside(label, face) for label, (_, _, face) in zip(labels, unseen, strict=True)]
    assert np.mean(hits) >= 0.9, f"{np.mean(hits):.2f} of the labels on the removed face"


def _replay_and_expert(
    rng: np.random.Generator, own: int = 3, reward: float = 1.0, expert: int = 5
) -> tuple[ReplayBuffer, np.ndarray, np.ndarray]:
    """A replay of ``own`` one-pick episodes (a face removed, task reward ``reward``) and
    ``expert`` expert frame pairs."""
    replay = ReplayBuffer(100, (SIZE_PX, SIZE_PX, 3), seed=0)
    for _ in range(own):
        frame, after, face = wall_pair(rng)
        replay.start_episode(frame)
        replay.add((face[0].start, face[1].start), reward, after, terminated=False, truncated=True)
    pairs = [wall_pair(rng) for _ in range(expert)]
    return replay, np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])


def test_a_resumed_bco_learner_is_the_learner_it_would_have_been():
    """state() -> load_state(): the same labels, the same next update, the same picks."""
    replay, obs, nxt = _replay_and_expert(np.random.default_rng(3))
    cfg = BCOConfig(width=0.25, seed_steps=0, relabel_every=2, seed=5)
    first = BCO(cfg, torch.device("cpu"))
    first.set_expert(obs, nxt)
    for _ in range(3):
        first.step += 1
        first.learn(replay)
    tensors, meta = first.state()
    second = BCO(BCOConfig(width=0.25, seed_steps=0, relabel_every=2, seed=99), torch.device("cpu"))
    second.set_expert(obs, nxt)
    second.load_state({k: v.clone() for k, v in tensors.items()}, meta)
    np.testing.assert_array_equal(second.labels, first.labels)
    replay_copy, _, _ = _replay_and_expert(np.random.default_rng(3))  # the same transitions ...
    replay_copy.rng.bit_generator.state = replay.rng.bit_generator.state  # ... and the same draws next
    assert first.learn(replay) == second.learn(replay_copy)
    assert [first.act(o) for o in obs] == [second.act(o) for o in obs]


def test_bco_needs_expert_pairs_and_refuses_bad_settings():
    learner = BCO(BCOConfig(width=0.25, seed_steps=0), torch.device("cpu"))
    replay, obs, nxt = _replay_and_expert(np.random.default_rng(4))
    with pytest.raises(RuntimeError, match="expert observations"):
        learner.learn(replay)
    with pytest.raises(ValueError, match="two equal non-empty"):
        learner.set_expert(obs, nxt[:2])
    for bad in ({"inverse_from": "labels"}, {"relabel_every": 0}, {"lr": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            BCO(BCOConfig(**bad), torch.device("cpu"))


def test_the_inverse_model_learns_only_from_successes_unless_told_all():
    """inverse_from=success: a minibatch of failures (f = 0) teaches the inverse model nothing."""
    replay, obs, nxt = _replay_and_expert(np.random.default_rng(5), own=4, reward=0.0, expert=3)
    for inverse_from, examples in (("success", 0.0), ("all", 8.0)):
        learner = BCO(BCOConfig(width=0.25, seed_steps=0, inverse_from=inverse_from), torch.device("cpu"))
        learner.set_expert(obs, nxt)
        assert learner.learn(replay)["inverse_examples"] == examples
