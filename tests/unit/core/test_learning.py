"""pickcell_core.learning: network, Double-DQN and clipped double-Q targets, LSGAN + gradient
penalty, Boltzmann sampling, schedules, replay (termination vs truncation), checkpoints,
augmentation. Small networks and images so that it runs in seconds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from torch import nn

from pickcell_core.learning import checkpoint
from pickcell_core.learning.augment import augment
from pickcell_core.learning.bc import BC, BCConfig
from pickcell_core.learning.dql import DQL, DQLConfig, clipped_double_q_target, double_dqn_target
from pickcell_core.learning.policy import QMapPolicy, choose_pixel
from pickcell_core.learning.qmap import QMapNet
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.schedules import lambda2
from pickcell_core.learning.ursfo import URSfO, URSfOConfig, gradient_penalty, lsgan_loss, style_reward

CPU = torch.device("cpu")


def test_qmap_maps_an_image_to_one_value_per_pixel_and_every_layer_gets_a_gradient():
    torch.manual_seed(0)  # a random draw of this narrow net can leave a 1x1 conv with all-dead ReLUs on one input
    net = QMapNet(width=0.125)
    out = net(torch.rand(2, 3, 32, 48))
    assert out.shape == (2, 32, 48)
    out.square().mean().backward()
    convs = [m for m in net.modules() if isinstance(m, nn.Conv2d)]
    assert len(convs) == 57  # stem + 16 bottlenecks x 3 + 8 projections
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_full_width_network_has_the_papers_parameter_count():
    assert abs(sum(p.numel() for p in QMapNet(1.0).parameters()) - 9.8e6) < 0.05e6


def test_qmap_refuses_bad_input():
    net = QMapNet(width=0.125)
    with pytest.raises(ValueError, match="multiples of 8"):
        net(torch.rand(1, 3, 30, 32))
    with pytest.raises(ValueError, match="shape"):
        net(torch.rand(1, 4, 32, 32))
    with pytest.raises(ValueError, match="width"):
        QMapNet(width=0.0)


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
    replay.start_episode(_frame(0, 16))
    replay.add((1, 1), 0.0, _frame(50, 16), terminated=False, truncated=True)  # the attempt budget ran out
    replay.start_episode(_frame(100, 16))
    replay.add((2, 2), 0.0, _frame(150, 16), terminated=True)  # the wall is empty
    batch = replay.sample(64)
    assert set(batch.terminated[batch.obs[:, 0, 0, 0] == 0]) == {False}
    assert set(batch.terminated[batch.obs[:, 0, 0, 0] == 100]) == {True}
    with pytest.raises(RuntimeError, match="start_episode"):
        replay.add((0, 0), 0.0, _frame(1, 16), False)  # a truncated episode ends the frame chain too
    metrics = learner.update(batch)
    nxt = torch.as_tensor(batch.next_obs).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        v = learner.targets[0](nxt).flatten(1).gather(1, learner.critics[0](nxt).flatten(1).argmax(1, keepdim=True)).squeeze(1)
    expected = torch.where(torch.as_tensor(batch.terminated), 0.0, 0.9 * v)
    assert math.isclose(metrics["target_mean"], expected.mean().item(), rel_tol=1e-4, abs_tol=1e-6)
    assert expected[~torch.as_tensor(batch.terminated)].abs().min() > 0  # the truncated step does bootstrap


def test_boltzmann_sampling_follows_the_softmax_of_q():
    q = np.log(np.array([[1.0, 2.0, 4.0, 1.0]]))  # softmax: 1/8, 2/8, 4/8, 1/8
    rng = np.random.default_rng(1)
    draws = [choose_pixel(q, 0.0, 1.0, rng)[1] for _ in range(40_000)]  # frequencies within 6 standard errors
    freq = np.bincount(draws, minlength=4) / len(draws)
    assert np.allclose(freq, [1 / 8, 2 / 8, 4 / 8, 1 / 8], atol=0.015)
    hot = [choose_pixel(q, 0.0, 2.0, rng)[1] for _ in range(40_000)]  # T = 2: softmax(q / 2) ~ sqrt(1, 2, 4, 1)
    weights = np.sqrt([1.0, 2.0, 4.0, 1.0])
    assert np.allclose(np.bincount(hot, minlength=4) / len(hot), weights / weights.sum(), atol=0.015)
    assert choose_pixel(q, 0.0, 0.0, rng) == (0, 2)  # T = 0: the arg-max
    uniform = [choose_pixel(q, 1.0, 0.0, rng)[1] for _ in range(8000)]  # epsilon = 1: uniformly random
    assert np.allclose(np.bincount(uniform, minlength=4) / len(uniform), 0.25, atol=0.03)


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


def test_lambda2_schedules():
    assert [lambda2(t, "v1", 100) for t in (0, 50, 100, 500)] == [0.0, 1.0, 2.0, 2.0]
    assert [lambda2(t, "v2", 100) for t in (0, 50, 100, 500)] == [2.0, 1.0, 0.0, 0.0]
    assert lambda2(10, "none", 100) == 0.0
    with pytest.raises(ValueError, match="v1"):
        lambda2(0, "v3", 100)


def _frame(value: int, size: int = 8) -> np.ndarray:
    return np.full((size, size, 3), value, np.uint8)


def test_replay_keeps_next_state_equal_to_the_next_state_within_an_episode_never_across():
    replay = ReplayBuffer(100, (8, 8, 3), seed=0)
    value = 0
    for length in (3, 4):  # two episodes; frame values count up
        replay.start_episode(_frame(value))
        for t in range(length):
            value += 1
            replay.add((t, t), float(value), _frame(value), terminated=t == length - 1)
        value += 10  # the next episode starts on a frame no transition of this one ends on
    assert len(replay) == 7 and len(replay.frames) == 7 + 2  # each frame stored once
    batch = replay.sample(200)
    for s, s_next in zip(batch.obs[:, 0, 0, 0], batch.next_obs[:, 0, 0, 0], strict=True):
        assert s_next == s + 1  # consecutive frames of one episode
    assert set(batch.obs[:, 0, 0, 0]) == {0, 1, 2, 13, 14, 15, 16}
    with pytest.raises(RuntimeError, match="start_episode"):
        replay.add((0, 0), 0.0, _frame(1), False)  # after an episode's last step, a new episode must start


def test_replay_evicts_the_oldest_and_frees_their_frames():
    replay = ReplayBuffer(5, (8, 8, 3))
    replay.start_episode(_frame(0))
    for v in range(1, 13):
        replay.add((0, 0), 0.0, _frame(v), terminated=False)
    assert len(replay) == 5 and len(replay.frames) == 6
    assert set(replay.sample(100).obs[:, 0, 0, 0]) == {7, 8, 9, 10, 11}
    with pytest.raises(ValueError, match="uint8"):
        replay.add((0, 0), 0.0, np.zeros((8, 8, 3), np.float32), False)


@pytest.mark.parametrize("critic", ["clipped_double_q", "double_dqn"])
def test_checkpoint_round_trip_resumes_exactly(tmp_path, critic):
    cfg = DQLConfig(width=0.125, batch_size=2, seed_steps=0, critic=critic)
    a = DQL(cfg, CPU)

    def replay() -> ReplayBuffer:
        memory = ReplayBuffer(10, (16, 16, 3), seed=1)
        memory.start_episode(_frame(0, 16))
        for v in range(1, 5):
            memory.add((v, v), 1.0, _frame(v * 20, 16), v == 4)
        return memory

    a.learn(replay())
    a.step = 7
    path = checkpoint.save(tmp_path / "ck", *a.state())
    assert path.suffix == ".safetensors" and path.with_suffix(".json").is_file()
    assert not list(tmp_path.glob("*.tmp"))
    b = DQL(DQLConfig(width=0.125, batch_size=2, seed_steps=0, seed=99, critic=critic), CPU)
    b.load_state(*checkpoint.load(path))
    assert b.step == 7 and b.updates == 1
    for net_a, net_b in zip(a.critics + a.targets, b.critics + b.targets, strict=True):
        for (k, p), q in zip(net_a.state_dict().items(), net_b.state_dict().values(), strict=True):
            assert torch.equal(p, q), k
    ma, mb = a.learn(replay()), b.learn(replay())  # same optimiser state and weights
    assert ma == mb
    loaded = QMapPolicy.from_checkpoint(checkpoint.save(tmp_path / "now", *a.state()), CPU)
    assert loaded.net.width == 0.125 and len(loaded.nets) == len(a.policy.nets)  # clipped double-Q acts with both targets
    obs = _frame(77, 16)
    assert np.allclose(loaded.q_values(obs), a.policy.q_values(obs))
    other = "double_dqn" if critic == "clipped_double_q" else "clipped_double_q"
    with pytest.raises(checkpoint.CheckpointMismatchError, match="critic"):
        DQL(DQLConfig(width=0.125, critic=other), CPU).load_state(*checkpoint.load(path))


def test_checkpoint_of_another_shape_or_algorithm_is_refused_with_what_differs(tmp_path):
    path = checkpoint.save(tmp_path / "bc", *BC(BCConfig(width=0.125), CPU).state())
    with pytest.raises(checkpoint.CheckpointMismatchError, match=r"width is 0.125 in the checkpoint, 0.25 here"):
        BC(BCConfig(width=0.25), CPU).load_state(*checkpoint.load(path))
    with pytest.raises(checkpoint.CheckpointMismatchError, match=r"algorithm is 'bc', expected 'dql'"):
        DQL(DQLConfig(width=0.125), CPU).load_state(*checkpoint.load(path))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        checkpoint.load(tmp_path / "missing")
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algorithm"] == "bc" and meta["network"] == {"network": "resnet43_8s", "width": 0.125, "in_channels": 3}


def test_an_unreadable_checkpoint_is_refused_with_a_value_error_naming_it(tmp_path):
    """What a node's weights topic or a user may point at: truncated, random bytes, JSON that is
    not an object, a path too long for the file system. One ValueError each, nothing else."""
    from pickcell_core.learning.policy import QMapPolicy

    good = checkpoint.save(tmp_path / "good", *BC(BCConfig(width=0.125), CPU).state())
    cases = {}
    for name, tensors, meta in (
        ("truncated", good.read_bytes()[:500], None),
        ("random", np.random.default_rng(0).bytes(4096), None),
        ("meta_list", good.read_bytes(), "[]"),
        ("meta_bytes", good.read_bytes(), b"\xff\xfe\x00"),
    ):
        path = tmp_path / f"{name}.safetensors"
        path.write_bytes(tensors)
        sidecar = good.with_suffix(".json").read_text() if meta is None else meta
        (path.with_suffix(".json").write_bytes if isinstance(sidecar, bytes) else path.with_suffix(".json").write_text)(sidecar)
        cases[name] = path
    cases["too_long"] = tmp_path / ("x" * 100_000 + ".safetensors")
    for path in cases.values():
        with pytest.raises(checkpoint.CheckpointReadError, match=r"cannot be read|not a JSON object"):
            checkpoint.load(path)
        with pytest.raises(ValueError):
            QMapPolicy.from_checkpoint(path, CPU)
    assert checkpoint.load(good)[1]["algorithm"] == "bc"


def test_resume_skips_unreadable_checkpoints_naming_them_and_old_ones_are_pruned(tmp_path, capsys):
    from pickcell_core.learning.runlog import RunLog

    a = BC(BCConfig(width=0.125), CPU)
    log = RunLog(tmp_path, keep_checkpoints=3)
    for step in (1, 2, 3, 4):
        a.step = step
        log.save(a)
    log.close()
    kept = checkpoint.training_checkpoints(tmp_path)
    assert [p.name for p in kept] == ["step_00000004.safetensors", "step_00000003.safetensors", "step_00000002.safetensors"]
    assert not (tmp_path / "step_00000001.json").exists()
    kept[0].write_bytes(kept[0].read_bytes()[:300])  # truncated by a crash of the disk
    meta = json.loads(kept[1].with_suffix(".json").read_text())
    del meta["optim_groups"]  # readable, but not a whole checkpoint
    kept[1].with_suffix(".json").write_text(json.dumps(meta))
    b = BC(BCConfig(width=0.125), CPU)
    assert RunLog(tmp_path).resume(b)["step"] == 2 and b.step == 2
    out = capsys.readouterr().out
    assert "step_00000004.safetensors cannot be read" in out and "step_00000003.safetensors is malformed: KeyError" in out
    assert "resumed bc at step 2" in out and "the 2 newer one(s) cannot be read" in out
    kept[2].write_bytes(b"")
    with pytest.raises(checkpoint.CheckpointReadError, match="none of the 3 checkpoints"):
        RunLog(tmp_path).resume(BC(BCConfig(width=0.125), CPU))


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


def test_augmentation_moves_the_pixel_with_the_image():
    rng = np.random.default_rng(3)
    for _ in range(20):
        image = np.zeros((64, 64, 3), np.uint8)
        image[30:35, 20:25] = 255  # a 5 x 5 marker; the pick is its centre pixel
        moved, (r, c), _ = augment(image, (32, 22), rng)
        rows, cols = np.nonzero(moved[..., 0] > 127)
        assert abs(rows.mean() - r) <= 1.0 and abs(cols.mean() - c) <= 1.0


def test_bc_learns_to_point_at_a_marked_pixel():
    rng = np.random.default_rng(0)
    obs = np.zeros((8, 32, 32, 3), np.uint8)
    pixels = rng.integers(4, 28, (8, 2))
    for img, (r, c) in zip(obs, pixels, strict=True):
        img[r - 1 : r + 2, c - 1 : c + 2] = (255, 40, 40)
    learner = BC(BCConfig(width=0.25, lr=1e-3, batch_size=8), CPU)
    first = learner.update(obs, pixels)
    assert first["loss"] > 6.0  # ln(1024) = 6.9: no idea yet
    # Measured: 80-90 updates to loss < 1 with every pixel right (AVX-512 and AVX2, 1 and 2
    # threads), up to 150 on another CPU; the budget is 3x that, and the first such update ends it.
    for _ in range(450):
        last = learner.update(obs, pixels)
        if last["loss"] < 1.0 and last["pixel_accuracy"] == 1.0:
            break
    assert last["loss"] < 1.0 and last["pixel_accuracy"] == 1.0


def _record(episode: int, step: int, frame: int, parcels_left: int = 30, outcome: str = "success"):
    from pickcell_core.learning.transitions import PickRecord

    return PickRecord(episode, step, (frame, 0), (step, step), 1.0 if outcome == "success" else 0.0, outcome, parcels_left)


def test_transitions_pair_each_result_with_its_frame_and_the_next_one_in_order():
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=4)
    cell.add_result(_record(1, 0, 10))  # before the reset's answer: kept for episode 1
    cell.start(1)
    cell.add_frame((10, 0), _frame(10))
    assert cell.ready() == [] and cell.waiting_for_frame()  # s' not in yet
    cell.add_frame((11, 0), _frame(11))
    cell.add_result(_record(1, 1, 11))
    cell.add_result(_record(0, 5, 11))  # an older episode, never started here: dropped
    assert cell.waiting_for_frame() and not cell.complete(2)  # the episode's last result waits for its s'
    first, *rest = cell.ready()
    assert first.first and first.obs[0, 0, 0] == 10 and first.next_obs[0, 0, 0] == 11 and not rest
    for frame in (12, 13, 14):  # frame 10 falls out of the kept four
        cell.add_frame((frame, 0), _frame(frame))
    cell.add_result(_record(1, 2, 12, parcels_left=0))  # the wall is empty: terminal
    second, third = cell.ready()
    assert not second.first and second.obs[0, 0, 0] == 11 and second.next_obs[0, 0, 0] == 12
    assert third.terminated and not third.truncated and third.last and third.next_obs[0, 0, 0] == 13
    assert cell.complete(3)
    cell.add_result(_record(1, 3, 14))  # episode 1 again: the next episode may start before the learner is through
    assert not cell.complete(4) and not cell.complete(4, backlog=100)  # s' of its last result is not in: no backlog allows it
    assert cell.waiting_for_frame() and not cell.complete(5)  # (and an end that says 5 attempts waits for a fifth result)
    cell.add_frame((14, 5), _frame(14))
    assert cell.complete(4) and not cell.complete(4, backlog=0)  # one result still waits for the learner
    cell.start(2)
    (late,) = cell.ready()  # still learned from, after the reset, before episode 2's
    assert late.record.episode == 1 and not late.first
    cell.add_result(_record(2, 41, 13, parcels_left=5))  # the attempt budget with parcels left: truncated
    cell.add_result(_record(2, 0, 10))  # its frame is no longer kept: dropped, counted
    (cut,) = cell.ready()
    assert cut.first and cut.truncated and not cut.terminated and cut.next_obs[0, 0, 0] == 14
    assert cell.dropped == 1 and not cell.pending


def test_transitions_of_an_episode_wait_for_its_start_even_with_both_frames_in():
    """The cell can answer its first pick before the learner reads the reset's answer."""
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=8)
    cell.start(1)
    for frame in (10, 11, 12):
        cell.add_frame((frame, 0), _frame(frame))
    cell.add_result(_record(1, 0, 10, parcels_left=0))  # episode 1 ends
    assert [t.record.episode for t in cell.ready()] == [1]
    cell.add_result(_record(2, 0, 11))  # episode 2's first result, its reset's answer still on its way
    assert cell.ready() == [] and len(cell.pending) == 1 and cell.dropped == 0
    cell.start(2)
    (first,) = cell.ready()
    assert first.first and first.record.episode == 2 and first.obs[0, 0, 0] == 11 and first.next_obs[0, 0, 0] == 12
    assert cell.complete(1) and cell.dropped == 0


def test_a_given_up_episode_leaves_its_results_out_and_the_one_started_over_begins_a_new_stream():
    """The trainer gives an episode up when its cell's executor died: what of it the learner has
    not had is dropped; the episode started again (a new number) is its own replay stream."""
    from pickcell_core.learning.transitions import CellTransitions

    cell = CellTransitions(frames_kept=8)
    cell.start(1)
    for frame in (10, 11, 12):
        cell.add_frame((frame, 0), _frame(frame))
    cell.add_result(_record(1, 0, 10))
    cell.add_result(_record(1, 1, 11))
    (learned,) = cell.ready(limit=1)
    assert learned.first and len(cell.pending) == 1
    assert cell.drop(1) == 1 and cell.episode is None and not cell.pending and cell.dropped == 1
    cell.start(2)
    cell.add_result(_record(2, 0, 12))
    cell.add_frame((13, 0), _frame(13))
    (again,) = cell.ready()
    assert again.first and again.record.episode == 2 and again.obs[0, 0, 0] == 12
    assert cell.drop(7) == 0 and cell.episode == 2  # an episode it does not have: nothing changes


def test_checkpoint_metadata_is_checked_on_read_naming_the_field(tmp_path):
    """A sidecar with nulls, wrong types or out-of-range values is a CheckpointReadError naming
    the field, from load and from read_meta (which reads the sidecar alone)."""
    tensors, meta = BC(BCConfig(width=0.25), torch.device("cpu")).state()
    path = checkpoint.save(tmp_path / "step_00000001", tensors, meta | {"obs_size": 64, "seeds_used": [3], "failure": "keep"})
    assert checkpoint.read_meta(path)["obs_size"] == 64 and checkpoint.load(path)[1]["failure"] == "keep"
    sidecar = path.with_suffix(".json")
    good = json.loads(sidecar.read_text())
    bad = {
        "algorithm": {"algorithm": None},
        "step": {"step": -1},
        "obs_size": {"obs_size": 4},
        "failure": {"failure": "retry"},
        "seeds_used": {"seeds_used": [1, "2"]},
        "network": {"network": [1]},
        "network.width": {"network": good["network"] | {"width": math.inf}},
        "network.in_channels": {"network": good["network"] | {"in_channels": True}},
    }
    for field, change in bad.items():
        sidecar.write_text(json.dumps(good | change).replace("Infinity", "1e999"))
        for read in (checkpoint.read_meta, checkpoint.load):
            with pytest.raises(checkpoint.CheckpointReadError, match=rf"{sidecar}: {field} is "):
                read(path)
    sidecar.write_text(json.dumps(good))
    path.write_bytes(b"not tensors")  # read_meta reads no tensor; load does
    assert checkpoint.read_meta(path)["step"] == good["step"]
    with pytest.raises(checkpoint.CheckpointReadError, match="cannot be read"):
        checkpoint.load(path)
