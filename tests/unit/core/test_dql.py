"""learning.dql: the Double-DQN and clipped double-Q targets, termination against truncation. Small networks and images: seconds."""

from __future__ import annotations

import math

import pytest
import torch
from frames import flat_frame
from torch import nn

from pickcell_core.learning.dql import DQL, DQLConfig, clipped_double_q_target, double_dqn_target
from pickcell_core.learning.replay import ReplayBuffer

CPU = torch.device("cpu")


class FixedQ(nn.Module):
    """A stand-in Q network with fixed outputs per sample (for a hand computation)."""

    def __init__(self, values: torch.Tensor) -> None:
        super().__init__()
        self.values = values

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.values


def test_double_dqn_target_selects_with_online_and_evaluates_with_target():
    # two samples, 1 x 3 maps
    online = FixedQ(torch.tensor([[[0.1, 0.9, 0.3]], [[0.8, 0.2, 0.1]]]))
    target = FixedQ(torch.tensor([[[5.0, 2.0, 7.0]], [[1.5, 9.0, 4.0]]]))
    reward, terminated = torch.tensor([1.0, 0.5]), torch.tensor([0.0, 1.0])
    y = double_dqn_target(online, target, reward, torch.zeros(2, 3, 1, 3), terminated, gamma=0.9)
    # sample 0: online argmax = pixel 1 -> target 2.0 -> 1 + 0.9 * 2.0; sample 1: terminated -> 0.5
    assert torch.allclose(y, torch.tensor([1.0 + 0.9 * 2.0, 0.5]))
    # plain DQN would have taken the target's own max (7.0): Double DQN must not
    assert not math.isclose(y[0].item(), 1.0 + 0.9 * 7.0)


def test_clipped_double_q_target_takes_the_best_pixel_of_the_smaller_critic():
    q1 = FixedQ(torch.tensor([[[4.0, 1.0, 6.0]], [[2.0, 8.0, 0.0]]]))
    q2 = FixedQ(torch.tensor([[[5.0, 9.0, 3.0]], [[3.0, 1.0, 7.0]]]))
    reward, terminated = torch.tensor([0.5, 1.0]), torch.tensor([0.0, 1.0])
    y = clipped_double_q_target(q1, q2, reward, torch.zeros(2, 3, 1, 3), terminated, gamma=0.5)
    # sample 0: min = (4, 1, 3) -> max 4 -> 0.5 + 0.5 * 4; sample 1 terminated: the reward alone
    assert torch.allclose(y, torch.tensor([0.5 + 0.5 * 4.0, 1.0]))
    # neither critic's own max (6 or 9), nor the max of one critic's arg-max valued by the other
    assert not any(math.isclose(y[0].item(), 0.5 + 0.5 * v) for v in (6.0, 9.0, 3.0))


def test_truncation_keeps_the_bootstrap_and_termination_cuts_it():
    cfg = DQLConfig(width=0.125, batch_size=2, seed_steps=0, critic="double_dqn", gamma=0.9, lr=1e-12)
    learner = DQL(cfg, CPU)
    replay = ReplayBuffer(10, (16, 16, 3), seed=0)
    replay.start_episode(flat_frame(0, 16))
    replay.add((1, 1), 0.0, flat_frame(50, 16), terminated=False, truncated=True)  # the attempt budget ran out
    replay.start_episode(flat_frame(100, 16))
    replay.add((2, 2), 0.0, flat_frame(150, 16), terminated=True)  # the wall is empty
    batch = replay.sample(64)
    assert set(batch.terminated[batch.obs[:, 0, 0, 0] == 0]) == {False}
    assert set(batch.terminated[batch.obs[:, 0, 0, 0] == 100]) == {True}
    with pytest.raises(RuntimeError, match="start_episode"):
        replay.add((0, 0), 0.0, flat_frame(1, 16), False)  # a truncated episode ends the frame chain too
    metrics = learner.update(batch)
    nxt = torch.as_tensor(batch.next_obs).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        v = learner.targets[0](nxt).flatten(1).gather(1, learner.critics[0](nxt).flatten(1).argmax(1, keepdim=True)).squeeze(1)
    expected = torch.where(torch.as_tensor(batch.terminated), 0.0, 0.9 * v)
    assert math.isclose(metrics["target_mean"], expected.mean().item(), rel_tol=1e-4, abs_tol=1e-6)
    assert expected[~torch.as_tensor(batch.terminated)].abs().min() > 0  # the truncated step does bootstrap
