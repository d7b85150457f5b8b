"""trainer: learns a pick policy from the cells of the node graph (dql, ursfo, bco) or
from demonstration bags (bc).

dql / ursfo / bco: resets each cell to episodes of seeds first_seed, first_seed + 1, ...
(with ``remote_cells``, also the cells of other commands or hosts), pairs every pick result
with its frame and the next one into a transition, and feeds it to the core's ``RLRun``; the
cells' policy nodes act with its newest weights and schedules. Nothing the cells send is
trusted: each message is checked against its sender and its episode, refusals counted.
bc: trains on the bags in ``demos``, announcing each checkpoint on ``policy/weights``.
The whole story, and which module holds which part: docs/trainer.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from rclpy.executors import Executor, ShutdownException, TimeoutException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from tqdm import tqdm

from pickcell import runtime
from pickcell.conversions import OUTCOME_NAMES, check_stamp
from pickcell.diagnostics import Diagnostics
from pickcell.images import compressed_array, received_image
from pickcell.params import ParameterError, declare_all
from pickcell.qos import LATCHED
from pickcell.qos_watch import GraphWarnings
from pickcell.senders import Publishers, SenderExecutor, participant
from pickcell.trainer_bc import run_bc
from pickcell.trainer_cells import FIND_CELLS_S, CellLinks, CellRoster
from pickcell.trainer_episodes import EpisodeDriver
from pickcell.trainer_params import PARAMS, own_batch
from pickcell.trainer_weights import WeightsOut
from pickcell.weights import key_param
from pickcell_core.learning.cell_start import CellWait
from pickcell_core.learning.cell_stream import CellStream
from pickcell_core.learning.cell_turns import CellTurns
from pickcell_core.learning.device import resolve_device, seed_everything, set_threads
from pickcell_core.learning.seed_queue import SeedQueue
from pickcell_core.learning.train import RLRun, make_rl_learner
from pickcell_core.learning.transitions import FRAMES_KEPT, PickRecord, Transition, record_refusal
from pickcell_core.refusals import Refusal, Refusals
from pickcell_interfaces.msg import PickResult, Weights

# A wait that returns at once does not see a subscription ready again right after a take
# (the middleware re-arms it a moment later): the learner polls this long before an update.
POLL_S = 0.002


class TrainerNode(CellRoster, EpisodeDriver, WeightsOut, GraphWarnings):
    """Runs dql/ursfo/bco over the cells of the graph, or bc over bags."""

    def __init__(self) -> None:
        super().__init__("trainer")
        p = self.p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.out_dir = Path(p["out_dir"])
        seed_everything(p["seed"])
        set_threads(p["torch_threads"])
        self.threads = torch.get_num_threads()
        self.device = resolve_device(p["device"])
        if p["algorithm"] == "bc":
            self.weights_pub = self.create_publisher(String, "policy/weights", LATCHED)
            runtime.steady_timer(self, 0.0, self.run_bc)
            return
        try:
            expert_obs = Path(p["expert_obs"]) if p["expert_obs"] else None
            self.learner = make_rl_learner(p["algorithm"], own_batch(p), p["obs_size"], self.device, expert_obs)
            self.run = RLRun(self.learner, self.out_dir, p["checkpoint_every"], p["obs_size"], self.meta, p["keep_checkpoints"])
        except (FileNotFoundError, ValueError) as err:  # a checkpoint that cannot be read or does not fit is a ValueError
            raise ParameterError(f"node '{self.get_name()}': {err}") from err
        self.seeds = SeedQueue(p["first_seed"], self.run.episodes)  # the seeds of the episodes to start, and those to redo
        if p["remote_cells"] and p["weights_transport"] != "data":
            raise ParameterError("remote_cells needs weights_transport 'data': a cell on another host cannot read this host's files")
        if not p["cells"] + p["remote_cells"]:
            raise ParameterError("there is no cell to learn from: cells and remote_cells are both 0")
        self.frames_qos = QoSProfile(depth=FRAMES_KEPT, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.cells: list[CellStream] = []  # each cell's episodes and transitions ...
        self.links: list[CellLinks] = []  # ... and its ROS handles, by the same index
        self.weights_messages: list[Weights] = []  # (weights_transport data) the newest content's chunks, for cells that join
        self.weights_key = key_param(p["weights_key"])  # (weights_transport data) signs them
        self.weights_path: Path | None = None
        self.disc_weights_pub = self.create_publisher(String, "/discriminator/weights", LATCHED)
        self.begun = False  # an episode was started (remote_cells: once that many cells were there)
        self.wrong_cameras: set[int] = set()  # cells whose camera_info is not of obs_size
        self.turns = CellTurns()  # the cell whose transition goes first next time (see ``spin``)
        self.refusals = Refusals()  # what peers sent that was refused, by sender and field
        self.senders = Publishers(self)  # the node of each publisher GID
        self.dropped_ns: dict[str, float] = {}  # candidate cells dropped -> when (monotonic)
        self.wait = CellWait(p["cells"] + p["remote_cells"], p["cells_wait_s"], time.monotonic())  # cells_wait_s
        self.exit_code: int | None = None  # set by a callback that must stop the run
        self.bar = tqdm(total=p["steps"], initial=self.learner.step, unit="step", desc=p["algorithm"])
        self.publish_weights()
        for c in range(p["cells"]):
            self.add_cell(f"/cell_{c}")
        if p["remote_cells"]:
            runtime.steady_timer(self, FIND_CELLS_S, self.find_cells)
        runtime.steady_timer(self, 0.05, self.drive)

    def run_bc(self) -> None:
        """bc (``trainer_bc``), each checkpoint's path announced on policy/weights."""
        announce = self.weights_pub.publish
        run_bc(self.p, self.out_dir, self.device, lambda path: announce(String(data=str(path.resolve()))), self.get_logger())

    def meta(self) -> dict:
        """What the checkpoints carry besides the learner's state."""
        p = self.p
        return {"obs_size": p["obs_size"], "mode": p["mode"], "failure": p["failure"], "mask": p["mask"], "seeds_used": self.seeds.used()}

    def refuse(self, topic: str, sender: str, refusal: Refusal) -> None:
        """Count a refused message; log it (one line per sender and field every few seconds)."""
        self.diagnostics.refuse(refusal.field, f"{topic} from {sender}: {refusal.reason}")
        if self.refusals.note(sender, f"{topic} {refusal.field}", time.monotonic()):
            n = self.refusals.counts[(sender, f"{topic} {refusal.field}")]
            self.get_logger().warning(f"refused {topic} from {sender}: {refusal.reason} [{n} of this kind, {self.refusals.total()} in all]")

    # --- transitions
    def on_frame(self, c: int, msg: Image | CompressedImage, gid: bytes) -> None:
        """A colour frame of the cell's camera, kept by its stamp (checked against this node's clock)."""
        try:
            if isinstance(msg, CompressedImage):
                check_stamp(msg.header.stamp, self.get_clock().now().nanoseconds)
                frame = compressed_array(msg, self.p["obs_size"])
            else:
                frame = received_image(msg, "rgb8", self.p["obs_size"], self.get_clock().now().nanoseconds)
        except ValueError as err:
            ns = self.cells[c].ns
            self.refuse(f"{ns}/camera/color/image_raw", f"{ns}/camera", Refusal("image", str(err)))
            return
        self.cells[c].transitions.add_frame((msg.header.stamp.sec, msg.header.stamp.nanosec), frame.copy())

    def on_result(self, c: int, msg: PickResult, gid: bytes) -> None:
        """A pick result of the cell's executor: checked against its episode (see
        ``CellTransitions.refusal``), then queued for its transition."""
        cell, topic = self.cells[c], f"{self.cells[c].ns}/pick_result"
        sender = f"{cell.ns}/executor"
        if msg.outcome == PickResult.REJECTED:
            return  # a refused goal: nothing happened
        key = cell.episode_key(msg.episode, msg.seed)
        if key is None:
            self.refuse(topic, sender, Refusal("episode", f"episode {msg.episode} of seed {msg.seed} is none this run started"))
            return
        stamp = (msg.frame_stamp.sec, msg.frame_stamp.nanosec)
        outcome = OUTCOME_NAMES.get(msg.outcome, f"code {msg.outcome}")
        record = PickRecord(key, msg.step, stamp, (msg.row, msg.col), msg.task_reward, outcome, msg.parcels_left, msg.accuracy_error_m, msg)
        refusal = record_refusal(record, self.p["obs_size"]) or cell.participant_refusal(participant(gid))
        refusal = refusal or cell.transitions.sequence_refusal(record)
        if refusal is not None:
            self.refuse(topic, sender, refusal)
            return
        cell.progress_s = time.monotonic()
        cell.transitions.add_result(record)

    # --- learning between callbacks
    def spin(self, executor: Executor) -> None:
        """Spin, learning between callbacks: every message that is there is read first (so
        results and frames never wait behind updates, and a cell starts its next episode while
        the learner works through the last), then one transition goes to the learner; with
        none to learn, wait for the next callback."""
        if self.p["algorithm"] == "bc":
            executor.spin()
            return
        waiting = False
        while True:
            try:
                handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.1 if waiting else POLL_S)
            except TimeoutException:
                waiting = self.learner.step >= self.p["steps"] or not self.learn_next()
                continue
            except ShutdownException:
                return
            waiting = False
            handler()
            if handler.exception() is not None:
                raise handler.exception()

    def learn_next(self) -> bool:
        """Feed the next ready transition, the cells in turn (``CellTurns``), to the run; False if none was ready."""
        step = self.turns.next_transition([cell.transitions for cell in self.cells], self.frame_lost)
        if step is not None:
            self.learn(*step)
        return step is not None

    def frame_lost(self, c: int) -> None:
        """Cell ``c`` lost a frame: its transitions that needed it were dropped."""
        self.get_logger().warning(f"{self.cells[c].ns}: a frame was lost; {self.turns.dropped} transitions dropped")

    def learn(self, c: int, t: Transition) -> None:
        """One transition of cell ``c`` into the run (replay, an update when due, checkpoints)."""
        self.share_cores()
        if t.first:
            self.run.start_episode(t.obs, c)
        self.run.step(t.pixel, t.reward, t.next_obs, t.terminated, t.truncated, t.outcome, c)
        self.diagnostics.count("transitions")
        self.diagnostics.set("step", self.learner.step)
        self.bar.update()
        if t.last:
            self.end_episode(c, t)
        self.log_reward(c, t.obs, t.record.source, t.next_obs)
        if self.learner.step % self.p["sync_every"] == 0:
            self.publish_weights()

    def end_episode(self, c: int, t: Transition) -> None:
        """Cell ``c``'s episode was learned from to its last transition ``t``: logged (the
        run's ``EpisodeStats`` count its picks and steps), with the steps that never came."""
        cell, outcomes = self.cells[c], self.run.stats[c].outcomes
        picked, learned, steps = outcomes["success"], sum(outcomes.values()), t.record.step + 1
        self.get_logger().info(f"{cell.ns}: episode {t.record.episode} learned from ({steps} steps, {picked} picked)")
        if learned < steps:
            never = self.links[c].subscriptions["pick_result"].sender_lost
            lost = sum(n for gid, n in never.items() if self.senders.names.get(gid) == f"{cell.ns}/executor")
            self.get_logger().warning(
                f"{cell.ns}: {steps - learned} of episode {t.record.episode}'s {steps} steps were not learned from "
                f"(results of its executor never taken so far: {lost})"
            )
        self.run.end_episode(picked, cell.seeds.pop(t.record.episode, -1), c, cell.ns)
        self.bar.set_postfix(picked=picked, eps=f"{self.learner.epsilon():.2f}")

    def share_cores(self) -> None:
        """Leave a core to each cell that is playing: an update's threads meet at a barrier
        after every layer, and one that shares its core with a cell's process waits a whole
        time slice there (a 0.2 s update took 2-3 s); with one thread fewer it runs on."""
        if self.p["share_cores"]:
            threads = max(1, self.threads - sum(cell.playing() for cell in self.cells))
            if threads != torch.get_num_threads():
                torch.set_num_threads(threads)

    def finish(self) -> None:
        """Last checkpoint and weights, what was refused (metrics.jsonl 'refused'); then stop the node."""
        if self.refusals.total():
            self.run.log.log(self.learner.step, "refused", {"total": self.refusals.total(), **self.refusals.summary()})
            self.get_logger().warning(f"refused {self.refusals.total()} messages: {self.refusals.summary()}")
        path = self.run.close()
        self.publish_weights()
        self.bar.close()
        self.get_logger().info(f"trained {self.p['algorithm']} for {self.learner.step} steps: {path}")
        raise SystemExit(0)


def main() -> None:
    """ros2 run pickcell trainer"""
    runtime.run(TrainerNode, spin=TrainerNode.spin, executor_type=SenderExecutor)
