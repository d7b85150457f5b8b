"""learning.ursfo: LSGAN loss, gradient penalty, the discriminator, the style reward, its checkpoint. Small networks and images: seconds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from torch import nn

from pickcell_core.learning import checkpoint
from pickcell_core.learning.replay import Batch
from pickcell_core.learning.style import shaped_reward
from pickcell_core.learning.ursfo import URSfO, URSfOConfig, gradient_penalty, lsgan_loss, style_reward

CPU = torch.device("cpu")


def test_lsgan_loss_on_a_tiny_example():
    loss = lsgan_loss(torch.tensor([1.0, 0.0]), torch.tensor([-1.0, 1.0]))
    # 1/2 mean((D_E - 1)^2) + 1/2 mean((D_pi + 1)^2) = 1/2 * (0 + 1) / 2 + 1/2 * (0 + 4) / 2
    assert math.isclose(loss.item(), 0.25 + 1.0)


class PairProduct(nn.Module):
    """D(s, s') = sum(s * s'): its gradient is (s', s), so the penalty depends on both frames."""

    def forward(self, x: torch.Tensor, next_x: torch.Tensor) -> torch.Tensor:
        return (x * next_x).flatten(1).sum(1)


def test_gradient_penalty_is_taken_at_the_real_pair():
    x = torch.tensor([[[[3.0]]]])
    next_x = torch.tensor([[[[4.0]]]])
    gp = gradient_penalty(PairProduct(), x, next_x)
    assert math.isclose(gp.item(), 0.5 * 5.0**2)  # zero-centred: 1/2 ||(4, 3)||^2
    twice = gradient_penalty(PairProduct(), x, x)  # the public simulator's bug: the current frame twice
    assert not math.isclose(twice.item(), gp.item())


def test_discriminator_loss_by_hand():
    """L_D = 1/2 E_E[(D - 1)^2] + 1/2 E_pi[(D + 1)^2] + (w / 2) E_E[||grad D||^2] on D = sum(s * s')."""
    d = PairProduct()
    ex, ex_next = torch.tensor([[[[1.0]]], [[[2.0]]]]), torch.tensor([[[[2.0]]], [[[0.5]]]])
    ag, ag_next = torch.tensor([[[[3.0]]]]), torch.tensor([[[[-1.0]]]])
    loss = lsgan_loss(d(ex, ex_next), d(ag, ag_next)) + 10.0 * gradient_penalty(d, ex, ex_next)
    # D_E = (2, 1), D_pi = -3; grads at the expert pairs: (2, 1) and (0.5, 2)
    by_hand = 0.5 * ((2 - 1) ** 2 + (1 - 1) ** 2) / 2 + 0.5 * (-3 + 1) ** 2 + 10 / 2 * ((4 + 1) + (0.25 + 4)) / 2
    assert math.isclose(loss.item(), by_hand, rel_tol=1e-6)


def test_style_reward():
    assert torch.allclose(style_reward(torch.tensor([1.0, -1.0, 3.0, 0.0])), torch.tensor([1.0, 0.0, 0.0, 0.75]))
    assert np.allclose(style_reward(np.array([1.0, -1.0, 3.0, 0.0])), [1.0, 0.0, 0.0, 0.75])  # the reward node's numpy path


def test_style_on_success_pays_the_style_term_only_where_the_task_reward_is_positive():
    f, style = np.array([0.98, 0.0, 0.5]), np.array([0.5, 0.9, 1.0])
    assert np.allclose(shaped_reward(f, style, 1.0, 2.0), [1.98, 1.8, 2.5])  # the paper's: every transition
    assert np.allclose(shaped_reward(f, style, 1.0, 2.0, "success"), [1.98, 0.0, 2.5])  # a failure earns nothing
    assert shaped_reward(0.0, 0.9, 1.0, 2.0, "success") == 0.0  # the reward node's float path
    with pytest.raises(ValueError, match="style_on must be one of"):
        shaped_reward(f, style, 1.0, 2.0, "failures")
    with pytest.raises(ValueError, match="style_on must be one of"):
        URSfOConfig(style_on="some").validate()


def test_ursfo_with_style_on_success_shapes_its_minibatch_so():
    a = URSfO(URSfOConfig(width=0.125, lambda2_horizon_steps=10, style_on="success"), 32, CPU)
    a.step = 10  # lambda2 at its peak, 2
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (2, 32, 32, 3), dtype=np.uint8)
    batch = Batch(frames, np.zeros((2, 2), np.int64), np.array([0.9, 0.0], np.float32), frames[::-1].copy(), np.zeros(2, bool))
    reward, style = a.shaped_reward(batch)
    assert np.allclose(reward, [0.9 + 2.0 * style[0], 0.0])


def test_ursfo_checkpoint_carries_the_discriminator(tmp_path):
    cfg = URSfOConfig(width=0.125, lambda2_horizon_steps=10)
    a = URSfO(cfg, 32, CPU)
    a.step = 5
    path = checkpoint.save(tmp_path / "u", *a.state())
    assert json.loads(path.with_suffix(".json").read_text())["lambda2"] == 1.0
    b = URSfO(cfg, 32, CPU)
    b.load_state(*checkpoint.load(path))
    assert b.step == 5 and b.lambda2() == 1.0
    assert all(torch.equal(p, q) for p, q in zip(a.disc.parameters(), b.disc.parameters(), strict=True))
    with pytest.raises(checkpoint.CheckpointMismatchError, match="discriminator"):
        URSfO(cfg, 48, CPU).load_state(*checkpoint.load(path))
