"""BCO: behavioural cloning from observation (Torabi, Warnell and Stone 2018) over pixel maps.

The expert's bags give frame pairs (s_e, s'_e) and nothing else. An inverse model
I(s, s') -> H x W logits (the Q-map network on the two frames stacked: 6 channels) learns
from the cell's *own* transitions which pick pixel turned s into s'; it labels every
expert pair with its arg-max pixel, and the policy pi (a Q-map network, as BC's) is
cloned from those labels:

    L_I  = CE(I(s, s'), a)          over own transitions (f > 0 only: inverse_from="success")
    a_e  = argmax I(s_e, s'_e)      every expert pair, again every relabel_every updates
    L_pi = CE(pi(s_e), a_e)

``inverse_from="all"`` is the paper's BCO: every own transition teaches the inverse model.
Under the ``discard`` rule a failed pick removes the last-generated parcel, not the one
picked, so a failure's pixel says nothing about the frame change; ``success`` (the
default) learns only from the cell's own picks that took a parcel, using its own task
reward and never an expert's label.

Acting: uniformly random for the first ``seed_steps`` picks (BCO's pre-demonstration
interaction), then pi epsilon-greedy with epsilon falling linearly over
``epsilon_decay_steps``: its own picks keep teaching the inverse model near the states
the expert visits (BCO(alpha), with the extra interaction spread over the run instead of
in rounds). One update of each network every ``update_every`` environment steps.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch.nn import functional as F

from pickcell_core.learning import checkpoint
from pickcell_core.learning.policy import QMapPolicy
from pickcell_core.learning.qmap import QMapNet, to_input
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.schedules import linear

INVERSE_FROM = ("success", "all")
SAMPLE_FACTOR = 4  # own transitions drawn per inverse-model example wanted (successes are a fraction)
LABEL_BATCH = 64  # expert pairs per forward when labelling


@dataclass
class BCOConfig:
    """Inverse model + cloned policy; fields RLRun reads (replay_size, batch_size,
    seed_steps, seed) as DQLConfig's."""

    lr: float = 5e-4  # Adam learning rate of both networks
    batch_size: int = 8  # own transitions per inverse-model update
    policy_batch_size: int = 4  # expert pairs per policy update (BC: the paper's 1)
    replay_size: int = 20_000  # own transitions kept
    seed_steps: int = 100  # uniformly random picks before the first update
    update_every: int = 1  # environment steps per update
    epsilon_start: float = 1.0  # exploration after the seed steps ...
    epsilon_end: float = 0.05  # ... falling linearly to this
    epsilon_decay_steps: int = 1000  # over this many environment steps
    inverse_from: str = "success"  # or all (the paper's BCO)
    relabel_every: int = 50  # updates between labellings of the expert pairs
    width: float = 0.25  # width multiplier of both Q-map networks
    seed: int = 0  # seeds sampling, exploration and the networks' initial weights

    def validate(self) -> None:
        """ValueError naming the first value out of range."""
        checks = {
            "lr": self.lr > 0,
            "batch_size": self.batch_size >= 1,
            "policy_batch_size": self.policy_batch_size >= 1,
            "replay_size": self.replay_size >= self.batch_size,
            "seed_steps": self.seed_steps >= 0,
            "update_every": self.update_every >= 1,
            "epsilon_start": 0.0 <= self.epsilon_start <= 1.0,
            "epsilon_end": 0.0 <= self.epsilon_end <= 1.0,
            "epsilon_decay_steps": self.epsilon_decay_steps >= 0,
            "inverse_from": self.inverse_from in INVERSE_FROM,
            "relabel_every": self.relabel_every >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} is out of range")


def pixel_index(pixels: np.ndarray, width_px: int, device: torch.device) -> torch.Tensor:
    """(B,) flat pixel indices of (B, 2) (row, col) pixels."""
    return torch.as_tensor(pixels[:, 0] * width_px + pixels[:, 1], device=device, dtype=torch.long)


class InverseModel:
    """I(s, s'): which pixel's pick turned s into s', as logits over the pixels of s."""

    def __init__(self, width: float, device: torch.device) -> None:
        self.net = QMapNet(width, in_channels=6).to(device)
        self.device = device

    def logits(self, obs: np.ndarray, next_obs: np.ndarray) -> torch.Tensor:
        """(B, H*W) logits of (B, H, W, 3) uint8 frame pairs."""
        x = torch.cat([to_input(torch.as_tensor(obs, device=self.device)), to_input(torch.as_tensor(next_obs, device=self.device))], 1)
        return self.net(x).flatten(1)

    def label(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """(N, 2) arg-max (row, col) of every pair, without gradients."""
        width_px, flat = obs.shape[2], []
        with torch.no_grad():
            for start in range(0, len(obs), LABEL_BATCH):
                end = start + LABEL_BATCH
                flat.append(self.logits(obs[start:end], next_obs[start:end]).argmax(1).cpu().numpy())
        index = np.concatenate(flat)
        return np.stack([index // width_px, index % width_px], axis=1).astype(np.int64)


class BCO:
    """The BCO learner: an inverse model and a cloned pick policy trained side by side."""

    algorithm = "bco"

    def __init__(self, cfg: BCOConfig, device: torch.device) -> None:
        cfg.validate()
        self.cfg, self.device = cfg, device
        torch.manual_seed(cfg.seed)
        self.policy = QMapPolicy(QMapNet(cfg.width), device)
        self.inverse = InverseModel(cfg.width, device)
        self.optim = torch.optim.Adam(self.policy.net.parameters(), lr=cfg.lr)
        self.inverse_optim = torch.optim.Adam(self.inverse.net.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = 0  # environment steps seen
        self.updates = 0
        self.expert_obs: np.ndarray | None = None
        self.expert_next: np.ndarray | None = None
        self.labels: np.ndarray | None = None  # (N, 2) the inverse model's pixel per expert pair

    def set_expert(self, obs: np.ndarray, next_obs: np.ndarray) -> None:
        """The expert's (s, s') pairs (observations only) the policy is cloned from."""
        if len(obs) == 0 or obs.shape != next_obs.shape:
            raise ValueError(f"expert pairs must be two equal non-empty arrays, got {obs.shape} and {next_obs.shape}")
        self.expert_obs, self.expert_next, self.labels = obs, next_obs, None

    def epsilon(self) -> float:
        """Probability of a uniformly random pixel now: 1 during the seed steps, then linear."""
        if self.step < self.cfg.seed_steps:
            return 1.0
        return linear(self.step - self.cfg.seed_steps, self.cfg.epsilon_start, self.cfg.epsilon_end, self.cfg.epsilon_decay_steps)

    def temperature(self) -> float:
        """Exploring picks are epsilon-greedy: no Boltzmann temperature."""
        return 0.0

    def act(self, obs: np.ndarray, explore: bool = True, mask: np.ndarray | None = None) -> tuple[int, int]:
        """The pixel to pick (within ``mask``, if given): exploring while training, greedy otherwise."""
        if not explore:
            return self.policy.act(obs, mask=mask)
        return self.policy.act(obs, self.epsilon(), self.rng, mask=mask)

    def update_due(self) -> bool:
        """True if an update follows the current environment step."""
        return self.step >= self.cfg.seed_steps and self.step % self.cfg.update_every == 0

    def learn(self, replay: ReplayBuffer) -> dict[str, float]:
        """One inverse-model step on own transitions, labels renewed if due, one policy step."""
        if self.expert_obs is None:
            raise RuntimeError("BCO needs expert observations: call set_expert first")
        batch = replay.sample(self.cfg.batch_size * (SAMPLE_FACTOR if self.cfg.inverse_from == "success" else 1))
        keep = np.flatnonzero(batch.reward > 0.0)[: self.cfg.batch_size] if self.cfg.inverse_from == "success" else slice(None)
        metrics = self.update_inverse(batch.obs[keep], batch.action[keep], batch.next_obs[keep])
        stale = self.labels is None or len(self.labels) != len(self.expert_obs)  # (a resume with other bags)
        if stale or self.updates % self.cfg.relabel_every == 0:
            metrics |= self.relabel()
        idx = self.rng.integers(0, len(self.expert_obs), self.cfg.policy_batch_size)
        metrics |= self.update_policy(self.expert_obs[idx], self.labels[idx])
        self.updates += 1
        return metrics

    def update_inverse(self, obs: np.ndarray, pixels: np.ndarray, next_obs: np.ndarray) -> dict[str, float]:
        """One Adam step of L_I on (B, H, W, 3) frame pairs and their (B, 2) pick pixels
        (none: no step, e.g. a minibatch without a success)."""
        if len(obs) == 0:
            return {"inverse_examples": 0.0}
        logits, target = self.inverse.logits(obs, next_obs), pixel_index(pixels, obs.shape[2], self.device)
        loss = F.cross_entropy(logits, target)
        self.inverse_optim.zero_grad(set_to_none=True)
        loss.backward()
        self.inverse_optim.step()
        hit = (logits.argmax(1) == target).float().mean().item()
        return {"inverse_loss": loss.item(), "inverse_pixel_accuracy": hit, "inverse_examples": float(len(obs))}

    def update_policy(self, obs: np.ndarray, labels: np.ndarray) -> dict[str, float]:
        """One Adam step of L_pi on expert frames and their inverse-model labels."""
        logits = self.policy.net(to_input(torch.as_tensor(obs, device=self.device))).flatten(1)
        target = pixel_index(labels, obs.shape[2], self.device)
        loss = F.cross_entropy(logits, target)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        return {"policy_loss": loss.item(), "policy_label_accuracy": (logits.argmax(1) == target).float().mean().item()}

    def relabel(self) -> dict[str, float]:
        """Label every expert pair with the current inverse model; the share that changed."""
        labels = self.inverse.label(self.expert_obs, self.expert_next)
        changed = 1.0 if self.labels is None else float(np.any(labels != self.labels, axis=1).mean())
        self.labels = labels
        return {"labels_changed": changed}

    def actor_state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """What a policy node loads: the cloned policy (``qnet.``), its shape, the step."""
        tensors = {f"qnet.{k}": v for k, v in self.policy.net.state_dict().items()}
        return tensors, {"algorithm": self.algorithm, "step": self.step, "network": self.policy.net.shape()}

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and metadata of a checkpoint: both networks, both optimisers, counters, random state."""
        tensors, meta = self.actor_state()
        tensors |= {f"inverse.{k}": v for k, v in self.inverse.net.state_dict().items()}
        if self.labels is not None:  # a resumed run goes on with the labels it had
            tensors["labels"] = torch.as_tensor(self.labels)
        optim, groups = checkpoint.optimizer_tensors(self.optim, "optim.qnet.")
        inverse_optim, inverse_groups = checkpoint.optimizer_tensors(self.inverse_optim, "optim.inverse.")
        meta |= {"updates": self.updates, "config": asdict(self.cfg), "inverse": self.inverse.net.shape()}
        meta |= {"optim_groups": {"qnet": groups, "inverse": inverse_groups}, "rng": self.rng.bit_generator.state}
        return tensors | optim | inverse_optim, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Resume from a BCO checkpoint of the same shapes, with its labels of the expert pairs."""
        checkpoint.check_compatible(meta, self.algorithm, self.policy.net.shape())
        if meta.get("inverse") != self.inverse.net.shape():
            have, here = meta.get("inverse"), self.inverse.net.shape()
            raise checkpoint.CheckpointMismatchError(f"inverse model is {have} in the checkpoint, {here} here")
        self.policy.net.load_state_dict({k[5:]: v for k, v in tensors.items() if k.startswith("qnet.")})
        self.inverse.net.load_state_dict({k[8:]: v for k, v in tensors.items() if k.startswith("inverse.")})
        checkpoint.load_optimizer(self.optim, tensors, "optim.qnet.", meta["optim_groups"]["qnet"])
        checkpoint.load_optimizer(self.inverse_optim, tensors, "optim.inverse.", meta["optim_groups"]["inverse"])
        self.step, self.updates = int(meta["step"]), int(meta["updates"])
        self.labels = tensors["labels"].cpu().numpy().astype(np.int64) if "labels" in tensors else None
        self.rng.bit_generator.state = meta["rng"]
