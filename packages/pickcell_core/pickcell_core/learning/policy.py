"""The learned pick policy: a Q-map network and how it chooses a pixel.

Shared by every algorithm (BC's logits and DQL's Q values are both one value per
pixel) and by the `policy` node: greedy = the arg-max pixel; exploring = epsilon-greedy
(with probability epsilon a uniformly random pixel, else the arg-max).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from pickcell_core.learning import checkpoint
from pickcell_core.learning.qmap import QMapNet, to_input

ALGORITHMS = ("bc", "dql", "ursfo")


class QMapPolicy:
    """A Q-map network on a device, acting on uint8 RGB observations."""

    def __init__(self, net: QMapNet, device: torch.device) -> None:
        self.net, self.device = net.to(device), device

    @classmethod
    def from_checkpoint(cls, path: Path, device: torch.device, width: float | None = None) -> QMapPolicy:
        """The policy of a bc/dql/ursfo checkpoint (its ``qnet.`` tensors)."""
        tensors, meta = checkpoint.load(path, device)
        shape = meta.get("network", {})
        net = QMapNet(shape.get("width", 1.0) if width is None else width, shape.get("in_channels", 3))
        checkpoint.check_compatible(meta, ALGORITHMS, net.shape())
        net.load_state_dict({k[len("qnet.") :]: v for k, v in tensors.items() if k.startswith("qnet.")})
        policy = cls(net, device)
        policy.meta = meta
        return policy

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(H, W) values of one (H, W, 3) uint8 observation."""
        self.net.eval()
        with torch.no_grad():
            q = self.net(to_input(torch.as_tensor(obs, device=self.device).unsqueeze(0)))[0]
        self.net.train()
        return q.float().cpu().numpy()

    def act(self, obs: np.ndarray, epsilon: float = 0.0, rng: np.random.Generator | None = None) -> tuple[int, int]:
        """The pick pixel (row, col): arg-max, or with probability ``epsilon`` a random one."""
        if epsilon > 0.0:
            if rng is None:
                raise ValueError("an exploring act needs a random generator")
            if rng.random() < epsilon:
                return random_pixel(obs.shape[:2], rng)
        return greedy_pixel(self.q_values(obs))


def random_pixel(shape: tuple[int, int], rng: np.random.Generator) -> tuple[int, int]:
    """A uniformly random (row, col) of an image of ``shape``."""
    return int(rng.integers(shape[0])), int(rng.integers(shape[1]))


def greedy_pixel(q: np.ndarray) -> tuple[int, int]:
    """(row, col) of the largest value of an (H, W) map."""
    row, col = np.unravel_index(int(np.argmax(q)), q.shape)
    return int(row), int(col)
