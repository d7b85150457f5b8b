"""Replay memory that stores each frame once, zlib-compressed uint8.

Within an episode s' of step t is s of step t + 1, so a transition holds two frame
numbers, not two images: an episode of 42 attempts stores 43 frames. A rendered
160x160 frame of the wall compresses about 14x at zlib level 1, which puts 2x10^5
transitions at about 1.2 GB (bench/bench_learning.py measures it). The oldest transitions
go first when full, and a frame goes once no transition refers to it. The task reward f is
stored; a shaped reward is computed from it per sampled minibatch. Several cells can
feed one buffer at once: each is a ``stream`` with its own current observation. An
episode ends with a step that either terminated it (the wall is empty: no bootstrap
beyond, stored) or truncated it (the attempt budget: the next observation still has a
value, so nothing is stored but the end of the frame chain). ``state``/``load_state``
turn the whole memory (compressed frames as they are, indices, random state) into tensors
and JSON for a checkpoint-like file beside the run's checkpoints, so a resumed run samples
what it would have sampled.
"""

from __future__ import annotations

import sys
import zlib
from dataclasses import dataclass

import numpy as np
import torch

ZLIB_LEVEL = 1
INDEX_ARRAYS = ("obs_ids", "next_ids", "actions", "rewards", "terminated")


@dataclass
class Batch:
    """A sampled minibatch (numpy, uint8 images)."""

    obs: np.ndarray  # (B, H, W, 3) uint8
    action: np.ndarray  # (B, 2) int64 pixel (row, col)
    reward: np.ndarray  # (B,) float32 task reward f
    next_obs: np.ndarray  # (B, H, W, 3) uint8
    terminated: np.ndarray  # (B,) bool, True where the step emptied the wall (no bootstrap)


class ReplayBuffer:
    """A ring buffer of (s, a, f, s', terminated) over a store of compressed frames."""

    def __init__(self, capacity: int, frame_shape: tuple[int, int, int], seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity, self.frame_shape = int(capacity), tuple(frame_shape)
        self.frames: dict[int, bytes] = {}  # frame number -> compressed frame
        self.next_frame = 0  # number the next stored frame gets
        self.oldest_frame = 0  # frames below this number are gone
        self.current: dict[int, int] = {}  # stream -> frame number of s for its next transition
        self.obs_ids = np.zeros(self.capacity, np.int64)
        self.next_ids = np.zeros(self.capacity, np.int64)
        self.actions = np.zeros((self.capacity, 2), np.int64)
        self.rewards = np.zeros(self.capacity, np.float32)
        self.terminated = np.zeros(self.capacity, bool)
        self.added = 0  # transitions ever added
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return min(self.added, self.capacity)

    def _store(self, frame: np.ndarray) -> int:
        frame = np.asarray(frame)
        if frame.shape != self.frame_shape or frame.dtype != np.uint8:
            raise ValueError(f"frames must be uint8 of shape {self.frame_shape}, got {frame.dtype} {frame.shape}")
        number = self.next_frame
        self.frames[number] = zlib.compress(np.ascontiguousarray(frame).tobytes(), ZLIB_LEVEL)
        self.next_frame += 1
        return number

    def _load(self, numbers: np.ndarray) -> np.ndarray:
        return np.stack([np.frombuffer(zlib.decompress(self.frames[int(n)]), np.uint8).reshape(self.frame_shape) for n in numbers])

    def start_episode(self, frame: np.ndarray, stream: int = 0) -> None:
        """The first observation of an episode of ``stream``: s of its first transition."""
        self.current[stream] = self._store(frame)

    def add(
        self, action: tuple[int, int], reward: float, next_frame: np.ndarray, terminated: bool, truncated: bool = False, stream: int = 0
    ) -> None:
        """The step from the current observation of ``stream``: a, f, s', and whether the
        episode terminated or was truncated with it (either ends the stream's episode)."""
        if stream not in self.current:
            raise RuntimeError("start_episode(frame) before adding transitions (and after an episode's last one)")
        current = self.current[stream]
        slot = self.added % self.capacity
        if self.added >= self.capacity:  # evict the oldest transition and frames only it used
            self._forget_before(int(self.obs_ids[(slot + 1) % self.capacity]) if self.capacity > 1 else current)
        nxt = self._store(next_frame)
        self.obs_ids[slot], self.next_ids[slot] = current, nxt
        self.actions[slot] = action
        self.rewards[slot], self.terminated[slot] = reward, bool(terminated)
        self.added += 1
        if terminated or truncated:
            del self.current[stream]
        else:
            self.current[stream] = nxt

    def _forget_before(self, first_kept: int) -> None:
        first_kept = min(first_kept, *self.current.values()) if self.current else first_kept  # a stream's s stays
        for number in range(self.oldest_frame, first_kept):
            self.frames.pop(number, None)
        self.oldest_frame = max(self.oldest_frame, first_kept)

    def sample(self, batch_size: int) -> Batch:
        """Uniform minibatch of stored transitions."""
        if len(self) == 0:
            raise RuntimeError("the replay memory is empty")
        idx = self.rng.integers(0, len(self), batch_size)
        return Batch(
            obs=self._load(self.obs_ids[idx]),
            action=self.actions[idx],
            reward=self.rewards[idx],
            next_obs=self._load(self.next_ids[idx]),
            terminated=self.terminated[idx],
        )

    def nbytes(self) -> int:
        """Bytes held: the compressed frames as Python objects, their dict, the index arrays."""
        frames = sum(sys.getsizeof(b) for b in self.frames.values()) + sys.getsizeof(self.frames)
        arrays = sum(a.nbytes for a in (self.obs_ids, self.next_ids, self.actions, self.rewards, self.terminated))
        return frames + arrays

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """The memory as tensors (the compressed frames back to back, their numbers and
        lengths, the index arrays) and JSON metadata (sizes, counters, random state). The
        streams' episodes in progress are not kept: a resumed run starts new episodes."""
        numbers = sorted(self.frames)
        blobs = [self.frames[n] for n in numbers]
        tensors = {
            "frame_numbers": torch.tensor(numbers, dtype=torch.int64),
            "frame_lengths": torch.tensor([len(b) for b in blobs], dtype=torch.int64),
            "frame_bytes": torch.frombuffer(bytearray(b"".join(blobs) or b"\0"), dtype=torch.uint8),
        }
        tensors |= {name: torch.from_numpy(getattr(self, name).copy()) for name in INDEX_ARRAYS}
        meta = {"capacity": self.capacity, "frame_shape": list(self.frame_shape), "added": self.added}
        meta |= {"next_frame": self.next_frame, "oldest_frame": self.oldest_frame, "rng": self.rng.bit_generator.state}
        return tensors, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Restore what ``state`` gave; ValueError if it is a memory of another capacity or
        frame shape, or its parts do not fit together."""
        if meta.get("capacity") != self.capacity or meta.get("frame_shape") != list(self.frame_shape):
            raise ValueError(
                f"the saved replay holds {meta.get('capacity')} transitions of {meta.get('frame_shape')} frames, "
                f"this run's {self.capacity} of {list(self.frame_shape)}"
            )
        numbers, lengths = tensors["frame_numbers"].numpy(), tensors["frame_lengths"].numpy()
        data = tensors["frame_bytes"].numpy().tobytes()
        sized = all(tensors[name].shape[0] == self.capacity for name in INDEX_ARRAYS)
        if len(numbers) != len(lengths) or int(lengths.sum()) > len(data) or not sized:
            raise ValueError("the saved replay's frames and indices do not fit together")
        ends = np.cumsum(lengths)
        self.frames = {int(n): data[end - length : end] for n, length, end in zip(numbers, lengths, ends, strict=True)}
        for name in INDEX_ARRAYS:
            getattr(self, name)[:] = tensors[name].numpy()
        self.added, self.next_frame, self.oldest_frame = int(meta["added"]), int(meta["next_frame"]), int(meta["oldest_frame"])
        self.current = {}
        self.rng.bit_generator.state = meta["rng"]
