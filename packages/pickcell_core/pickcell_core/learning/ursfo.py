"""URSfO: deep Q-learning (dql.py) on the task reward plus an adversarial style reward learned from
expert observations only (paper Table 3).

The discriminator D(s, s') scores a transition as a pair of frames. It is trained as an
LSGAN: expert pairs (consecutive frames of a recorded expert episode; the expert's
actions are never read) towards +1, the agent's pairs from replay towards -1, with a
zero-centred gradient penalty on the expert pairs (Mescheder's R1; the gradient of D at the
real input pair (s, s'), both frames), as the paper writes it:

    L_D = 1/2 E_expert[(D - 1)^2] + 1/2 E_agent[(D + 1)^2] + w_gp / 2 * E_expert[||grad_(s,s') D||^2]

Each sampled minibatch gets its reward with the current D:

    r_tot = lambda1 * f + lambda2(t) * max(0, 1 - (D(s, s') - 1)^2 / 4)

with lambda2 rising 0 -> 2 (v1) or falling 2 -> 0 (v2) linearly over a horizon. With
``style_on`` success (not the paper's) only transitions with f > 0 earn the style term (style.py).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from pickcell_core.learning import checkpoint
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.learning.qmap import to_input
from pickcell_core.learning.replay import Batch, ReplayBuffer
from pickcell_core.learning.schedules import LAMBDA2_SCHEDULES, lambda2
from pickcell_core.learning.style import STYLE_ON, shaped_reward, style_reward

FEATURE_DIM = 100
HIDDEN = 1024
CONV_CHANNELS = 32


@dataclass
class URSfOConfig(DQLConfig):
    """Deep Q-learning + the adversarial style reward from expert observations."""

    d_lr: float = 4e-4  # Adam learning rate of the discriminator
    gp_weight: float = 10.0  # gradient penalty weight on expert pairs
    lambda1: float = 1.0  # weight of the task reward f
    lambda2_schedule: str = "v1"  # v1: 0 -> peak, v2: peak -> 0, none: no style term
    lambda2_peak: float = 2.0  # the schedule's largest lambda2
    lambda2_horizon_steps: int = 180_000  # environment steps over which lambda2 changes
    style_on: str = "all"  # all: every transition earns the style term (the paper); success: only those with f > 0

    def validate(self) -> None:
        super().validate()
        if self.lambda2_schedule not in LAMBDA2_SCHEDULES:
            raise ValueError(f"lambda2_schedule must be one of {LAMBDA2_SCHEDULES}, got {self.lambda2_schedule!r}")
        if self.style_on not in STYLE_ON:
            raise ValueError(f"style_on must be one of {STYLE_ON}, got {self.style_on!r}")
        if self.d_lr <= 0 or self.gp_weight < 0 or self.lambda2_horizon_steps < 0:
            raise ValueError("d_lr must be > 0, gp_weight and lambda2_horizon_steps >= 0")


class Discriminator(nn.Module):
    """D(s, s'): a shared 4-conv encoder (32 channels, first stride 2) and trunk to 100
    features per frame, then an MLP (hidden 1024) on the pair -> one scalar."""

    def __init__(self, obs_size: int, in_channels: int = 3) -> None:
        super().__init__()
        self.obs_size, self.in_channels = obs_size, in_channels
        layers, ch = [], in_channels
        for i in range(4):
            layers += [nn.Conv2d(ch, CONV_CHANNELS, 3, stride=2 if i == 0 else 1), nn.ReLU()]
            ch = CONV_CHANNELS
        self.encoder = nn.Sequential(*layers, nn.Flatten())
        side = (obs_size - 3) // 2 + 1 - 6
        if side < 1:
            raise ValueError(f"obs_size {obs_size} is too small for the discriminator (at least 16)")
        self.trunk = nn.Sequential(nn.Linear(CONV_CHANNELS * side * side, FEATURE_DIM), nn.LayerNorm(FEATURE_DIM), nn.Tanh())
        self.head = nn.Sequential(nn.Linear(2 * FEATURE_DIM, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))

    def forward(self, x: torch.Tensor, next_x: torch.Tensor) -> torch.Tensor:
        """(B,) scores of (B, 3, H, W) float frame pairs."""
        features = self.trunk(self.encoder(torch.cat([x, next_x])))
        return self.head(torch.cat(features.chunk(2), dim=1)).squeeze(1)

    def shape(self) -> dict:
        """What a checkpoint must match to load into this network."""
        return {"obs_size": self.obs_size, "in_channels": self.in_channels, "feature_dim": FEATURE_DIM, "hidden": HIDDEN}


def load_discriminator(path, device: torch.device) -> Discriminator:
    """The discriminator of a URSfO checkpoint (its ``disc.`` tensors)."""
    tensors, meta = checkpoint.load(path, device)
    shape = meta.get("discriminator")
    if meta.get("algorithm") != "ursfo" or shape is None:
        raise checkpoint.CheckpointMismatchError(f"{path} is a {meta.get('algorithm')!r} checkpoint without a discriminator (need ursfo)")
    with checkpoint.restoring(path):
        disc = Discriminator(int(shape["obs_size"]), int(shape["in_channels"])).to(device)
        if disc.shape() != shape:
            raise checkpoint.CheckpointMismatchError(f"discriminator is {shape} in {path}, {disc.shape()} here")
        disc.load_state_dict({k[5:]: v for k, v in tensors.items() if k.startswith("disc.")})
    return disc.eval()


def score(disc: Discriminator, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """(B,) D(s, s') of (B, H, W, 3) uint8 frame pairs, without gradients."""
    device = next(disc.parameters()).device
    with torch.no_grad():
        return disc(to_input(torch.as_tensor(obs, device=device)), to_input(torch.as_tensor(next_obs, device=device))).cpu().numpy()


def lsgan_loss(d_expert: torch.Tensor, d_agent: torch.Tensor) -> torch.Tensor:
    """Least-squares GAN loss: 1/2 E[(D_expert - 1)^2] + 1/2 E[(D_agent + 1)^2]."""
    return 0.5 * (d_expert - 1.0).pow(2).mean() + 0.5 * (d_agent + 1.0).pow(2).mean()


def gradient_penalty(d: Discriminator, x: torch.Tensor, next_x: torch.Tensor) -> torch.Tensor:
    """1/2 E[||grad D(s, s')||^2] at the given (expert) pairs, the gradient taken with respect
    to both frames of the pair (zero-centred: D is pushed to be flat at the expert's data)."""
    x, next_x = x.detach().requires_grad_(True), next_x.detach().requires_grad_(True)
    grads = torch.autograd.grad(d(x, next_x).sum(), (x, next_x), create_graph=True)
    return 0.5 * torch.cat([g.flatten(1) for g in grads], dim=1).pow(2).sum(1).mean()


def discriminator_step(disc: Discriminator, optim: torch.optim.Optimizer, gp_weight: float, expert: tuple, agent: tuple) -> tuple:
    """One step of L_D on (s, s') float pairs of the expert and the agent; (L_D, its LSGAN and
    penalty terms, D on the expert pairs, D on the agent's)."""
    d_expert, d_agent = disc(*expert), disc(*agent)
    gan = lsgan_loss(d_expert, d_agent)
    gp = gradient_penalty(disc, *expert)
    d_loss = gan + gp_weight * gp
    optim.zero_grad(set_to_none=True)
    d_loss.backward()
    optim.step()
    return d_loss, gan, gp, d_expert, d_agent


class URSfO:
    """The URSfO learner: a DQL learner and a discriminator trained side by side."""

    algorithm = "ursfo"

    def __init__(self, cfg: URSfOConfig, obs_size: int, device: torch.device) -> None:
        cfg.validate()
        self.cfg, self.device = cfg, device
        self.dqn = DQL(cfg, device)
        self.dqn.algorithm = self.algorithm
        self.disc = Discriminator(obs_size).to(device)
        self.d_optim = torch.optim.Adam(self.disc.parameters(), lr=cfg.d_lr)
        self.expert_obs: np.ndarray | None = None
        self.expert_next: np.ndarray | None = None

    def set_expert(self, obs: np.ndarray, next_obs: np.ndarray) -> None:
        """The expert's (s, s') pairs (observations only) the discriminator learns from."""
        if len(obs) == 0 or obs.shape != next_obs.shape:
            raise ValueError(f"expert pairs must be two equal non-empty arrays, got {obs.shape} and {next_obs.shape}")
        self.expert_obs, self.expert_next = obs, next_obs

    # The DQN's acting and counters are the learner's.
    @property
    def policy(self):
        return self.dqn.policy

    @property
    def step(self) -> int:
        return self.dqn.step

    @step.setter
    def step(self, value: int) -> None:
        self.dqn.step = value

    def act(self, obs: np.ndarray, explore: bool = True, mask: np.ndarray | None = None) -> tuple[int, int]:
        return self.dqn.act(obs, explore, mask)

    def epsilon(self) -> float:
        return self.dqn.epsilon()

    def temperature(self) -> float:
        return self.dqn.temperature()

    def update_due(self) -> bool:
        return self.dqn.update_due()

    def learn(self, replay: ReplayBuffer) -> dict[str, float]:
        """One update on a replay minibatch and as many random expert pairs."""
        if self.expert_obs is None:
            raise RuntimeError("URSfO needs expert observations: call set_expert first")
        idx = self.dqn.rng.integers(0, len(self.expert_obs), self.cfg.batch_size)
        return self.update(replay.sample(self.cfg.batch_size), self.expert_obs[idx], self.expert_next[idx])

    def lambda2(self) -> float:
        """The style weight at the current environment step."""
        return lambda2(self.dqn.step, self.cfg.lambda2_schedule, self.cfg.lambda2_horizon_steps, self.cfg.lambda2_peak)

    def shaped_reward(self, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        """(r_tot, style term) of a minibatch with the current discriminator."""
        style = style_reward(score(self.disc, batch.obs, batch.next_obs))
        return shaped_reward(batch.reward, style, self.cfg.lambda1, self.lambda2(), self.cfg.style_on), style

    def update(self, batch: Batch, expert_obs: np.ndarray, expert_next: np.ndarray) -> dict[str, float]:
        """One discriminator step (expert pairs vs the batch's agent pairs), then one
        DQL step on the batch with r_tot from the updated discriminator."""
        d_loss, gan, gp, d_expert, d_agent = discriminator_step(
            self.disc,
            self.d_optim,
            self.cfg.gp_weight,
            (self._x(expert_obs), self._x(expert_next)),
            (self._x(batch.obs), self._x(batch.next_obs)),
        )

        reward, style = self.shaped_reward(batch)
        metrics = self.dqn.update(batch, reward)
        return metrics | {
            "d_loss": d_loss.item(),
            "d_gan": gan.item(),
            "d_gp": gp.item(),
            "d_expert": d_expert.mean().item(),
            "d_agent": d_agent.mean().item(),
            "style_mean": float(style.mean()),
            "lambda2": self.lambda2(),
        }

    def _x(self, obs: np.ndarray) -> torch.Tensor:
        return to_input(torch.as_tensor(obs, device=self.device))

    def actor_state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """What the policy and discriminator nodes load: Q network and discriminator only."""
        tensors, meta = self.dqn.actor_state()
        meta["discriminator"] = self.disc.shape()
        return tensors | {f"disc.{k}": v for k, v in self.disc.state_dict().items()}, meta

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and metadata of a checkpoint (the DQN's, the discriminator's, the schedule)."""
        tensors, meta = self.dqn.state()
        tensors |= {f"disc.{k}": v for k, v in self.disc.state_dict().items()}
        optim, groups = checkpoint.optimizer_tensors(self.d_optim, "optim.disc.")
        meta["config"] = asdict(self.cfg)
        meta["discriminator"] = self.disc.shape()
        meta["optim_groups"]["disc"] = groups
        meta["lambda2"] = self.lambda2()
        return tensors | optim, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Resume from a URSfO checkpoint of the same shapes."""
        if meta.get("discriminator") != self.disc.shape():
            raise checkpoint.CheckpointMismatchError(
                f"discriminator is {meta.get('discriminator')} in the checkpoint, {self.disc.shape()} here"
            )
        self.dqn.load_state(tensors, meta)
        self.disc.load_state_dict({k[5:]: v for k, v in tensors.items() if k.startswith("disc.")})
        checkpoint.load_optimizer(self.d_optim, tensors, "optim.disc.", meta["optim_groups"]["disc"])
