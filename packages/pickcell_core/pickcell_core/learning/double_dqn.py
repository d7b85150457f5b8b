"""Double DQN over a per-pixel Q-map (paper Table 3), one-step targets.

The action is a pixel; Q(s, .) is the network's H x W output. The target selects the
next pixel with the online network and evaluates it with the target network:

    y = r + gamma * (1 - done) * Q_target(s', argmax_a Q_online(s', a))

and the loss is the mean squared TD error at the taken pixels. The target network
follows the online one by a soft update (tau). Exploration is epsilon-greedy with
epsilon falling linearly from ``epsilon_start`` to ``epsilon_end`` over
``epsilon_decay_steps`` environment steps; the first ``seed_steps`` picks are uniformly
random. One update every ``update_every`` environment steps. ``update`` takes the
rewards to learn from, so URSfO can pass its shaped reward for the same minibatch.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch.nn import functional as F

from pickcell_core.learning import checkpoint
from pickcell_core.learning.augment import augment_batch
from pickcell_core.learning.policy import QMapPolicy
from pickcell_core.learning.qmap import QMapNet, to_input
from pickcell_core.learning.replay import Batch, ReplayBuffer
from pickcell_core.learning.schedules import linear


@dataclass
class DQLConfig:
    """Double DQN with a target network over the pixel Q-map."""

    lr: float = 1e-4  # Adam learning rate
    gamma: float = 0.99  # discount
    tau: float = 0.02  # soft update of the target network per update
    batch_size: int = 16  # transitions per update
    replay_size: int = 200_000  # transitions kept
    seed_steps: int = 100  # uniformly random picks before the first update
    update_every: int = 2  # environment steps per update
    epsilon_start: float = 1.0  # exploration after the seed steps ...
    epsilon_end: float = 0.05  # ... falling linearly to this
    epsilon_decay_steps: int = 20_000  # over this many environment steps
    width: float = 1.0  # Q-map network width multiplier (1.0 = the paper's ResNet43-8s)
    augment: bool = False  # random rigid rotation + shift of s, a and s' together
    seed: int = 0  # seeds sampling, exploration and the network's initial weights

    def validate(self) -> None:
        """ValueError naming the first value out of range."""
        checks = {
            "lr": self.lr > 0,
            "gamma": 0.0 <= self.gamma <= 1.0,
            "tau": 0.0 < self.tau <= 1.0,
            "batch_size": self.batch_size >= 1,
            "replay_size": self.replay_size >= self.batch_size,
            "seed_steps": self.seed_steps >= 0,
            "update_every": self.update_every >= 1,
            "epsilon_start": 0.0 <= self.epsilon_start <= 1.0,
            "epsilon_end": 0.0 <= self.epsilon_end <= 1.0,
            "epsilon_decay_steps": self.epsilon_decay_steps >= 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)} is out of range")


def td_target(
    online: QMapNet, target: QMapNet, reward: torch.Tensor, next_x: torch.Tensor, done: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Double-DQN target: the online net picks the next pixel, the target net values it."""
    with torch.no_grad():
        best = online(next_x).flatten(1).argmax(1, keepdim=True)
        value = target(next_x).flatten(1).gather(1, best).squeeze(1)
        return reward + gamma * (1.0 - done) * value


class DoubleDQN:
    """The DQL learner: online and target Q-map networks."""

    algorithm = "dql"

    def __init__(self, cfg: DQLConfig, device: torch.device) -> None:
        cfg.validate()
        self.cfg, self.device = cfg, device
        torch.manual_seed(cfg.seed)
        self.policy = QMapPolicy(QMapNet(cfg.width), device)
        self.target = copy.deepcopy(self.policy.net).requires_grad_(False)
        self.optim = torch.optim.Adam(self.policy.net.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = 0  # environment steps seen
        self.updates = 0

    def epsilon(self) -> float:
        """Exploration now: 1 during the seed steps, then the linear schedule."""
        if self.step < self.cfg.seed_steps:
            return 1.0
        return linear(self.step - self.cfg.seed_steps, self.cfg.epsilon_start, self.cfg.epsilon_end, self.cfg.epsilon_decay_steps)

    def act(self, obs: np.ndarray, explore: bool = True) -> tuple[int, int]:
        """The pixel to pick: epsilon-greedy while training, greedy otherwise."""
        return self.policy.act(obs, self.epsilon() if explore else 0.0, self.rng)

    def update_due(self) -> bool:
        """True if an update follows the current environment step."""
        return self.step >= self.cfg.seed_steps and self.step % self.cfg.update_every == 0

    def learn(self, replay: ReplayBuffer) -> dict[str, float]:
        """One update on a minibatch sampled from ``replay``."""
        return self.update(replay.sample(self.cfg.batch_size))

    def update(self, batch: Batch, reward: np.ndarray | None = None) -> dict[str, float]:
        """One Adam step on a minibatch; ``reward`` (B,) overrides the stored task reward."""
        obs, action, next_obs = batch.obs, batch.action, batch.next_obs
        if self.cfg.augment:
            obs, action, next_obs = augment_batch(obs, action, self.rng, next_obs)
        dev = self.device
        x, next_x = to_input(torch.as_tensor(obs, device=dev)), to_input(torch.as_tensor(next_obs, device=dev))
        r = torch.as_tensor(batch.reward if reward is None else reward, device=dev, dtype=torch.float32)
        done = torch.as_tensor(batch.done, device=dev, dtype=torch.float32)
        index = torch.as_tensor(action[:, 0] * obs.shape[2] + action[:, 1], device=dev, dtype=torch.long).unsqueeze(1)

        y = td_target(self.policy.net, self.target, r, next_x, done, self.cfg.gamma)
        q = self.policy.net(x).flatten(1).gather(1, index).squeeze(1)
        loss = F.mse_loss(q, y)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        with torch.no_grad():
            for p_target, p in zip(self.target.parameters(), self.policy.net.parameters(), strict=True):
                p_target.lerp_(p, self.cfg.tau)
        self.updates += 1
        return {"td_loss": loss.item(), "q_mean": q.mean().item(), "target_mean": y.mean().item(), "reward_mean": r.mean().item()}

    def actor_state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """What a policy node loads: the online Q network, its shape, the step."""
        tensors = {f"qnet.{k}": v for k, v in self.policy.net.state_dict().items()}
        return tensors, {"algorithm": self.algorithm, "step": self.step, "network": self.policy.net.shape()}

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and metadata of a checkpoint (online, target, optimiser, counters)."""
        tensors = {f"qnet.{k}": v for k, v in self.policy.net.state_dict().items()}
        tensors |= {f"target.{k}": v for k, v in self.target.state_dict().items()}
        optim, groups = checkpoint.optimizer_tensors(self.optim, "optim.qnet.")
        meta = {
            "algorithm": self.algorithm,
            "step": self.step,
            "updates": self.updates,
            "config": asdict(self.cfg),
            "network": self.policy.net.shape(),
            "optim_groups": {"qnet": groups},
            "rng": self.rng.bit_generator.state,
        }
        return tensors | optim, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Resume from a checkpoint of this algorithm and network shape."""
        checkpoint.check_compatible(meta, self.algorithm, self.policy.net.shape())
        self.policy.net.load_state_dict({k[5:]: v for k, v in tensors.items() if k.startswith("qnet.")})
        self.target.load_state_dict({k[7:]: v for k, v in tensors.items() if k.startswith("target.")})
        checkpoint.load_optimizer(self.optim, tensors, "optim.qnet.", meta["optim_groups"]["qnet"])
        self.step, self.updates = int(meta["step"]), int(meta["updates"])
        self.rng.bit_generator.state = meta["rng"]
