"""BC end to end: expert bag -> `pickcell train bc` -> the `policy` node acting through the graph."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
import torch
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Image
from std_msgs.msg import String

from pickcell import discriminator_node, policy_node, trainer_node
from pickcell.graph import processes
from pickcell.images import image_array
from pickcell.qos import LATCHED, RESULTS, WEIGHTS_DATA
from pickcell.weights import weights_messages
from pickcell_core.data.bags import BagWriter, pickcell_typestore, read_messages
from pickcell_core.data.demos import demonstrations, episode_bags, expert_observations, expert_pairs
from pickcell_core.episode import run_episode
from pickcell_core.learning import checkpoint
from pickcell_core.learning.dql import DQL, DQLConfig
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED
from pickcell_core.learning.mask import observation_mask
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.ursfo import URSfO, URSfOConfig
from pickcell_core.sim.camera import Deprojector, observation_intrinsics
from pickcell_core.sim.cell import PickingCell
from pickcell_core.topics import COLOR_TOPIC, DEPTH_TOPIC
from pickcell_interfaces.msg import PickPoint, PickResult, Weights
from pickcell_interfaces.srv import ResetScene

from .conftest import BIN, check_parameter_sets, free_domain_id, lifecycle, spin_until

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


def test_bc_policy_node_through_the_graph_beats_random_by_far_on_an_unseen_scene(bc_checkpoint, tmp_path):
    """`pickcell up` with the BC checkpoint, its executor and policy managed: both brought to
    active by the command (get_state, as `ros2 lifecycle get` asks), then the episode."""
    seed, domain = EVAL_FIRST_SEED + 7, free_domain_id() + 4  # disjoint from the demonstration's seed 5
    up = ["up", "--policy", "learned", "--checkpoint", str(bc_checkpoint[0]), "--seed", str(seed), "--json", "--log-dir", str(tmp_path)]
    out, err = tmp_path / "up.out", tmp_path / "up.err"
    with open(out, "w") as stdout, open(err, "w") as stderr:
        cmd, env = [str(BIN / "pickcell"), *up, "--domain-id", str(domain)], processes.isolated_env(domain)
        proc = subprocess.Popen(cmd, stdout=stdout, stderr=stderr, env=env)
    alive = SimpleNamespace(check=lambda: proc.poll() is None or pytest.fail(f"pickcell up ended: {err.read_text()[-3000:]}"))
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    try:
        states = {}
        while set(states.values()) != {"active"}:  # each starts unconfigured; the command configures, then activates
            states = {node: lifecycle(probe, f"{NS}/{node}", graph=alive) for node in ("executor", "policy")}
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
    assert proc.wait(timeout=900) == 0, out.read_text()[-2000:] + err.read_text()[-3000:]
    learned = json.loads(out.read_text().strip().splitlines()[-1])
    cell = PickingCell()
    random = run_episode(cell, "random", seed, "side")
    cell.close()
    assert learned["seed"] == seed and learned["attempts"] >= 1
    # 42 against 10 here (AMD EPYC): a margin of 20 parcels, not just "more"
    assert learned["picked"] >= random["picked"] + 20, (learned["picked"], random["picked"])


def _stamp(msg) -> tuple[int, int]:
    """A message's header stamp, ordered."""
    return msg.header.stamp.sec, msg.header.stamp.nanosec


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
        refused = lambda: max(map(int, re.findall(r"weights data: (\d+) refused so far", log.read_text())), default=0)  # noqa: E731
        spin_until(probe, lambda: refused() >= 3, graph=g)  # (refusals are logged rate-limited, then counted in a summary)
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


def _dql_actor(folder: Path, obs_size: int, meta: dict | None = None) -> Path:
    """An untrained DQL actor checkpoint (width 0.25) as the trainer writes it, for ``obs_size`` px frames."""
    tensors, actor_meta = DQL(DQLConfig(width=0.25), torch.device("cpu")).actor_state()
    return checkpoint.save(folder / "actor", tensors, actor_meta | {"obs_size": obs_size} | (meta or {}))


def test_policy_node_with_the_workspace_mask_picks_only_inside_the_workspace_on_a_real_cell(tmp_path):
    """epsilon 1.0: every pick is a uniformly random pixel of its frame's mask (the node's, from
    the depth and the camera_info's intrinsics, 64 px; here recomputed with the core's camera
    model), none out of the workspace; only a frame with no pixel in the workspace (the parcels
    left all in its bottom 14 cm) is picked unmasked and refused. Unmasked, ~75 % of such picks
    are out of the workspace. A policy node given no mask takes its checkpoint's (as under
    `pickcell up --checkpoint`)."""
    domain = free_domain_id() + 23
    plain = _dql_actor(tmp_path / "plain", 64)  # no mask in its meta: only the parameter masks
    learned = _dql_actor(tmp_path / "learned", 64, {"mask": "workspace"})
    policy = ["-p", f"checkpoint:={plain}", "-p", "mask:=workspace", "-p", "epsilon:=1.0", "-p", "seed:=3"]
    node_args = {"camera": ["-p", "obs_size:=64"], "executor": ["-p", "state_rate_hz:=0.0"], "policy": policy}
    g = processes.Graph(cells=1, actor="policy", node_args=node_args, domain_id=domain, log_dir=tmp_path / "logs")
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    other_log = tmp_path / "other_policy.log"
    with open(other_log, "w") as out:  # in /other, no cell: it only starts
        cmd = [str(BIN / "policy"), "--ros-args", "-r", "__ns:=/other", "-p", f"checkpoint:={learned}"]
        other = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=processes.isolated_env(domain))
    try:
        g.start()
        results: list[PickResult] = []
        depths: dict[tuple[int, int], np.ndarray] = {}  # frame stamp -> depth, m
        probe.create_subscription(PickResult, f"{NS}/pick_result", results.append, RESULTS)

        def on_depth(msg: Image) -> None:
            depths[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = image_array(msg, "32FC1", 64)

        probe.create_subscription(Image, f"{NS}/{DEPTH_TOPIC}", on_depth, qos_profile_sensor_data)
        poses: dict[tuple[int, int], PoseStamped] = {}  # frame stamp -> the policy's pick pose
        posed = probe.create_subscription(PoseStamped, f"{NS}/policy/pick_pose", lambda m: poses.update({_stamp(m): m}), 100)
        reset = probe.create_client(ResetScene, f"{NS}/reset_scene")
        spin_until(
            probe,
            lambda: reset.service_is_ready() and probe.count_publishers(f"{NS}/{DEPTH_TOPIC}") >= 1 and posed.get_publisher_count() >= 1,
            graph=g,
        )
        future = reset.call_async(ResetScene.Request(seed=EVAL_FIRST_SEED + 11, mode="side"))
        spin_until(probe, lambda: future.done() and any(r.done for r in results), timeout_s=120.0, graph=g)
        masked, unmasked = [], []  # (outcome, in the mask) of the picks on frames with / without a pixel in the workspace
        for r in results:
            depth = depths.get((r.frame_stamp.sec, r.frame_stamp.nanosec))
            if depth is not None:
                mask = observation_mask(depth)
                (masked if mask.any() else unmasked).append((r.outcome, bool(mask[r.row, r.col])))
        assert len(masked) >= 20 and all(inside for _, inside in masked), masked
        assert PickResult.OUT_OF_WORKSPACE not in [outcome for outcome, _ in masked], masked
        assert all(outcome == PickResult.OUT_OF_WORKSPACE for outcome, _ in unmasked), unmasked
        # each pick also as a base-frame pose: the pixel's depth point (from tf_static, not the simulator)
        deproject = Deprojector(observation_intrinsics(64))
        for r in results:
            key = (r.frame_stamp.sec, r.frame_stamp.nanosec)
            if key in depths:
                spin_until(probe, lambda k=key: k in poses, 10, g)
                p = poses[key].pose.position
                assert np.allclose([p.x, p.y, p.z], deproject.pixel_xyz(r.row, r.col, float(depths[key][r.row, r.col])), atol=1e-4)
        assert "mask: workspace (its parameter)" in g.find(0, "policy").log_path.read_text()
        spin_until(probe, lambda: "mask: workspace (the checkpoint's)" in other_log.read_text(), graph=g)
    finally:
        other.terminate()
        other.wait(timeout=30)
        g.stop()
        probe.destroy_node()
        rclpy.try_shutdown()


def test_policy_node_refuses_to_start_without_a_usable_checkpoint_or_mask(tmp_path):
    walls = _dql_actor(tmp_path / "walls", 64, {"mask": "walls"})
    for args, message in (
        ([], "needs parameter 'checkpoint'"),
        (["-p", f"checkpoint:={tmp_path / 'nope.safetensors'}"], "does not exist"),
        (["-p", "mask:=walls"], "parameter 'mask' of node 'policy' is 'walls'; it must be one of ['', 'none', 'workspace']"),
        (["-p", f"checkpoint:={walls}"], "got 'walls' (the checkpoint's)"),
    ):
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
    args += ["--seed-steps", "6", "--lambda1", "0.5", "--lambda2", "v2", "--lambda2-horizon", "1000", "--checkpoint-every", "12"]
    args += ["--cells", "2"]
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
    for r in rewards:  # r_tot = lambda1 * f + lambda2 * style, lambda1 0.5 sent by the trainer, lambda2 near 2 early in v2
        assert r["total"] == pytest.approx(0.5 * r["task"] + 2.0 * r["style"], abs=0.1)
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


def test_bco_through_the_node_graph_two_cells_label_the_expert_frames_and_act_with_the_clone(bc_checkpoint, tmp_path):
    """`pickcell train bco` through the graph: the trainer learns the inverse model from two
    cells' transitions, labels the expert's frames (colour only) and the cells' policy nodes
    act with the cloned policy's weights."""
    args = ["train", "bco", "--expert-obs", str(bc_checkpoint[2]), "--steps", "24", "--width", "0.25", "--batch", "4"]
    args += ["--seed-steps", "6", "--relabel-every", "5", "--checkpoint-every", "12", "--cells", "2", "--mask", "workspace"]
    proc = _run([*args, "--out", str(tmp_path / "run"), "--log-dir", str(tmp_path / "logs")], 8)
    assert "bco:" in proc.stderr  # the trainer's progress bar
    out = tmp_path / "run"
    assert sorted(p.name for p in out.glob("step_*.json")) == ["step_00000012.json", "step_00000024.json"]
    meta = json.loads((out / "step_00000024.json").read_text())
    assert meta["algorithm"] == "bco" and meta["inverse"]["in_channels"] == 6 and meta["config"]["relabel_every"] == 5
    assert meta["mask"] == "workspace"  # as in-process training records it
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert any("inverse_examples" in r and "policy_loss" in r for r in rows if r["kind"] == "train")
    assert (out / "replay.safetensors").is_file()
    assert "loaded weights of step" in (tmp_path / "logs" / "cell_1_policy.log").read_text()
    for c in (0, 1):
        assert "mask: workspace (its parameter)" in (tmp_path / "logs" / f"cell_{c}_policy.log").read_text()


def test_a_played_bag_makes_a_lone_policy_node_choose_the_pixels_it_chose_live(bc_checkpoint, tmp_path):
    """`pickcell play` of a learned-policy episode bag -> a policy node with no executor and no
    simulator running publishes (policy/pick), for every frame a pick was made on live, that
    pick's pixel: the policy depends on the frames only, not on the simulator."""
    seed = EVAL_FIRST_SEED + 11
    up = ["up", "--policy", "learned", "--checkpoint", str(bc_checkpoint[0]), "--seed", str(seed), "--record", str(tmp_path / "bags")]
    _run([*up, "--log-dir", str(tmp_path / "up")], 35)
    (bag,) = (tmp_path / "bags").rglob("metadata.yaml")
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    live = {
        (m.frame_stamp.sec, m.frame_stamp.nanosec): (m.row, m.col) for _, _, m in read_messages(bag.parent, store, [f"{NS}/pick_result"])
    }
    assert len(live) >= 20
    domain = free_domain_id() + 36
    env = processes.isolated_env(domain)
    args = ["--ros-args", "-r", f"__ns:={NS}", "-p", f"checkpoint:={bc_checkpoint[0]}"]
    args += ["-p", "camera_node:=play", "-p", "executor_node:=play", "-p", "send_goals:=false"]
    with open(tmp_path / "policy.log", "w") as log:
        policy = subprocess.Popen([str(BIN / "policy"), *args], env=env, stdout=log, stderr=subprocess.STDOUT)
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    played: dict[tuple[int, int], tuple[int, int]] = {}
    probe.create_subscription(
        PickPoint, f"{NS}/policy/pick", lambda m: played.setdefault((m.header.stamp.sec, m.header.stamp.nanosec), (m.row, m.col)), 100
    )
    try:
        spin_until(probe, lambda: probe.count_subscribers(f"{NS}/camera/color/image_raw") >= 1)
        play = subprocess.Popen(
            [str(BIN / "pickcell"), "play", str(bag.parent), "--domain-id", str(domain), "--pace", "consumer"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        spin_until(probe, lambda: play.poll() is not None, timeout_s=600)
        out = play.stdout.read()
        assert play.returncode == 0, out[-3000:]
        spin_until(probe, lambda: live.keys() <= played.keys(), timeout_s=10)
        assert {k: played[k] for k in live} == live, out[-2000:]
        assert "0 frames unanswered" in out
        assert policy.poll() is None, (tmp_path / "policy.log").read_text()[-3000:]
    finally:
        policy.terminate()
        policy.wait(timeout=30)
        probe.destroy_node()
        rclpy.try_shutdown()
