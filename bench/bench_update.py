"""Where the CPU preset's update time goes, and what changes to it buy; one JSON object.

The updates of ``--preset cpu`` (64 px, width 0.25, one torch thread): BCO's inverse-model
step (batch 8 frame pairs, 6 channels), its policy step (batch 4) and its relabelling of
210 expert pairs (5 episodes; once every 50 updates), and the Double-DQN step (batch 16).
Each is timed under every candidate change, the candidates interleaved round by round in
one process so that load and clock drift fall on all of them alike:

- ``base``: the code as it is;
- ``fused_adam``: Adam's fused CPU kernel (one kernel per parameter tensor instead of ~10);
- ``pointwise_gemm``: every 1x1 convolution as one matrix product over the channels-last
  pixels (oneDNN is skipped there for one thread and small batches: THNN's im2col path);
- ``both``.

Figures: median ms per update of each (component, candidate), its ratio to ``base``, and the
profile's share of the inverse step spent in convolution kernels. Frames are random: the
convolutions' cost does not depend on the pixels.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_update.py [--rounds 12] [--steps 5]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch
from torch.nn import functional as F

from pickcell_core.learning import qmap
from pickcell_core.learning.bco import BCO, BCOConfig
from pickcell_core.learning.device import cpu_model
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.learning.presets import preset
from pickcell_core.learning.replay import Batch

SIZE_PX, EXPERT_PAIRS = 64, 210
CANDIDATES = ("base", "fused_adam", "pointwise_gemm", "both")


def pointwise(conv: torch.nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """A 1x1 convolution as a matrix product over the channels of channels-last pixels."""
    if conv.kernel_size != (1, 1):
        return conv(x)
    if conv.stride != (1, 1):
        x = x[:, :, :: conv.stride[0], :: conv.stride[1]]
    return F.linear(x.permute(0, 2, 3, 1), conv.weight.flatten(1), conv.bias).permute(0, 3, 1, 2)


def gemm_forward(self: qmap.Bottleneck, x: torch.Tensor) -> torch.Tensor:
    y = pointwise(self.conv3, F.relu(self.conv2(F.relu(pointwise(self.conv1, x)))))
    y = y + (pointwise(self.shortcut, x) if self.shortcut is not None else x)
    return F.relu(y) if self.activation else y


@contextlib.contextmanager
def candidate(name: str, learners: dict[str, object]) -> Iterator[object]:
    """The learners' copy for candidate ``name``, with the 1x1 convolutions patched if it asks."""
    original = qmap.Bottleneck.forward
    if name in ("pointwise_gemm", "both"):
        qmap.Bottleneck.forward = gemm_forward
    try:
        yield learners[name]
    finally:
        qmap.Bottleneck.forward = original


def make_learners(fused: bool, rng: np.random.Generator) -> dict[str, object]:
    """A BCO and a DQL learner of the cpu preset (same seed for every candidate)."""
    opts = preset("cpu")
    bco = BCO(BCOConfig(width=opts["width"], lr=opts["lr"]), torch.device("cpu"))
    dql = DQL(DQLConfig(**{k: v for k, v in opts.items() if k in DQLConfig.__dataclass_fields__}), torch.device("cpu"))
    frames = rng.integers(0, 256, (2, EXPERT_PAIRS, SIZE_PX, SIZE_PX, 3), dtype=np.uint8)
    bco.set_expert(frames[0], frames[1])
    bco.relabel()
    if fused:
        bco.optim = torch.optim.Adam(bco.policy.net.parameters(), lr=opts["lr"], fused=True)
        bco.inverse_optim = torch.optim.Adam(bco.inverse.net.parameters(), lr=opts["lr"], fused=True)
        dql.optim = torch.optim.Adam(dql.optim.param_groups[0]["params"], lr=opts["lr"], fused=True)
    return {"bco": bco, "dql": dql}


def batch(rng: np.random.Generator, size: int) -> Batch:
    def frames() -> np.ndarray:
        return rng.integers(0, 256, (size, SIZE_PX, SIZE_PX, 3), dtype=np.uint8)

    return Batch(frames(), rng.integers(0, SIZE_PX, (size, 2)), rng.random(size, dtype=np.float32), frames(), np.zeros(size, bool))


def components(learners: dict, rng: np.random.Generator) -> dict[str, Callable[[], object]]:
    bco, dql = learners["bco"], learners["dql"]
    inverse, dqn = batch(rng, 8), batch(rng, 16)
    labels = rng.integers(0, SIZE_PX, (4, 2))
    return {
        "bco_inverse": lambda: bco.update_inverse(inverse.obs, inverse.action, inverse.next_obs),
        "bco_policy": lambda: bco.update_policy(inverse.obs[:4], labels),
        "bco_relabel": bco.relabel,
        "dql_update": lambda: dql.update(dqn),
    }


def conv_share(learners: dict, rng: np.random.Generator) -> float:
    """The share of the inverse step's CPU time in convolution kernels (forward and backward)."""
    step = components(learners, rng)["bco_inverse"]
    step()
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            step()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    conv = sum(e.self_cpu_time_total for e in events if "conv" in e.key)
    return conv / total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=12, help="interleaved rounds")
    parser.add_argument("--steps", type=int, default=5, help="updates per (component, candidate) per round")
    args = parser.parse_args()
    if args.rounds < 1 or args.steps < 1:
        parser.error("--rounds and --steps must be at least 1")
    torch.set_num_threads(1)
    learners = {}
    for name in CANDIDATES:
        torch.manual_seed(0)
        learners[name] = make_learners(name in ("fused_adam", "both"), np.random.default_rng(0))
    steps = {name: components(learners[name], np.random.default_rng(1)) for name in CANDIDATES}
    times: dict[str, dict[str, list[float]]] = {c: {n: [] for n in CANDIDATES} for c in steps["base"]}
    for name in CANDIDATES:  # warm-up
        with candidate(name, learners):
            for step in steps[name].values():
                step()
    for _ in range(args.rounds):
        for component in times:
            for name in CANDIDATES:
                with candidate(name, learners):
                    start = time.perf_counter()
                    for _ in range(args.steps):
                        steps[name][component]()
                    times[component][name].append((time.perf_counter() - start) / args.steps * 1000)
    medians = {c: {n: statistics.median(v) for n, v in per.items()} for c, per in times.items()}
    out = {
        "cpu": cpu_model(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "rounds": args.rounds,
        "steps_per_round": args.steps,
        "ms_per_update": {c: {n: round(m, 2) for n, m in per.items()} for c, per in medians.items()},
        "ratio_to_base": {c: {n: round(m / per["base"], 3) for n, m in per.items()} for c, per in medians.items()},
        "inverse_step_conv_share": round(conv_share(learners["base"], np.random.default_rng(2)), 3),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
