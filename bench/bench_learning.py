"""Learning throughput and memory; one JSON object.

- ``updates_per_s``: Double-DQN updates (batch 16, the paper's ResNet43-8s at width 1.0
  unless --width) at 64x64 and 160x160, batched over the minibatch, next to a per-sample
  loop of the same network and loss (16 forward/backward passes, gradients accumulated,
  one Adam step) measured in the same run on the same minibatch.
- ``inference_ms_per_frame``: the policy's Q map of one 160x160 frame (median).
- ``replay``: bytes held by the replay memory at --transitions transitions of 160x160x3
  (measured with ReplayBuffer.nbytes and the process's resident memory). The frames are
  rendered ones: --pool distinct frames from random-policy episodes of the cell, each
  transition's s' compressed anew from one of them, episodes of 42 steps.

    .venv/bin/python bench/bench_learning.py [--width 1.0] [--repeats 3] [--transitions 200000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch
from torch.nn import functional as F

from pickcell_core.episode import make_policy
from pickcell_core.learning.dql import DQL, DQLConfig, double_dqn_target
from pickcell_core.learning.qmap import to_input
from pickcell_core.learning.replay import Batch, ReplayBuffer
from pickcell_core.sim.cell import PickingCell

BATCH = 16
MAX_REPLAY_BYTES = 2 * 1024**3


def per_sample_update(learner: DQL, batch: Batch) -> None:
    """The baseline: the same Double-DQN step, one sample at a time."""
    learner.optim.zero_grad(set_to_none=True)
    for i in range(len(batch.obs)):
        x = to_input(torch.as_tensor(batch.obs[i : i + 1]))
        next_x = to_input(torch.as_tensor(batch.next_obs[i : i + 1]))
        r, terminated = torch.as_tensor(batch.reward[i : i + 1]), torch.as_tensor(batch.terminated[i : i + 1]).float()
        y = double_dqn_target(learner.policy.net, learner.targets[0], r, next_x, terminated, learner.cfg.gamma)
        index = torch.as_tensor([[int(batch.action[i, 0]) * x.shape[3] + int(batch.action[i, 1])]])
        q = learner.policy.net(x).flatten(1).gather(1, index).squeeze(1)
        (F.mse_loss(q, y) / len(batch.obs)).backward()
    learner.optim.step()
    with torch.no_grad():
        for p_target, p in zip(learner.targets[0].parameters(), learner.policy.net.parameters(), strict=True):
            p_target.lerp_(p, learner.cfg.tau)


def _batch(size_px: int, rng: np.random.Generator) -> Batch:
    return Batch(
        obs=rng.integers(0, 256, (BATCH, size_px, size_px, 3), dtype=np.uint8),
        action=rng.integers(0, size_px, (BATCH, 2)),
        reward=rng.random(BATCH, dtype=np.float32),
        next_obs=rng.integers(0, 256, (BATCH, size_px, size_px, 3), dtype=np.uint8),
        terminated=np.zeros(BATCH, bool),
    )


def _rate(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1.0 / statistics.median(times)


def updates_per_s(size_px: int, width: float, repeats: int) -> dict:
    learner = DQL(DQLConfig(width=width, batch_size=BATCH, critic="double_dqn"), torch.device("cpu"))
    batch = _batch(size_px, np.random.default_rng(0))
    batched = _rate(lambda: learner.update(batch), repeats)
    looped = _rate(lambda: per_sample_update(learner, batch), repeats)
    return {"batched": round(batched, 3), "per_sample_loop": round(looped, 3), "speedup": round(batched / looped, 2)}


def inference_ms(width: float, frames: list[np.ndarray]) -> float:
    policy = DQL(DQLConfig(width=width, critic="double_dqn"), torch.device("cpu")).policy
    policy.q_values(frames[0])
    times = []
    for frame in frames[:20]:
        start = time.perf_counter()
        policy.q_values(frame)
        times.append(time.perf_counter() - start)
    return round(1000.0 * statistics.median(times), 2)


def rendered_frames(count: int) -> list[np.ndarray]:
    """``count`` frames of random-policy episodes (the wall in many states)."""
    cell, frames, seed = PickingCell(), [], 0
    while len(frames) < count:
        cell.reset(seed, "side")
        act = make_policy("random", cell, "side", seed)
        frames.append(cell.frame.rgb.copy())
        while not cell.done and len(frames) < count:
            cell.pick(act())
            frames.append(cell.frame.rgb.copy())
        seed += 1
    cell.close()
    return frames


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def replay_bytes(transitions: int, frames: list[np.ndarray]) -> dict:
    before = _rss_bytes()
    replay = ReplayBuffer(transitions, frames[0].shape, seed=0)
    for t in range(transitions):
        if t % 42 == 0:
            replay.start_episode(frames[t % len(frames)])
        replay.add((0, 0), 0.0, frames[(t + 1) % len(frames)], terminated=t % 42 == 41)
    held = replay.nbytes()
    raw = (transitions + transitions // 42) * frames[0].nbytes
    return {
        "transitions": transitions,
        "frames_stored": len(replay.frames),
        "nbytes": held,
        "rss_growth_bytes": _rss_bytes() - before,
        "uncompressed_frame_bytes": raw,
        "compression": round(raw / held, 2),
        "fits_2gb": held <= MAX_REPLAY_BYTES and _rss_bytes() - before <= MAX_REPLAY_BYTES,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--transitions", type=int, default=200_000)
    parser.add_argument("--pool", type=int, default=400, help="distinct rendered frames")
    args = parser.parse_args()
    torch.manual_seed(0)
    frames = rendered_frames(args.pool)
    replay = replay_bytes(args.transitions, frames)  # first: the process's memory is still small
    result = {
        "torch_threads": torch.get_num_threads(),
        "width": args.width,
        "batch": BATCH,
        "updates_per_s": {f"{s}x{s}": updates_per_s(s, args.width, args.repeats) for s in (64, 160)},
        "inference_ms_per_frame_160": inference_ms(args.width, frames),
        "replay": replay,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
