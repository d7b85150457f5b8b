"""Behavioural cloning: softmax cross-entropy over pixels against the expert's pick pixel.

Each update takes a minibatch of (observation, expert pixel) pairs from demonstrations,
treats the network's H x W output as logits of one softmax over all pixels and
minimises the cross-entropy to the expert pixel (paper Table 3: Adam, lr 1e-4,
minibatch 1). Optional Transporter-style augmentation (one rigid rotation + shift of
image and pixel together), off by default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch.nn import functional as F

from pickcell_core.data.demos import Demonstrations
from pickcell_core.learning import checkpoint
from pickcell_core.learning.augment import augment_batch
from pickcell_core.learning.policy import QMapPolicy
from pickcell_core.learning.qmap import QMapNet, to_input


@dataclass
class BCConfig:
    """Behavioural cloning of pick pixels."""

    lr: float = 1e-4  # Adam learning rate
    batch_size: int = 1  # demonstrations per update
    width: float = 1.0  # Q-map network width multiplier (1.0 = the paper's ResNet43-8s)
    augment: bool = False  # random rigid rotation + shift of image and pixel together
    seed: int = 0  # seeds sampling, augmentation and the network's initial weights


class BC:
    """The BC learner: one Q-map network trained as a pixel classifier."""

    algorithm = "bc"

    def __init__(self, cfg: BCConfig, device: torch.device) -> None:
        if cfg.batch_size < 1 or cfg.lr <= 0:
            raise ValueError(f"batch_size must be >= 1 and lr > 0, got {cfg.batch_size}, {cfg.lr}")
        self.cfg, self.device = cfg, device
        torch.manual_seed(cfg.seed)
        self.policy = QMapPolicy(QMapNet(cfg.width), device)
        self.optim = torch.optim.Adam(self.policy.net.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = 0

    def learn(self, demos: Demonstrations) -> dict[str, float]:
        """One update on a minibatch drawn from ``demos``."""
        idx = self.rng.integers(0, len(demos), self.cfg.batch_size)
        return self.update(demos.obs[idx], demos.pixels[idx])

    def update(self, obs: np.ndarray, pixels: np.ndarray) -> dict[str, float]:
        """One Adam step on (B, H, W, 3) uint8 observations and their (B, 2) expert pixels."""
        if self.cfg.augment:
            obs, pixels, _ = augment_batch(obs, pixels, self.rng)
        x = to_input(torch.as_tensor(obs, device=self.device))
        width = obs.shape[2]
        target = torch.as_tensor(pixels[:, 0] * width + pixels[:, 1], device=self.device, dtype=torch.long)
        logits = self.policy.net(x).flatten(1)  # (B, H*W): one softmax over all pixels
        loss = F.cross_entropy(logits, target)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        self.step += 1
        return {"loss": loss.item(), "pixel_accuracy": (logits.argmax(1) == target).float().mean().item()}

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and metadata of a checkpoint."""
        tensors = {f"qnet.{k}": v for k, v in self.policy.net.state_dict().items()}
        optim, groups = checkpoint.optimizer_tensors(self.optim, "optim.qnet.")
        meta = {"algorithm": self.algorithm, "step": self.step, "config": asdict(self.cfg), "network": self.policy.net.shape()}
        return tensors | optim, meta | {"optim_groups": {"qnet": groups}, "rng": self.rng.bit_generator.state}

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Resume from a checkpoint of this algorithm and network shape."""
        checkpoint.check_compatible(meta, self.algorithm, self.policy.net.shape())
        self.policy.net.load_state_dict({k[5:]: v for k, v in tensors.items() if k.startswith("qnet.")})
        checkpoint.load_optimizer(self.optim, tensors, "optim.qnet.", meta["optim_groups"]["qnet"])
        self.step = int(meta["step"])
        self.rng.bit_generator.state = meta["rng"]
