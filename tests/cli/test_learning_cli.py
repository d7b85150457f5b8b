"""`pickcell train`, `pickcell eval` and `pickcell up --checkpoint` refuse bad input (options,
output folders, checkpoints) with a clear message (exit 2) before any work starts."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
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


def test_options_of_another_learner_are_refused(tmp_path):
    """bco takes no Q-learning option, dql/ursfo no BCO one, bco needs expert observations."""
    proc = run("train", "bco", "--in-process", "--steps", "1", "--out", str(tmp_path / "a"))
    assert proc.returncode == 2 and "bco needs expert observations" in proc.stderr
    proc = run("train", "bco", "--in-process", "--expert-obs", str(tmp_path), "--gamma", "0.9", "--out", str(tmp_path / "b"))
    assert proc.returncode == 2 and "--gamma is not an option of bco" in proc.stderr
    proc = run("train", "dql", "--in-process", "--steps", "1", "--inverse-from", "all", "--out", str(tmp_path / "c"))
    assert proc.returncode == 2 and "--inverse-from is not an option of dql" in proc.stderr
    proc = run("train", "dql", "--in-process", "--steps", "1", "--expert-episodes", "2", "--out", str(tmp_path / "d"))
    assert proc.returncode == 2 and "--expert-episodes goes with --expert-obs" in proc.stderr
    proc = run("train", "dql", "--in-process", "--steps", "1", "--lambda1", "0.5", "--out", str(tmp_path / "e"))
    assert proc.returncode == 2 and "--lambda1 weighs the task reward" in proc.stderr and "not an option of dql" in proc.stderr


def test_the_workspace_mask_with_remote_cells_is_refused_before_any_node_starts(tmp_path):
    """The trainer sets the policy nodes' mask of its own cells only: `pickcell cells` on another host starts its policies unmasked."""
    args = ["train", "dql", "--mask", "workspace", "--remote-cells", "1", "--cells", "0", "--steps", "1"]
    proc = run(*args, "--out", str(tmp_path / "run"), "--log-dir", str(tmp_path / "logs"))
    assert "--mask workspace goes with --cells only" in _one_error_line(proc)
    assert not (tmp_path / "logs").exists()  # no node started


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


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    """The only line of a refusal (stderr, less pybullet's banner): exit 2, 'error: ...', no traceback."""
    lines = [line for line in proc.stderr.splitlines() if line.strip() and not line.startswith("pybullet build time")]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder that root cannot write either: a read-only tmpfs, else an immutable folder."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)], capture_output=True).returncode == 0:
        yield folder
        subprocess.run(["umount", str(folder)], check=True)
    elif shutil.which("chattr") and subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0:
        yield folder
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    else:
        pytest.skip("neither a read-only mount nor chattr +i is allowed here")


def test_out_problems_are_one_line_errors_before_any_work(tmp_path, read_only_folder):
    """--out on a file, below a file, on a read-only folder, on another algorithm's checkpoints."""
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    proc = run("train", "dql", "--in-process", "--steps", "1", "--out", str(a_file))
    assert f"--out {a_file} is a file, not a folder" in _one_error_line(proc) and a_file.read_text() == "mine"
    proc = run("train", "bc", "--demos", str(tmp_path), "--out", str(a_file / "run"))
    assert f"--out {a_file / 'run'} cannot be written: Not a directory" in _one_error_line(proc)
    with pytest.raises(OSError):  # (root cannot write there either)
        (read_only_folder / "probe").write_text("x")
    proc = run("train", "ursfo", "--steps", "1", "--out", str(read_only_folder / "run"))
    assert f"--out {read_only_folder / 'run'} cannot be written" in _one_error_line(proc)
    proc = run("record-expert", "--out", str(read_only_folder))
    assert f"--out {read_only_folder} cannot be written" in _one_error_line(proc)
    _bc_checkpoint(tmp_path / "bc_run", [])
    proc = run("train", "dql", "--in-process", "--steps", "1", "--out", str(tmp_path / "bc_run"))
    assert "holds 'bc' checkpoints (step_00000000.safetensors): a dql run resumes only its own" in _one_error_line(proc)


def test_checkpoint_problems_are_one_line_errors_naming_the_field_before_any_node_starts(tmp_path):
    """eval and up --checkpoint on sidecars with nulls, another algorithm, other frames; a file
    that is not a checkpoint."""
    path = _bc_checkpoint(tmp_path, [])
    sidecar = path.with_suffix(".json")
    meta = json.loads(sidecar.read_text())
    sidecar.write_text(json.dumps(meta | {"obs_size": None}))
    proc = run("eval", "--checkpoint", str(path), "--scenes", "1")
    assert f"checkpoint metadata {sidecar}: obs_size is null, not an integer 16..1024" in _one_error_line(proc)
    proc = run("up", "--policy", "learned", "--checkpoint", str(path))
    assert "obs_size is null" in _one_error_line(proc)
    sidecar.write_text(json.dumps(meta | {"network": meta["network"] | {"width": None}}))
    proc = run("eval", "--checkpoint", str(path), "--scenes", "1")
    assert "network.width is null, not a positive number" in _one_error_line(proc)
    sidecar.write_text(json.dumps(meta | {"algorithm": "ppo"}))
    proc = run("up", "--policy", "learned", "--checkpoint", str(path))
    assert "its algorithm is 'ppo', not one of bc, dql, ursfo, bco" in _one_error_line(proc)
    sidecar.write_text(json.dumps(meta | {"obs_size": 64}))
    proc = run("up", "--policy", "learned", "--checkpoint", str(path))
    assert "was trained on 64 px frames, the cameras here give 160 px" in _one_error_line(proc)
    notes = tmp_path / "notes.txt"
    notes.write_text("not a checkpoint")
    proc = run("up", "--policy", "learned", "--checkpoint", str(notes))
    assert "does not exist" in _one_error_line(proc)
