"""learning.checkpoint: round trips, refusals naming what differs, resume and pruning, metadata checks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from frames import flat_frame

from pickcell_core.learning import checkpoint
from pickcell_core.learning.bc import BC, BCConfig
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.learning.policy import QMapPolicy
from pickcell_core.learning.replay import ReplayBuffer

CPU = torch.device("cpu")


@pytest.mark.parametrize("critic", ["clipped_double_q", "double_dqn"])
def test_checkpoint_round_trip_resumes_exactly(tmp_path, critic):
    cfg = DQLConfig(width=0.125, batch_size=2, seed_steps=0, critic=critic)
    a = DQL(cfg, CPU)

    def replay() -> ReplayBuffer:
        memory = ReplayBuffer(10, (16, 16, 3), seed=1)
        memory.start_episode(flat_frame(0, 16))
        for v in range(1, 5):
            memory.add((v, v), 1.0, flat_frame(v * 20, 16), v == 4)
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
    obs = flat_frame(77, 16)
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
