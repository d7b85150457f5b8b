"""BC end to end: expert bag -> `pickcell train bc` -> the `policy` node acting through the graph."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import torch
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Image
from std_msgs.msg import String

from pickcell import discriminator_node, policy_node, processes, trainer_node
from pickcell.qos import LATCHED, WEIGHTS_DATA
from pickcell.weights import weights_messages
from pickcell_core.data.bags import BagWriter, pickcell_typestore
from pickcell_core.data.demos import COLOR_TOPIC, demonstrations, episode_bags, expert_observations, expert_pairs
from pickcell_core.episode import run_episode
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.ursfo import URSfO, URSfOConfig
from pickcell_core.sim.cell import PickingCell
from pickcell_interfaces.msg import Weights
from pickcell_interfaces.srv import ResetScene

from .conftest import BIN, check_parameter_sets, free_domain_id, spin_until

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
NS = "/cell_0"


def _run(args: list[str], domain_offset: int) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [str(BIN / "pickcell"), *args],
        capture_output=True,
        text=True,
        timeout=900,
        env=processes.isolated_env(free_domain_id() + domain_offset),
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def bc_checkpoint(tmp_path_factory):
    """A small BC policy (width 0.25, 100 updates of 8) trained on one recorded expert episode."""
    tmp = tmp_path_factory.mktemp("bc")
    _run(["record-expert", "--episodes", "1", "--seed", "5", "--out", str(tmp / "bags"), "--log-dir", str(tmp / "logs")], 3)
    train = ["train", "bc", "--demos", str(tmp / "bags"), "--steps", "100", "--batch", "8", "--lr", "1e-3", "--width", "0.25"]
    _run([*train, "--out", str(tmp / "run"), "--checkpoint-every", "50", "--in-process"], 3)
    return tmp / "run" / "step_00000100.safetensors", tmp / "run" / "step_00000050.safetensors", tmp / "bags"


def test_bc_policy_node_through_the_graph_beats_random_on_an_unseen_scene(bc_checkpoint, tmp_path):
    seed = EVAL_FIRST_SEED + 7  # disjoint from the demonstration's seed 5
    up = _run(
        ["up", "--policy", "learned", "--checkpoint", str(bc_checkpoint[0]), "--seed", str(seed), "--json", "--log-dir", str(tmp_path)], 4
    )
    learned = json.loads(up.stdout.strip().splitlines()[-1])
    cell = PickingCell()
    random = run_episode(cell, "random", seed, "side")
    cell.close()
    assert learned["seed"] == seed and learned["attempts"] >= 1
    assert learned["picked"] > random["picked"], (learned["picked"], random["picked"])


def _copy_checkpoint(src: Path, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for suffix in (".safetensors", ".json"):
        shutil.copyfile(src.with_suffix(suffix), (folder / src.name).with_suffix(suffix))
    return folder / src.name


def _bad_weights(folder: Path, outside: Path) -> list[str]:
    """Paths a hostile or broken trainer could announce: each must leave the old weights."""
    truncated = folder / "truncated.safetensors"
    truncated.write_bytes((folder / "step_00000100.safetensors").read_bytes()[:5000])
    shutil.copyfile(folder / "step_00000100.json", truncated.with_suffix(".json"))
    (folder / "garbage.safetensors").write_bytes(np.random.default_rng(0).bytes(4096))
    (folder / "garbage.json").write_text("{}")
    (folder / "list_meta.safetensors").write_bytes((folder / "step_00000100.safetensors").read_bytes())
    (folder / "list_meta.json").write_text("[]")
    with open(folder / "sparse.safetensors", "wb") as f:
        f.truncate(2 * 1024**3)  # 2 GB of holes
    (folder / "sparse.json").write_text("{}")
    return [
        str(folder / "missing.safetensors"),
        str(truncated),
        str(folder / "garbage.safetensors"),
        str(folder / "list_meta.safetensors"),
        str(folder / "sparse.safetensors"),
        str(folder / "step_00000100.json"),
        "/" + "a" * 100_000,
        "",
        str(outside),
        str(folder / ".." / outside.parent.name / outside.name),
    ]


def test_policy_node_publishes_its_q_map_and_takes_new_weights_without_a_restart(bc_checkpoint, tmp_path):
    domain = free_domain_id() + 5
    start = _copy_checkpoint(bc_checkpoint[1], tmp_path / "weights")
    _copy_checkpoint(bc_checkpoint[0], tmp_path / "weights")
    outside = _copy_checkpoint(bc_checkpoint[0], tmp_path / "elsewhere")
    bad = _bad_weights(tmp_path / "weights", outside)
    g = processes.Graph(cells=1, actor="policy", node_args={"policy": ["-p", f"checkpoint:={start}"]}, domain_id=domain, log_dir=tmp_path)
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    try:
        g.start()
        heat: list[Image] = []
        probe.create_subscription(Image, f"{NS}/policy/q_map", heat.append, qos_profile_sensor_data)
        weights = probe.create_publisher(String, f"{NS}/policy/weights", LATCHED)
        reset = probe.create_client(ResetScene, f"{NS}/reset_scene")
        spin_until(probe, reset.service_is_ready, graph=g)
        spin_until(probe, lambda: probe.count_subscribers(f"{NS}/policy/weights") >= 1, graph=g)
        future = reset.call_async(ResetScene.Request(seed=EVAL_FIRST_SEED + 8, mode="side"))
        spin_until(probe, lambda: future.done() and len(heat) >= 1, graph=g)
        q_map = heat[0]
        assert (q_map.height, q_map.width, q_map.encoding) == (160, 160, "rgb8")
        assert q_map.header.frame_id == "cell_0/camera_color_optical_frame"  # the cell's frame prefix
        assert np.frombuffer(bytes(q_map.data), np.uint8).std() > 0  # a map, not a blank image
        log = g.find(0, "policy").log_path
        for path in bad:
            weights.publish(String(data=path))
        spin_until(probe, lambda: log.read_text().count("kept the current weights") >= len(bad), graph=g)
        g.check()  # each bad path is logged; the node keeps running, on its old weights
        assert "loaded weights" not in log.read_text()
        assert log.read_text().count("outside the weights folder") == 2
        weights.publish(String(data=str(tmp_path / "weights" / "step_00000100.safetensors")))
        spin_until(probe, lambda: "loaded weights of step 100" in log.read_text(), graph=g)
        acted = len(heat)
        future = reset.call_async(ResetScene.Request(seed=EVAL_FIRST_SEED + 9, mode="side"))
        spin_until(probe, lambda: future.done() and len(heat) > acted, graph=g)  # still acting, on the new weights

        # weights as data over DDS: a wrong hash, a truncated content and a malformed chunk are refused
        data = probe.create_publisher(Weights, f"{NS}/policy/weights_data", WEIGHTS_DATA)
        spin_until(probe, lambda: data.get_subscription_count() >= 1, graph=g)
        wrong, cut, odd = (weights_messages(start, 50, Time()) for _ in range(3))
        for m in wrong:
            m.sha256 = "f" * 64
        cut[-1].data = bytes(cut[-1].data)[: len(cut[-1].data) // 2]
        odd[0].chunks = 0
        for m in (*wrong, *cut, odd[0]):
            data.publish(m)
        spin_until(probe, lambda: log.read_text().count("kept the current weights: policy/weights_data") >= 3, graph=g)
        assert "loaded weights of step 50" not in log.read_text()
        acted = len(heat)
        future = reset.call_async(ResetScene.Request(seed=EVAL_FIRST_SEED + 10, mode="side"))
        spin_until(probe, lambda: future.done() and len(heat) > acted, graph=g)  # acting, on the step-100 weights
        for m in weights_messages(start, 50, Time()):  # the step-50 weights, whole
            data.publish(m)
        spin_until(probe, lambda: "loaded weights of step 50 from policy/weights_data" in log.read_text(), graph=g)
        g.check()
        assert {p.name for p in policy_node.PARAMS} <= check_parameter_sets(probe, f"{NS}/policy", {"epsilon", "temperature", "seed"})
    finally:
        g.stop()
        probe.destroy_node()
        rclpy.try_shutdown()


def test_policy_node_refuses_to_start_without_a_usable_checkpoint(tmp_path):
    for args, message in (([], "needs parameter 'checkpoint'"), (["-p", f"checkpoint:={tmp_path / 'nope.safetensors'}"], "does not exist")):
        proc = subprocess.run(
            [str(BIN / "policy"), "--ros-args", *args],
            capture_output=True,
            text=True,
            timeout=60,
            env=processes.isolated_env(free_domain_id() + 6),
        )
        assert proc.returncode == 2 and message in proc.stderr, proc.stderr


def test_training_resumes_from_the_newest_checkpoint_after_a_kill(tmp_path):
    args = [str(BIN / "pickcell"), "train", "dql", "--in-process", "--steps", "60", "--obs-size", "32", "--width", "0.25"]
    args += ["--batch", "4", "--seed-steps", "8", "--eval-every", "0", "--checkpoint-every", "20", "--out", str(tmp_path)]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while not (tmp_path / "step_00000020.json").exists():  # written last, after the weights
            assert first.poll() is None, first.communicate()[1][-2000:]
            time.sleep(0.1)
    finally:
        first.kill()  # SIGKILL: no chance to clean up
        first.communicate()
    done_before = max(int(p.stem.split("_")[1]) for p in tmp_path.glob("step_*.json"))
    assert done_before < 60
    second = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    assert f"resumed dql at step {done_before}" in second.stdout
    meta = json.loads((tmp_path / "step_00000060.json").read_text())
    assert meta["step"] == 60 and meta["algorithm"] == "dql"
    steps = [json.loads(line)["step"] for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert max(steps) == 60 and min(s for s in steps if s > done_before) > done_before  # the run went on from there


def _colour_only_copy(bags: Path, out: Path) -> Path:
    """A copy of every episode bag under ``bags`` with the colour topic alone (same bytes)."""
    out.mkdir(parents=True)
    for bag in episode_bags(bags):
        writer = BagWriter(out / bag.name, pickcell_typestore([ROOT / "msgs_schema/pickcell_interfaces/msg"]))
        with Reader(bag) as reader:
            colour = [c for c in reader.connections if c.topic.endswith(COLOR_TOPIC)]
            for connection, stamp_ns, raw in reader.messages(connections=colour):
                writer.write(connection.topic, connection.msgtype, stamp_ns, raw)
        writer.close()
    return out


def _ursfo_after_updates(obs: np.ndarray, nxt: np.ndarray) -> URSfO:
    torch.manual_seed(0)
    learner = URSfO(URSfOConfig(width=0.25, batch_size=4, seed=0), 160, torch.device("cpu"))
    learner.set_expert(obs, nxt)
    replay = ReplayBuffer(64, (160, 160, 3), seed=0)
    replay.start_episode(obs[0])
    for t in range(8):
        replay.add((t, t), 0.5, nxt[t], terminated=False)
    for _ in range(2):
        learner.learn(replay)
    return learner


def test_ursfo_reads_only_observations_a_bag_without_the_action_topic_gives_the_same_result(bc_checkpoint, tmp_path):
    full = bc_checkpoint[2]
    stripped = _colour_only_copy(full, tmp_path / "colour_only")
    with Reader(episode_bags(stripped)[0]) as reader:
        assert {c.topic for c in reader.connections} == {f"{NS}/{COLOR_TOPIC}"}  # no pick_result, no pick points
    with pytest.raises(ValueError, match="no pick_result"):
        demonstrations(stripped)  # there are no actions in it to clone
    pairs_full, pairs_stripped = (expert_pairs(expert_observations(b)) for b in (full, stripped))
    assert len(pairs_full[0]) == 42
    for a, b in zip(pairs_full, pairs_stripped, strict=True):
        assert np.array_equal(a, b)
    a, b = (_ursfo_after_updates(*pairs) for pairs in (pairs_full, pairs_stripped))
    for p, q in zip(a.disc.parameters(), b.disc.parameters(), strict=True):
        assert torch.equal(p, q)
    for p, q in zip(a.policy.net.parameters(), b.policy.net.parameters(), strict=True):
        assert torch.equal(p, q)


@pytest.fixture(scope="module")
def ursfo_run(bc_checkpoint, tmp_path_factory):
    """A short ursfo run through the node graph (2 cells): its output folder, its log folder and the process."""
    tmp = tmp_path_factory.mktemp("ursfo")
    args = ["train", "ursfo", "--expert-obs", str(bc_checkpoint[2]), "--steps", "24", "--width", "0.25", "--batch", "4"]
    args += ["--seed-steps", "6", "--lambda2", "v2", "--lambda2-horizon", "1000", "--checkpoint-every", "12", "--cells", "2"]
    return tmp / "run", tmp / "logs", _run([*args, "--out", str(tmp / "run"), "--log-dir", str(tmp / "logs")], 7)


def test_ursfo_through_the_node_graph_trainer_policy_reward_and_discriminator(ursfo_run):
    out, logs, proc = ursfo_run
    assert "ursfo:" in proc.stderr  # the trainer's progress bar
    assert sorted(p.name for p in out.glob("step_*.json")) == ["step_00000012.json", "step_00000024.json"]
    meta = json.loads((out / "step_00000024.json").read_text())
    assert meta["algorithm"] == "ursfo" and meta["discriminator"]["obs_size"] == 160
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    rewards = [r for r in rows if r["kind"] == "reward"]
    assert len(rewards) >= 12  # the trainer asked the cells' reward nodes (the last answers may come after it stops)
    assert any(r["style"] > 0.0 for r in rewards)  # ... which asked the discriminator node
    for r in rewards:  # r_tot = lambda1 * f + lambda2 * style, lambda2 near 2 early in v2
        assert r["total"] == pytest.approx(r["task"] + 2.0 * r["style"], abs=0.1)
    assert {"trainer.log", "discriminator.log", "cell_0_policy.log", "cell_1_policy.log"} <= {p.name for p in logs.iterdir()}
    assert "loaded weights of step" in (logs / "cell_1_policy.log").read_text()


def test_every_parameter_of_the_trainer_and_the_discriminator_is_fixed_at_start_up(ursfo_run, tmp_path):
    """`ros2 param set` of each declared parameter is refused (read-only): neither node applies one while it runs."""
    domain = free_domain_id() + 9
    g = processes.Graph(cells=0, actor="expert", domain_id=domain, log_dir=tmp_path / "logs")
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    try:
        trainer = ["-p", "algorithm:=dql", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "width:=0.25", "-p", "device:=cpu"]
        g.spawn(None, "trainer", trainer)
        g.spawn(None, "discriminator", ["-p", f"checkpoint:={ursfo_run[0] / 'step_00000024.safetensors'}"])
        assert {p.name for p in trainer_node.PARAMS} <= check_parameter_sets(probe, "/trainer", set())
        assert {p.name for p in discriminator_node.PARAMS} <= check_parameter_sets(probe, "/discriminator", set())
        g.check()  # both alive
    finally:
        g.stop()
        probe.destroy_node()
        rclpy.try_shutdown()
