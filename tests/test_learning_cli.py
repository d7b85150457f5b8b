"""`pickcell train` and `pickcell eval` refuse bad input with a clear message (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import torch

from pickcell_core.learning import checkpoint
from pickcell_core.learning.bc import BC, BCConfig
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED

PICKCELL = Path(sys.executable).with_name("pickcell")


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(PICKCELL), *args], capture_output=True, text=True, timeout=300)


def _bc_checkpoint(tmp_path: Path, seeds_used: list[int]) -> Path:
    tensors, meta = BC(BCConfig(width=0.25), torch.device("cpu")).state()
    return checkpoint.save(tmp_path / "step_00000000", tensors, meta | {"obs_size": 160, "seeds_used": seeds_used})


def test_ursfo_without_expert_observations_is_refused(tmp_path):
    proc = run("train", "ursfo", "--in-process", "--steps", "1", "--out", str(tmp_path))
    assert proc.returncode == 2 and "needs expert observations" in proc.stderr


def test_dql_with_expert_observations_is_refused(tmp_path):
    proc = run("train", "dql", "--in-process", "--steps", "1", "--expert-obs", str(tmp_path), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "expert observations are for ursfo" in proc.stderr


def test_bc_from_a_folder_without_bags_is_refused(tmp_path):
    proc = run("train", "bc", "--in-process", "--demos", str(tmp_path), "--steps", "1", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "no rosbag2 directory" in proc.stderr


def test_eval_refuses_seeds_the_checkpoint_was_trained_on(tmp_path):
    path = _bc_checkpoint(tmp_path, [0, EVAL_FIRST_SEED + 3])
    proc = run("eval", "--checkpoint", str(path), "--scenes", "5")
    assert proc.returncode == 2 and f"[{EVAL_FIRST_SEED + 3}] were used" in proc.stderr


def test_eval_refuses_a_checkpoint_of_another_algorithm_or_a_missing_one(tmp_path):
    path = _bc_checkpoint(tmp_path, [])
    meta = json.loads(path.with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps(meta | {"algorithm": "ppo"}))
    proc = run("eval", "--checkpoint", str(path), "--scenes", "1")
    assert proc.returncode == 2 and "ppo" in proc.stderr
    proc = run("eval", "--checkpoint", str(tmp_path / "nope.safetensors"), "--scenes", "1")
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_train_refuses_a_width_that_crashes_onednn(tmp_path):
    proc = run("train", "dql", "--in-process", "--steps", "1", "--width", "0.125", "--out", str(tmp_path))
    assert proc.returncode == 2 and "greater than or equal to 0.15" in proc.stderr


def test_preset_cpu_sets_the_learner_an_explicit_option_wins_and_eval_keeps_the_rule(tmp_path):
    out = tmp_path / "run"
    args = ["train", "dql", "--preset", "cpu", "--in-process", "--steps", "4", "--seed-steps", "2", "--batch", "2"]
    proc = run(*args, "--gamma", "0.7", "--failure", "keep", "--eval-every", "0", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((out / "step_00000004.json").read_text())
    assert meta["failure"] == "keep" and meta["obs_size"] == 64 and meta["critic"] == "double_dqn"
    assert meta["config"]["gamma"] == 0.7 and meta["config"]["lr"] == 5e-4 and meta["config"]["width"] == 0.25
    proc = run("eval", "--checkpoint", str(out / "step_00000004.safetensors"), "--scenes", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["failure"] == "keep" and result["per_scene"][0]["attempts"] == 42  # keep: the attempt budget
    assert {"picked_per_scene", "return_per_scene"} <= set(result)


def test_a_truncated_checkpoint_gives_one_line_naming_it_and_training_resumes_from_the_one_before(tmp_path):
    out = tmp_path / "run"
    args = ["train", "dql", "--preset", "cpu", "--in-process", "--seed-steps", "2", "--batch", "2", "--eval-every", "0"]
    first = run(*args, "--steps", "4", "--checkpoint-every", "1", "--keep-checkpoints", "2", "--out", str(out))
    assert first.returncode == 0, first.stderr
    assert [p.name for p in checkpoint.training_checkpoints(out)] == ["step_00000004.safetensors", "step_00000003.safetensors"]
    newest = out / "step_00000004.safetensors"
    newest.write_bytes(newest.read_bytes()[:1000])
    proc = run("eval", "--checkpoint", str(newest), "--scenes", "1")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    (error,) = [line for line in proc.stderr.splitlines() if not line.startswith("pybullet build time")]  # one line
    assert error.startswith(f"error: checkpoint {newest} cannot be read"), error
    again = run(*args, "--steps", "5", "--checkpoint-every", "1", "--keep-checkpoints", "2", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert f"skipped an unreadable checkpoint: checkpoint {newest} cannot be read" in again.stdout
    assert "resumed dql at step 3" in again.stdout
    assert [p.name for p in checkpoint.training_checkpoints(out)] == ["step_00000005.safetensors", "step_00000004.safetensors"]
    assert json.loads((out / "step_00000004.json").read_text())["step"] == 4  # written again, whole
