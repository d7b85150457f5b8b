"""Training beside hostile peers on its domain (issue 18): a twin of the cell's executor (a
second graph's, same name) sending results and end events no episode can have, an intruder
sending frames and camera_info on the cell's topics, and two rogue reset_scene servers on the
cell's own service name, one that refuses every reset and one that never answers. The run
must finish its steps, learn every episode's seed once, keep NaN out of every checkpoint, and
count what it refused. Also: candidate cells that do not answer like cells are dropped, and a
wait for cells that never come ends with a clear message."""

from __future__ import annotations

import json
import math
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from safetensors.numpy import load_file
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from pickcell.graph import processes
from pickcell.images import image_msg
from pickcell.qos import LATCHED, LATCHED_LAST, RESULTS
from pickcell_core.sim import constants as C
from pickcell_interfaces.msg import EpisodeEvent, PickResult
from pickcell_interfaces.srv import ResetScene

from .conftest import BIN, free_domain_id

pytestmark = pytest.mark.slow
STEPS = 126  # three episodes
SIZE_PX = 64


class Hostile:
    """The hostile peers, spun by a thread of their own until ``stop``."""

    def __init__(self, domain: int, ns: str = "/cell_0") -> None:
        self.context = rclpy.Context()
        processes.init_ros(domain, self.context)
        make = lambda name, node_ns="/": rclpy.create_node(name, namespace=node_ns, context=self.context)  # noqa: E731
        self.twin, self.intruder, self.refuser, self.silent = make("executor", ns), make("intruder"), make("refuser"), make("silent")
        self.results = self.twin.create_publisher(PickResult, f"{ns}/pick_result", RESULTS)
        self.events = self.twin.create_publisher(EpisodeEvent, f"{ns}/episode", LATCHED)
        self.frames = self.intruder.create_publisher(Image, f"{ns}/camera/color/image_raw", qos_profile_sensor_data)
        self.info = self.intruder.create_publisher(CameraInfo, f"{ns}/camera/color/camera_info", LATCHED_LAST)
        self.current: EpisodeEvent | None = None  # the real executor's newest STARTED: forged messages name it
        self.last_step = -1  # the step of the real executor's newest result of that episode
        self.intruder.create_subscription(EpisodeEvent, f"{ns}/episode", self.on_episode, LATCHED)
        self.intruder.create_subscription(PickResult, f"{ns}/pick_result", self.on_result, RESULTS)
        self.refuser.create_service(ResetScene, f"{ns}/reset_scene", self.refuse)
        self.silent.create_service(ResetScene, f"{ns}/reset_scene", self.refuse)  # never spun: never answers
        self.sent: dict[str, int] = {}
        self.running = True
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def on_episode(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.STARTED:
            self.current, self.last_step = msg, -1

    def on_result(self, msg: PickResult) -> None:
        real = msg.frame_stamp.sec != 0  # (forged results carry no frame stamp)
        if real and self.current is not None and (msg.episode, msg.seed) == (self.current.episode, self.current.seed):
            self.last_step = max(self.last_step, msg.step)

    @staticmethod
    def refuse(request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        response.success, response.message = False, "rogue: refused"
        return response

    def result(self, **fields) -> PickResult:
        """A result of the current episode, as the executor would send it but for ``fields``."""
        msg = PickResult(episode=self.current.episode, seed=self.current.seed, step=1, row=5, col=5, parcels_left=40)
        msg.outcome, msg.accuracy_error_m, msg.parcel_id = PickResult.NO_CONTACT, math.nan, -1
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    def volley(self, rng: np.random.Generator) -> None:
        """One of each hostile message."""
        forged = {
            "pixel": self.result(row=65535, col=65535),
            "parcels": self.result(parcels_left=65535),
            "emptied": self.result(step=self.last_step + 1, parcels_left=0),  # what the episode can have: the next step, the wall down
            "step": self.result(step=65535),
            "nan": self.result(outcome=PickResult.SUCCESS, task_reward=math.nan, accuracy_error_m=0.01, parcel_id=3),
            "inf": self.result(outcome=PickResult.SUCCESS, task_reward=math.inf, accuracy_error_m=0.01, parcel_id=3),
        }
        for name, msg in forged.items():
            self.results.publish(msg)
            self.sent[name] = self.sent.get(name, 0) + 1
        for attempts in (0, 65535, C.ATTEMPTS_PER_EPISODE):  # (the last: an end the episode can have)
            ev = EpisodeEvent(event=EpisodeEvent.ENDED, episode=self.current.episode, seed=self.current.seed, attempts=attempts)
            self.events.publish(ev)
        stamp = self.intruder.get_clock().now().to_msg()
        self.frames.publish(image_msg(rng.integers(0, 256, (SIZE_PX, SIZE_PX, 3), np.uint8), "rgb8", Header(stamp=stamp)))
        self.info.publish(CameraInfo(header=Header(stamp=stamp), height=32, width=32, k=[30.0, 0, 16, 0, 30.0, 16, 0, 0, 1]))
        self.sent["volleys"] = self.sent.get("volleys", 0) + 1

    def run(self) -> None:
        executor = SingleThreadedExecutor(context=self.context)
        for node in (self.twin, self.intruder, self.refuser):
            executor.add_node(node)
        rng, next_s = np.random.default_rng(0), time.monotonic()
        while self.running:
            executor.spin_once(timeout_sec=0.05)
            if self.current is not None and time.monotonic() >= next_s:
                self.volley(rng)
                next_s = time.monotonic() + 0.5

    def stop(self) -> None:
        self.running = False
        self.thread.join(timeout=10)
        for node in (self.twin, self.intruder, self.refuser, self.silent):
            node.destroy_node()
        self.context.try_shutdown()


def _story(logs: Path) -> str:
    """What the run's nodes said beside their refusals (for a failure's message)."""
    lines = []
    for log in sorted(logs.glob("*.log")):
        said = [line for line in log.read_text(errors="replace").splitlines() if line.startswith("[") and "refused" not in line]
        lines += [f"--- {log.name}", *said[-40:]]
    return "\n".join(lines)


def _finish(proc: subprocess.Popen, timeout_s: float, hostile: Hostile) -> str:
    """The run's stderr once it exits (killed after ``timeout_s``); the peers stopped either way."""
    try:
        return proc.communicate(timeout=timeout_s)[1]
    finally:
        hostile.stop()
        if proc.poll() is None:
            proc.kill()


def _train(tmp_path: Path, domain: int, *args: str) -> subprocess.Popen:
    cmd = [str(BIN / "pickcell"), "train", "dql", "--obs-size", str(SIZE_PX), "--width", "0.25", "--batch", "4", "--seed-steps", "42"]
    cmd += ["--out", str(tmp_path / "run"), "--log-dir", str(tmp_path / "logs"), "--domain-id", str(domain), *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_training_finishes_beside_hostile_peers_learning_each_episode_once_and_no_nan(tmp_path):
    domain = free_domain_id() + 28
    proc = _train(tmp_path, domain, "--steps", str(STEPS), "--checkpoint-every", "42", "--restarts", "0")
    hostile = Hostile(domain)
    err = _finish(proc, 600, hostile)
    assert proc.returncode == 0, err[-3000:]
    assert hostile.sent.get("volleys", 0) >= 20, hostile.sent  # the peers were at it the whole run
    out = tmp_path / "run"
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    seeds = [r["seed"] for r in rows if r["kind"] == "episode"]
    assert seeds == list(range(len(seeds))) and len(seeds) >= 2, (seeds, _story(tmp_path / "logs"))
    for path in sorted(out.glob("*.safetensors")):  # step_42, step_84, step_126 and the actor's weights
        for name, tensor in load_file(path).items():
            assert np.isfinite(tensor).all(), (path.name, name)
    (refused,) = [r for r in rows if r["kind"] == "refused"]
    print("refused:", json.dumps(refused, indent=1))
    ns = "/cell_0"
    for what in ("row/col", "parcels_left", "step", "task_reward"):  # the twin's results: right name, impossible fields
        assert refused.get(f"{ns}/executor: {ns}/pick_result {what}", 0) >= 10, what
    assert refused.get(f"{ns}/executor: {ns}/episode attempts", 0) >= 10  # its fake ends
    for topic in ("pick_result", "episode"):  # and what an episode can have, from another process than its executor
        assert refused.get(f"{ns}/executor: {ns}/{topic} publisher", 0) >= 10, topic
    for topic in ("camera/color/image_raw", "camera/color/camera_info"):  # the intruder's: the wrong publisher
        assert refused.get(f"/intruder: {ns}/{topic} publisher", 0) >= 10, topic
    trainer_log = (tmp_path / "logs" / "trainer.log").read_text()
    assert "refused /cell_0/pick_result from /cell_0/executor: pixel (65535, 65535)" in trainer_log


def test_cells_that_do_not_answer_like_cells_are_dropped_and_the_wait_for_cells_ends(tmp_path):
    """remote_cells 1 and no real cell: a bare reset_scene never counts, a look-alike (camera_info
    and episode from nodes named camera and executor, a policy listening) whose reset is refused
    by one server and never answered by another is dropped; the run ends after --cells-wait with
    one clear error and exit code 1, no traceback."""
    domain = free_domain_id() + 29
    hostile = Hostile(domain, "/fake/cell_3")
    bare = rclpy.create_node("bare", namespace="/rogue/cell_5", context=hostile.context)
    bare.create_service(ResetScene, "reset_scene", Hostile.refuse)
    camera = rclpy.create_node("camera", namespace="/fake/cell_3", context=hostile.context)
    camera.create_publisher(CameraInfo, "camera/color/camera_info", LATCHED_LAST).publish(CameraInfo(height=SIZE_PX, width=SIZE_PX))
    hostile.twin.create_publisher(EpisodeEvent, "/fake/cell_3/episode", LATCHED).publish(EpisodeEvent())
    policy = rclpy.create_node("policy", namespace="/fake/cell_3", context=hostile.context)  # so that the trainer resets it
    policy.create_subscription(Image, "camera/color/image_raw", lambda _: None, qos_profile_sensor_data)
    proc = _train(tmp_path, domain, "--cells", "0", "--remote-cells", "1", "--cells-wait", "25", "--steps", "10")
    err = _finish(proc, 240, hostile)
    log = (tmp_path / "logs" / "trainer.log").read_text()
    assert proc.returncode == 1, err[-3000:]
    assert "Traceback" not in err + log
    assert "gave up after 25 s: 0 of the 1 cells asked for answer like cells" in log, log[-3000:]
    assert "dropped /fake/cell_3 (it refused a reset" in log, log[-3000:]
    assert "/rogue/cell_5" not in log.split("gave up")[0]  # a bare reset_scene is not even a candidate
