"""Deep Q-learning over a per-pixel Q-map (paper Table 3), one-step targets.

The action is a pixel; Q(s, .) is the network's H x W output. Two critics, as chosen by
``critic``:

- ``clipped_double_q`` (the paper's public code, its DrQ agents): two Q networks and their
  target networks; the target takes the smaller of the two target values at the pixel
  where that minimum is largest, and both critics regress to it:

      y = f + gamma * (1 - terminated) * max_a min(Q1'(s', a), Q2'(s', a))
      L = (Q1(s, a) - y)^2 + (Q2(s, a) - y)^2

  The policy acts with min(Q1', Q2') (Boltzmann while training, arg-max when greedy).
- ``double_dqn`` (van Hasselt; the paper's text): one online and one target network,

      y = f + gamma * (1 - terminated) * Q'(s', argmax_a Q(s', a)),   L = (Q(s, a) - y)^2

  and the policy acts with the online network.

``terminated`` is 1 only where the step emptied the wall: an episode cut by the attempt
budget (truncated) still bootstraps. ``cut_unchanged`` also stops bootstrapping through a
transition that left the image as it was (as andyzeng/visual-pushing-grasping does; only a
``keep`` miss can). ``loss`` is the squared TD error (``mse``) or its Huber form. Targets
follow their networks by a soft update (tau) after every update.

Exploration (``exploration``): ``boltzmann`` draws the pixel from softmax(Q / temperature)
(the public code's, temperature 1), ``epsilon`` is epsilon-greedy with epsilon falling
linearly from ``epsilon_start`` to ``epsilon_end`` over ``epsilon_decay_steps``; the first
``seed_steps`` picks are uniformly random either way. One update every ``update_every``
environment steps. ``update`` takes the rewards to learn from, so URSfO can pass its
shaped reward for the same minibatch.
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
from pickcell_core.learning.presets import CRITICS, EXPLORATIONS, LOSSES
from pickcell_core.learning.qmap import QMapNet, to_input
from pickcell_core.learning.replay import Batch, ReplayBuffer
from pickcell_core.learning.schedules import linear


@dataclass
class DQLConfig:
    """Deep Q-learning over the pixel Q-map; defaults are the paper's (Table 3) and, where
    its text is silent, its public code's (critic, exploration)."""

    lr: float = 1e-4  # Adam learning rate
    gamma: float = 0.99  # discount
    tau: float = 0.02  # soft update of the target networks per update
    batch_size: int = 16  # transitions per update
    replay_size: int = 200_000  # transitions kept
    seed_steps: int = 100  # uniformly random picks before the first update
    update_every: int = 2  # environment steps per update
    critic: str = "clipped_double_q"  # or double_dqn
    exploration: str = "boltzmann"  # or epsilon
    temperature: float = 1.0  # boltzmann: softmax(Q / temperature)
    epsilon_start: float = 1.0  # epsilon: exploration after the seed steps ...
    epsilon_end: float = 0.05  # ... falling linearly to this
    epsilon_decay_steps: int = 20_000  # over this many environment steps
    loss: str = "mse"  # or huber
    cut_unchanged: bool = False  # no bootstrap through a transition that left the image unchanged
    width: float = 1.0  # Q-map network width multiplier (1.0 = the paper's ResNet43-8s)
    augment: bool = False  # random rigid rotation + shift of s, a and s' together
    seed: int = 0  # seeds sampling, exploration and the networks' initial weights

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
            "critic": self.critic in CRITICS,
            "exploration": self.exploration in EXPLORATIONS,
            "temperature": self.temperature > 0,
            "epsilon_start": 0.0 <= self.epsilon_start <= 1.0,
            "epsilon_end": 0.0 <= self.epsilon_end <= 1.0,
            "epsilon_decay_steps": self.epsilon_decay_steps >= 0,
            "loss": self.loss in LOSSES,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} is out of range")


def double_dqn_target(
    online: QMapNet, target: QMapNet, reward: torch.Tensor, next_x: torch.Tensor, terminated: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Double-DQN target: the online net picks the next pixel, the target net values it."""
    with torch.no_grad():
        best = online(next_x).flatten(1).argmax(1, keepdim=True)
        value = target(next_x).flatten(1).gather(1, best).squeeze(1)
        return reward + gamma * (1.0 - terminated) * value


def clipped_double_q_target(
    target1: QMapNet, target2: QMapNet, reward: torch.Tensor, next_x: torch.Tensor, terminated: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Clipped double-Q target: the best pixel of min(Q1', Q2'), valued by that minimum."""
    with torch.no_grad():
        value = torch.minimum(target1(next_x), target2(next_x)).flatten(1).amax(1)
        return reward + gamma * (1.0 - terminated) * value


class DQL:
    """The DQL learner: one or two Q-map critics and their target networks."""

    algorithm = "dql"

    def __init__(self, cfg: DQLConfig, device: torch.device) -> None:
        cfg.validate()
        self.cfg, self.device = cfg, device
        torch.manual_seed(cfg.seed)
        twin = cfg.critic == "clipped_double_q"
        self.critics = [QMapNet(cfg.width).to(device) for _ in range(2 if twin else 1)]
        self.targets = [copy.deepcopy(net).requires_grad_(False) for net in self.critics]
        # clipped double-Q acts with its target critics, Double DQN with its online network
        self.policy = QMapPolicy(self.targets[0], device, self.targets[1]) if twin else QMapPolicy(self.critics[0], device)
        self.optim = torch.optim.Adam([p for net in self.critics for p in net.parameters()], lr=cfg.lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = 0  # environment steps seen
        self.updates = 0

    def epsilon(self) -> float:
        """Probability of a uniformly random pixel now: 1 during the seed steps, then the
        linear schedule (epsilon exploration) or 0 (boltzmann)."""
        if self.step < self.cfg.seed_steps:
            return 1.0
        if self.cfg.exploration == "boltzmann":
            return 0.0
        return linear(self.step - self.cfg.seed_steps, self.cfg.epsilon_start, self.cfg.epsilon_end, self.cfg.epsilon_decay_steps)

    def temperature(self) -> float:
        """Boltzmann temperature of exploring picks (0: arg-max)."""
        return self.cfg.temperature if self.cfg.exploration == "boltzmann" else 0.0

    def act(self, obs: np.ndarray, explore: bool = True, mask: np.ndarray | None = None) -> tuple[int, int]:
        """The pixel to pick (within ``mask``, if given): exploring while training, greedy otherwise."""
        if not explore:
            return self.policy.act(obs, mask=mask)
        return self.policy.act(obs, self.epsilon(), self.rng, self.temperature(), mask=mask)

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
        dev, cfg = self.device, self.cfg
        x, next_x = to_input(torch.as_tensor(obs, device=dev)), to_input(torch.as_tensor(next_obs, device=dev))
        r = torch.as_tensor(batch.reward if reward is None else reward, device=dev, dtype=torch.float32)
        stop = batch.terminated | (np.all(obs == next_obs, axis=(1, 2, 3)) if cfg.cut_unchanged else False)
        stop_t = torch.as_tensor(stop, device=dev, dtype=torch.float32)
        index = torch.as_tensor(action[:, 0] * obs.shape[2] + action[:, 1], device=dev, dtype=torch.long).unsqueeze(1)

        if cfg.critic == "clipped_double_q":
            y = clipped_double_q_target(*self.targets, r, next_x, stop_t, cfg.gamma)
        else:
            y = double_dqn_target(self.critics[0], self.targets[0], r, next_x, stop_t, cfg.gamma)
        q_maps = [net(x).flatten(1) for net in self.critics]
        qs = [q_map.gather(1, index).squeeze(1) for q_map in q_maps]
        td = F.mse_loss if cfg.loss == "mse" else F.smooth_l1_loss
        loss = sum(td(q, y) for q in qs)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()
        with torch.no_grad():
            for target, net in zip(self.targets, self.critics, strict=True):
                for p_target, p in zip(target.parameters(), net.parameters(), strict=True):
                    p_target.lerp_(p, cfg.tau)
        self.updates += 1
        return {
            "td_loss": loss.item(),
            "q_taken": qs[0].mean().item(),  # Q at the pixels the agent took ...
            "q_max": q_maps[0].detach().amax(1).mean().item(),  # ... against the best of each map
            "target_mean": y.mean().item(),
            "reward_mean": r.mean().item(),
            "task_reward_mean": float(batch.reward.mean()),
            "terminated_rate": float(batch.terminated.mean()),
        }

    def _named_nets(self) -> list[tuple[str, QMapNet]]:
        """Every network with its checkpoint prefix: the acting ones as ``qnet.``/``qnet2.``
        (what a policy loads), the others as ``critic<i>.``/``target<i>.``."""
        acting = {id(net): prefix for prefix, net in zip(("qnet.", "qnet2."), self.policy.nets, strict=False)}
        named = [(f"critic{i}.", net) for i, net in enumerate(self.critics)] + [(f"target{i}.", t) for i, t in enumerate(self.targets)]
        return [(acting.get(id(net), prefix), net) for prefix, net in named]

    def actor_state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """What a policy node loads: the acting network(s) (``qnet.``, ``qnet2.``), shape, step."""
        tensors = {}
        for prefix, net in zip(("qnet.", "qnet2."), self.policy.nets, strict=False):
            tensors |= {f"{prefix}{k}": v for k, v in net.state_dict().items()}
        return tensors, {"algorithm": self.algorithm, "step": self.step, "network": self.policy.net.shape(), "critic": self.cfg.critic}

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors and metadata of a checkpoint: every network (the acting ones as a policy
        loads them), the optimiser, the counters and the random state."""
        _, meta = self.actor_state()
        tensors = {f"{prefix}{k}": v for prefix, net in self._named_nets() for k, v in net.state_dict().items()}
        optim, groups = checkpoint.optimizer_tensors(self.optim, "optim.qnet.")
        meta |= {"updates": self.updates, "config": asdict(self.cfg), "optim_groups": {"qnet": groups}, "rng": self.rng.bit_generator.state}
        return tensors | optim, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        """Resume from a checkpoint of this algorithm, critic and network shape."""
        checkpoint.check_compatible(meta, self.algorithm, self.policy.net.shape())
        if meta.get("critic") != self.cfg.critic:
            raise checkpoint.CheckpointMismatchError(f"critic is {meta.get('critic')!r} in the checkpoint, {self.cfg.critic!r} here")
        for prefix, net in self._named_nets():
            net.load_state_dict({k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)})
        checkpoint.load_optimizer(self.optim, tensors, "optim.qnet.", meta["optim_groups"]["qnet"])
        self.step, self.updates = int(meta["step"]), int(meta["updates"])
        self.rng.bit_generator.state = meta["rng"]
