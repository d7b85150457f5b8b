"""The learned pick policy: Q-map network(s) and how they choose a pixel.

Shared by every algorithm (BC's logits and DQL's Q values are both one value per
pixel) and by the `policy` node. A policy holds one network (BC, Double DQN) or two (the
clipped double-Q critics: the value of a pixel is the smaller of the two). Greedy = the
arg-max pixel; exploring = with probability epsilon a uniformly random pixel, else, at a
temperature T > 0, a pixel drawn from softmax(Q / T) (Boltzmann, as the paper's public
code explores), else the arg-max (epsilon-greedy).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from pickcell_core.learning import checkpoint
from pickcell_core.learning.qmap import QMapNet, to_input

ALGORITHMS = ("bc", "dql", "ursfo")


class QMapPolicy:
    """Q-map network(s) on a device, acting on uint8 RGB observations."""

    def __init__(self, net: QMapNet, device: torch.device, second: QMapNet | None = None) -> None:
        self.nets = [net.to(device)] + ([] if second is None else [second.to(device)])
        self.device = device

    @property
    def net(self) -> QMapNet:
        """The first (or only) network."""
        return self.nets[0]

    @classmethod
    def from_checkpoint(cls, path: Path, device: torch.device, width: float | None = None) -> QMapPolicy:
        """The policy of a bc/dql/ursfo checkpoint (its ``qnet.`` tensors)."""
        return cls.from_state(*checkpoint.load(path, device), device, path, width)

    @classmethod
    def from_state(cls, tensors: dict, meta: dict, device: torch.device, source: Path | str, width: float | None = None) -> QMapPolicy:
        """The policy of a checkpoint's tensors and metadata, read from ``source``."""
        nets = []
        with checkpoint.restoring(source):
            shape = meta.get("network", {})
            for prefix in ("qnet.", "qnet2."):
                state = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
                if state:
                    net = QMapNet(shape.get("width", 1.0) if width is None else width, shape.get("in_channels", 3))
                    checkpoint.check_compatible(meta, ALGORITHMS, net.shape())
                    net.load_state_dict(state)
                    nets.append(net)
        if not nets:
            raise checkpoint.CheckpointMismatchError(f"{source} holds no Q network (no qnet. tensors)")
        policy = cls(*nets[:1], device, *nets[1:])
        policy.meta = meta
        return policy

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(H, W) values of one (H, W, 3) uint8 observation (the smaller of two critics')."""
        x = to_input(torch.as_tensor(np.array(obs, dtype=np.uint8), device=self.device).unsqueeze(0))  # a copy: obs may be read-only
        with torch.no_grad():
            q = torch.stack([net(x)[0] for net in self.nets]).amin(0)
        return q.float().cpu().numpy()

    def act(
        self, obs: np.ndarray, epsilon: float = 0.0, rng: np.random.Generator | None = None, temperature: float = 0.0
    ) -> tuple[int, int]:
        """The pick pixel (row, col): see ``choose_pixel``; greedy by default."""
        if (epsilon > 0.0 or temperature > 0.0) and rng is None:
            raise ValueError("an exploring act needs a random generator")
        if epsilon > 0.0 and rng.random() < epsilon:
            return random_pixel(obs.shape[:2], rng)
        return choose_pixel(self.q_values(obs), 0.0, temperature, rng)


def choose_pixel(q: np.ndarray, epsilon: float, temperature: float, rng: np.random.Generator | None) -> tuple[int, int]:
    """A pixel of the (H, W) map ``q``: with probability ``epsilon`` uniformly random, else
    drawn from softmax(q / temperature) if ``temperature`` > 0, else the arg-max."""
    if epsilon > 0.0 and rng.random() < epsilon:
        return random_pixel(q.shape, rng)
    if temperature > 0.0:
        logits = q.astype(np.float64).ravel() / temperature
        p = np.exp(logits - logits.max())
        index = int(rng.choice(p.size, p=p / p.sum()))
        row, col = np.unravel_index(index, q.shape)
        return int(row), int(col)
    return greedy_pixel(q)


def random_pixel(shape: tuple[int, int], rng: np.random.Generator) -> tuple[int, int]:
    """A uniformly random (row, col) of an image of ``shape``."""
    return int(rng.integers(shape[0])), int(rng.integers(shape[1]))


def greedy_pixel(q: np.ndarray) -> tuple[int, int]:
    """(row, col) of the largest value of an (H, W) map."""
    row, col = np.unravel_index(int(np.argmax(q)), q.shape)
    return int(row), int(col)
