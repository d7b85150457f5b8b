"""trainer: learns a pick policy from the cells of the node graph (dql, ursfo, bco) or
from demonstration bags (bc).

dql / ursfo / bco: the trainer resets each cell (``/cell_<c>/reset_scene``, seeds first_seed,
first_seed + 1, ... in the order episodes start; with ``remote_cells``, also every cell of
another command or host that shows up on the domain, ``/<host>/cell_<k>``: it waits for that
many before the first episode, takes in later ones as they come, and gives the seed of an
episode whose cell went away to the next cell that starts one), pairs every pick result
with the colour frame it was chosen on (``frame_stamp``; raw, or PNG: ``image_transport``)
and the next frame (s') into a transition, and feeds it to the run (replay, an update when
due, checkpoints): the core's ``RLRun``, as in-process training. The cells' ``policy``
nodes act with the trainer's newest weights (``actor.safetensors`` in out_dir, announced on
``/cell_<c>/policy/weights`` every ``sync_every`` steps, or its bytes on
``policy/weights_data``) and its epsilon (set as their parameter), within the ``mask``
recorded in the checkpoints (the policy nodes' own start-up parameter, set by the command
that starts the cells: ``pickcell train``); for ursfo the ``discriminator`` node gets new
weights too, each cell's reward node gets lambda2, and the trainer logs the reward
service's (f, style, r_tot) of each transition. A cell that shows nothing for
``stall_timeout_s`` while it plays (its executor died and was started again: the reset or
the episode's results are lost) starts its episode over with the same seed, the
episode's results not yet learned from dropped; the trainer numbers episodes itself (by the
executor's number and the seed), as a new executor counts from 1 again. The schedules go
out again with every weight announcement, so that a policy or reward node started again
gets them. The learner
itself recomputes r_tot with its current D for every minibatch. The trainer spins itself
(``spin``): it reads every message that is there, then learns from one transition, so that
results never queue behind updates. It exits when ``steps`` environment steps are done, after
a last checkpoint.

What the cells send is not trusted (anything on the domain can publish on their topics and
serve their services): frames and camera_info are taken only from the cell's own camera
node, results and episode events only from its executor (publisher GIDs, ``pickcell.senders``);
every result is checked against its episode (``CellTransitions.refusal``) and every end
event's attempts against its results, and both count only from the process (DDS
participant) whose STARTED event began the episode, so that a twin with the executor's name
in a second graph or a stray process cannot feed the episode; an episode begins on its executor's STARTED event of
the seed asked for, not on the reset's answer, and a refused reset is logged, not the end of
the run. A cell of another command counts only once a reset of it started an episode; one
that refuses or stays silent is dropped, and the run gives up (exit code 1, naming what it
found) after ``cells_wait_s`` without the cells asked for. Each refusal is counted by sender
and field, logged rate-limited, and the counts end up in metrics.jsonl (``refused``).

bc: trains on the bags in ``demos`` for ``steps`` updates, announcing each checkpoint on
``policy/weights`` so that a running policy node picks it up.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from rclpy.executors import Executor, ShutdownException, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header, String
from tqdm import tqdm

from pickcell import runtime
from pickcell.cell_nodes import IMAGE_TRANSPORTS
from pickcell.conversions import (
    COMPRESSED_SUFFIX,
    OUTCOME_NAMES,
    check_stamp,
    compressed_array,
    image_msg,
    received_image,
)
from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, ParameterError, declare_all
from pickcell.qos import LATCHED, LATCHED_LAST, RESULTS_TAKEN
from pickcell.senders import Publishers, SenderExecutor, only_from, participant, sender_subscription
from pickcell.weights import TRANSPORTS, WEIGHTS_KEY, key_param, weights_messages
from pickcell_core.learning import checkpoint
from pickcell_core.learning.bco import INVERSE_FROM
from pickcell_core.learning.device import DEVICES, resolve_device, seed_everything, set_threads
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED
from pickcell_core.learning.mask import MASKS
from pickcell_core.learning.presets import CRITICS, EXPLORATIONS, LOSSES
from pickcell_core.learning.schedules import LAMBDA2_SCHEDULES
from pickcell_core.learning.train import RLRun, make_rl_learner
from pickcell_core.learning.transitions import FRAMES_KEPT, CellTransitions, PickRecord, Transition, record_refusal
from pickcell_core.refusals import Refusal, Refusals
from pickcell_core.sim import constants as C
from pickcell_core.task import FAILURE_RULES
from pickcell_interfaces.msg import EpisodeEvent, PickResult, Weights
from pickcell_interfaces.srv import ComputeReward, ResetScene

ALGORITHMS = ("bc", "dql", "ursfo", "bco")
LAST_FRAME_WAIT_S = 5.0  # an ended episode's last frame (s' of its last step) is waited for this long once nothing else is pending
RESULTS_LOST_S = 60.0  # an ended episode whose results have not all come by then lost some (e.g. its executor restarted)
# A wait that returns at once does not see a subscription ready again right after a take
# (the middleware re-arms it a moment later): the learner polls this long before an update.
POLL_S = 0.002


def own_batch(p: dict) -> dict:
    """The parameters as a learner's options: batch_size 0 leaves the algorithm's config default."""
    return {k: v for k, v in p.items() if not (k == "batch_size" and v == 0)}


PARAMS = (
    Param("algorithm", "dql", "What to learn", choices=ALGORITHMS),
    Param("out_dir", "runs/trainer", "Checkpoints, metrics.jsonl, TensorBoard events; a run resumes from here"),
    Param("steps", 200_000, "Environment steps (dql, ursfo, bco) or updates (bc)", 1, 10**9),
    Param("cells", 1, "Cells of this graph to learn from: /cell_0 ... /cell_<cells-1>", 0, 16),
    Param("remote_cells", 0, "Cells of other commands or hosts (pickcell cells) to wait for; later ones join too", 0, 256),
    Param("mode", "side", "Pick mode of the training episodes", choices=C.MODES),
    Param("obs_size", C.DEFAULT_OBS_SIZE_PX, "Side of the observations, px (the camera's)", C.MIN_OBS_SIZE_PX, C.MAX_OBS_SIZE_PX),
    Param("first_seed", 0, "Seed of the first training episode", 0, EVAL_FIRST_SEED - 1),
    Param("seed", 0, "Seeds sampling, exploration and the initial weights", 0, 2**31 - 1),
    Param("width", 1.0, "Q-map network width multiplier (1.0 = the paper's ResNet43-8s; >= 0.15: narrower crashes oneDNN)", 0.15, 4.0),
    Param(
        "batch_size", 0, "Transitions (bc: demonstrations) per update; 0: the algorithm's own [dql: 16; ursfo: 16; bco: 8; bc: 1]", 0, 4096
    ),
    Param("lr", 1e-4, "Adam learning rate of the Q network", 1e-8, 1.0),
    Param("gamma", 0.99, "Discount", 0.0, 1.0),
    Param("tau", 0.02, "Soft update of the target network", 1e-6, 1.0),
    Param("replay_size", 200_000, "Transitions kept in replay", 1, 10**8),
    Param("seed_steps", 100, "Uniformly random picks before the first update", 0, 10**9),
    Param("update_every", 2, "Environment steps per update", 1, 10**6),
    Param("failure", "discard", "Failure rule of the cells (their executors' parameter), kept in the checkpoints", choices=FAILURE_RULES),
    Param("mask", "none", "Pixels the cells' policies may pick (their policy nodes' parameter), kept in the checkpoints", choices=MASKS),
    Param("critic", "clipped_double_q", "clipped_double_q (public code) or double_dqn (van Hasselt)", choices=CRITICS),
    Param("exploration", "boltzmann", "boltzmann (softmax of Q / temperature) or epsilon (-greedy)", choices=EXPLORATIONS),
    Param("temperature", 1.0, "boltzmann: temperature", 1e-6, 1e6),
    Param("loss", "mse", "TD loss", choices=LOSSES),
    Param("cut_unchanged", False, "No bootstrap through a step that left the image unchanged"),
    Param("epsilon_start", 1.0, "Epsilon-greedy after the seed steps ...", 0.0, 1.0),
    Param("epsilon_end", 0.05, "... falling linearly to this", 0.0, 1.0),
    Param("epsilon_decay_steps", 20_000, "over this many environment steps", 0, 10**9),
    Param("augment", False, "Random rigid rotation + shift of s, a, s' (or image and pixel, bc)"),
    Param("expert_obs", "", "ursfo, bco: folder of expert episode bags (only the colour frames are read)"),
    Param("max_expert_episodes", 0, "ursfo, bco: use only the first N expert bags (0: all)", 0, 10**6),
    Param("inverse_from", "success", "bco: own transitions the inverse model learns from: success (f > 0) or all", choices=INVERSE_FROM),
    Param("relabel_every", 50, "bco: updates between labellings of the expert pairs", 1, 10**9),
    Param("policy_batch_size", 4, "bco: expert pairs per policy update (batch_size: own transitions per inverse-model update)", 1, 4096),
    Param("demos", "", "bc: folder of expert episode bags"),
    Param("max_demos", 0, "bc: use only the first N episode bags (0: all)", 0, 10**6),
    Param("lambda1", 1.0, "ursfo: weight of the task reward f", 0.0, 100.0),
    Param("lambda2_schedule", "v1", "ursfo: v1 (0 -> 2) or v2 (2 -> 0)", choices=LAMBDA2_SCHEDULES),
    Param("lambda2_peak", 2.0, "ursfo: the schedule's largest lambda2", 0.0, 100.0),
    Param("lambda2_horizon_steps", 180_000, "ursfo: steps over which lambda2 changes", 0, 10**9),
    Param("d_lr", 4e-4, "ursfo: Adam learning rate of the discriminator", 1e-8, 1.0),
    Param("gp_weight", 10.0, "ursfo: gradient penalty weight on expert pairs", 0.0, 1000.0),
    Param("checkpoint_every", 10_000, "Steps between checkpoints", 1, 10**9),
    Param("keep_checkpoints", 0, "Checkpoints kept in out_dir, the newest (0: every one)", 0, 10**6),
    Param("stall_timeout_s", 30.0, "A playing cell that shows nothing for this long starts its episode over, s", 1.0, 3600.0),
    Param("cells_wait_s", 600.0, "How long the run waits for the cells asked for (later: any cell) before it gives up, s", 1.0, 86400.0),
    Param(
        "image_transport",
        "raw",
        "Colour frames from the cells: raw or compressed (PNG; their cameras' compressed)",
        choices=IMAGE_TRANSPORTS,
    ),
    Param("weights_transport", "path", "How weights reach the policy nodes: path (a file here) or data (over DDS)", choices=TRANSPORTS),
    WEIGHTS_KEY,
    Param("sync_every", 50, "Steps between weight announcements to the policy (and discriminator) nodes", 1, 10**9),
    Param("torch_threads", 0, "Torch intra-op threads of the learner (0: every core)", 0, 256),
    Param("share_cores", True, "dql/ursfo: the learner takes one torch thread fewer for each cell that is playing"),
    Param("device", "auto", "Where the learner runs (auto: CUDA when present)", choices=DEVICES),
)


REMOTE_CELL = re.compile(r"(/[A-Za-z][A-Za-z0-9_]*)*/cell_[0-9]+")  # the namespace of a cell, on any host
RESET_TYPE = "pickcell_interfaces/srv/ResetScene"
FIND_CELLS_S = 1.0  # how often the graph is looked through for cells that joined (remote_cells)
RETRY_DROPPED_S = 60.0  # a candidate cell that was dropped is tried again after this long
# The topics a cell's transitions come from and the node of the cell that alone may publish each.
OWN_PUBLISHERS = {
    "camera/color/image_raw": "camera",
    "camera/color/image_raw" + COMPRESSED_SUFFIX: "camera",
    "camera/color/camera_info": "camera",
    "pick_result": "executor",
    "episode": "executor",
}


class CellStream:
    """One cell's side of the run: its namespace, its transitions being assembled, episode
    and seed (the trainer node adds the cell's clients and publishers)."""

    def __init__(self, ns: str) -> None:
        self.ns = ns
        self.transitions = CellTransitions(FRAMES_KEPT)
        self.seed = -1  # of the newest episode
        self.key = 0  # the trainer's number of the newest episode asked for
        self.keys: dict[tuple[int, int], int] = {}  # (the executor's episode number, seed) -> key, of the episodes started
        self.seeds: dict[int, int] = {}  # key -> seed, until its episode's last transition is learned from
        self.reset_future = None  # the reset asked for last
        self.progress_s = 0.0  # when the cell last showed progress: a reset sent or answered, a result (monotonic)
        self.picked = 0  # successes so far of the episode being learned from
        self.learned = 0  # its transitions learned from so far
        self.resetting = False
        self.ended = False
        self.ended_s = 0.0  # when the episode's end was seen (monotonic)
        self.attempts = 0  # attempts of the ended episode (its end event's)
        self.counted = False  # an episode of it began: it answers like a cell (a candidate until then)
        self.gone = False  # dropped: it did not answer like a cell
        self.started: dict[bytes, int] = {}  # executor GID -> newest episode number it announced
        self.executor: bytes | None = None  # the participant (GID prefix) whose STARTED began the episode: its results count
        self.floor: dict[bytes, int] = {}  # the same when the last reset went out: a STARTED must be newer
        self.subscriptions: dict[str, Subscription] = {}  # by topic (in its namespace); destroyed when it is dropped
        self.sent_epsilon = self.sent_lambdas = None  # the schedules its nodes were sent last (lambdas: lambda1, lambda2)
        self.failure_asked = False  # (a cell of another command) its executor was asked for its failure rule

    def playing(self) -> bool:
        """Its reset was asked for, or its episode runs: its processes are busy."""
        return not self.gone and (self.resetting or (self.transitions.episode is not None and not self.ended))

    def idle(self) -> bool:
        """No episode, or it ended and every one of its results (its end event says how many;
        they can come after the event) and the frame after the last came in, with at most an
        episode's worth of results still waiting for the learner (they are learned from in
        order while the next episode runs); or that frame has not come for LAST_FRAME_WAIT_S
        since the end (it was lost); or RESULTS_LOST_S passed."""
        if self.transitions.episode is None:
            return True
        if not self.ended:
            return False
        if self.transitions.complete(self.attempts, backlog=C.ATTEMPTS_PER_EPISODE):
            return True
        waited_s = time.monotonic() - self.ended_s
        frame_lost = waited_s > LAST_FRAME_WAIT_S and self.transitions.received >= self.attempts and self.transitions.waiting_for_frame()
        return frame_lost or waited_s > RESULTS_LOST_S


class TrainerNode(Node):
    """Runs dql/ursfo over the cells of the graph, or bc over bags."""

    def __init__(self) -> None:
        super().__init__("trainer")
        p = self.p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.out_dir = Path(p["out_dir"])
        seed_everything(p["seed"])
        set_threads(p["torch_threads"])
        self.threads = torch.get_num_threads()
        device = resolve_device(p["device"])
        if p["algorithm"] == "bc":
            self.weights_pub = self.create_publisher(String, "policy/weights", LATCHED)
            runtime.steady_timer(self, 0.0, self.run_bc)
            self.bc_device = device
            return
        try:
            expert_obs = Path(p["expert_obs"]) if p["expert_obs"] else None
            self.learner = make_rl_learner(p["algorithm"], own_batch(p), p["obs_size"], device, expert_obs)
            self.run = RLRun(self.learner, self.out_dir, p["checkpoint_every"], p["obs_size"], self.meta, p["keep_checkpoints"])
        except (FileNotFoundError, ValueError) as err:  # a checkpoint that cannot be read or does not fit is a ValueError
            raise ParameterError(f"node '{self.get_name()}': {err}") from err
        self.next_episode = self.run.episodes  # the seed index of the next episode to start
        self.redo: list[int] = []  # seeds of episodes whose cell went away: the next cells start them
        if p["remote_cells"] and p["weights_transport"] != "data":
            raise ParameterError("remote_cells needs weights_transport 'data': a cell on another host cannot read this host's files")
        if not p["cells"] + p["remote_cells"]:
            raise ParameterError("there is no cell to learn from: cells and remote_cells are both 0")
        self.frames_qos = QoSProfile(depth=FRAMES_KEPT, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.cells: list[CellStream] = []
        self.weights_messages: list[Weights] = []  # (weights_transport data) the newest content's chunks, for cells that join
        self.weights_key = key_param(p["weights_key"])  # (weights_transport data) signs them
        self.weights_path: Path | None = None
        self.disc_weights_pub = self.create_publisher(String, "/discriminator/weights", LATCHED)
        self.begun = False  # an episode was started (remote_cells: once that many cells were there)
        self.wrong_cameras: set[int] = set()  # cells whose camera_info is not of obs_size
        self.dropped = 0
        self.refusals = Refusals()  # what peers sent that was refused, by sender and field
        self.senders = Publishers(self)  # the node of each publisher GID
        self.dropped_ns: dict[str, float] = {}  # candidate cells dropped -> when (monotonic)
        self.waiting_s = time.monotonic()  # since when the run waits for cells (cells_wait_s)
        self.assembled = False  # every cell asked for counted once
        self.exit_code: int | None = None  # set by a callback that must stop the run
        self.bar = tqdm(total=p["steps"], initial=self.learner.step, unit="step", desc=p["algorithm"])
        self.publish_weights()
        for c in range(p["cells"]):
            self.add_cell(f"/cell_{c}")
        if p["remote_cells"]:
            runtime.steady_timer(self, FIND_CELLS_S, self.find_cells)
        self.turn = 0  # the cell whose transition goes first next time (see ``spin``)
        runtime.steady_timer(self, 0.05, self.drive)

    def add_cell(self, ns: str) -> None:
        """Learn from the cell in namespace ``ns`` too: its streams, services and parameter
        clients; it gets the newest weights at once."""
        c, cell = len(self.cells), CellStream(ns)
        cell.transitions.removed_per_attempt = int(self.p["failure"] == "discard")  # (a miss takes a parcel away too)
        compressed = self.p["image_transport"] == "compressed"
        frames = "camera/color/image_raw" + (COMPRESSED_SUFFIX if compressed else "")
        streams = (
            (frames, CompressedImage if compressed else Image, self.on_frame, self.frames_qos),
            ("camera/color/camera_info", CameraInfo, self.on_camera_info, LATCHED_LAST),
            ("pick_result", PickResult, self.on_result, RESULTS_TAKEN),
            ("episode", EpisodeEvent, self.on_episode, LATCHED),
        )
        for topic, msg_type, handle, qos in streams:
            on_message = self.own(c, ns, topic, handle)
            cell.subscriptions[topic] = sender_subscription(self, msg_type, f"{ns}/{topic}", on_message, qos)
        cell.reset_client = self.create_client(ResetScene, f"{ns}/reset_scene")
        cell.reward_client = self.create_client(ComputeReward, f"{ns}/compute_reward")
        cell.policy_params = AsyncParameterClient(self, f"{ns}/policy")
        cell.reward_params = AsyncParameterClient(self, f"{ns}/reward")
        cell.executor_params = AsyncParameterClient(self, f"{ns}/executor")
        cell.weights_pub = self.create_publisher(String, f"{ns}/policy/weights", LATCHED)
        cell.weights_data_pub = None  # made when weights go out as data: its depth is their chunks
        self.cells.append(cell)
        self.send_weights(cell)
        if c >= self.p["cells"]:
            self.get_logger().info(f"{ns} joined: {len(self.cells)} cells")

    def own(self, c: int, ns: str, topic: str, handle: Callable[[int, object, bytes], None]) -> Callable[[object, bytes], None]:
        """The callback of cell ``c``'s (in ``ns``) ``topic``: ``handle(c, msg, gid)`` for a
        message from the cell's own node (OWN_PUBLISHERS; gid: its publisher's); one from any
        other publisher is refused and counted."""
        full, own = f"{ns}/{topic}", f"{ns}/{OWN_PUBLISHERS[topic]}"

        def mine(msg, gid: bytes) -> None:
            if not self.cells[c].gone:
                handle(c, msg, gid)

        def foreign(sender: str) -> None:
            self.refuse(full, sender, Refusal("publisher", f"not the cell's own {OWN_PUBLISHERS[topic]} ({own})"))

        return only_from(self.senders, full, own, mine, foreign)

    def refuse(self, topic: str, sender: str, refusal: Refusal) -> None:
        """Count a refused message; log it (one line per sender and field every few seconds)."""
        self.diagnostics.refuse(refusal.field, f"{topic} from {sender}: {refusal.reason}")
        if self.refusals.note(sender, f"{topic} {refusal.field}", time.monotonic()):
            n = self.refusals.counts[(sender, f"{topic} {refusal.field}")]
            self.get_logger().warning(f"refused {topic} from {sender}: {refusal.reason} [{n} of this kind, {self.refusals.total()} in all]")

    def find_cells(self) -> None:
        """Take in every candidate cell on the domain not known yet: a reset_scene service in a
        namespace .../cell_<k> whose camera_info and episode come from its own camera and
        executor. It counts as a cell once it started an episode (see ``on_episode``)."""
        known = {cell.ns for cell in self.cells if not cell.gone}
        now_s = time.monotonic()
        for name, types in self.get_service_names_and_types():
            ns = name.removesuffix("/reset_scene")
            if ns == name or RESET_TYPE not in types or ns in known or not REMOTE_CELL.fullmatch(ns):
                continue
            if now_s - self.dropped_ns.get(ns, -RETRY_DROPPED_S) >= RETRY_DROPPED_S and self.publishes_like_a_cell(ns):
                self.add_cell(ns)

    def publishes_like_a_cell(self, ns: str) -> bool:
        """``ns``'s camera_info comes from its camera node and its episode events from its executor."""
        for topic in ("camera/color/camera_info", "episode"):
            nodes = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in self.get_publishers_info_by_topic(f"{ns}/{topic}")}
            if f"{ns}/{OWN_PUBLISHERS[topic]}" not in nodes:
                return False
        return True

    def drop_cell(self, c: int, why: str) -> None:
        """Cell ``c`` did not answer like a cell: forget it (its seed goes to the next cell that
        starts an episode), try it again after RETRY_DROPPED_S."""
        cell = self.cells[c]
        if cell.playing():  # its episode is not learned: the seed goes to another cell
            cell.transitions.drop(cell.key)
            self.redo.append(cell.seed)
        cell.gone, cell.resetting = True, False
        self.dropped_ns[cell.ns] = time.monotonic()
        for sub in cell.subscriptions.values():
            self.destroy_subscription(sub)
        self.destroy_client(cell.reset_client)
        self.destroy_client(cell.reward_client)
        self.get_logger().warning(f"dropped {cell.ns} ({why}): it does not count as a cell; tried again in {RETRY_DROPPED_S:.0f} s")

    def meta(self) -> dict:
        """What the checkpoints carry besides the learner's state."""
        p = self.p
        return {
            "obs_size": p["obs_size"],
            "mode": p["mode"],
            "failure": p["failure"],
            "mask": p["mask"],
            "seeds_used": list(range(p["first_seed"], p["first_seed"] + self.next_episode)),
        }

    # --- weights and schedules for the other nodes
    def publish_weights(self) -> None:
        """Write actor.safetensors (Q network, and D for ursfo) and announce it to every cell
        (its path, or its bytes: weights_transport); the schedules go out again next (to
        nodes started again since)."""
        for cell in self.cells:
            cell.sent_epsilon = cell.sent_lambdas = None
        path = checkpoint.save(self.out_dir / "actor", *self._actor_state())
        self.weights_path = path.resolve()
        if self.p["weights_transport"] == "data":  # the tensors themselves, for cells on other hosts
            self.weights_messages = weights_messages(path, self.learner.step, self.get_clock().now().to_msg(), self.weights_key)
        for cell in self.cells:
            self.send_weights(cell)
        if self.p["algorithm"] == "ursfo":
            self.disc_weights_pub.publish(String(data=str(self.weights_path)))

    def send_weights(self, cell: CellStream) -> None:
        """The newest weights to one cell's policy node."""
        if self.p["weights_transport"] != "data":
            cell.weights_pub.publish(String(data=str(self.weights_path)))
            return
        if cell.weights_data_pub is None:  # transient-local, keeping the chunks of the newest content only
            qos = QoSProfile(depth=len(self.weights_messages), durability=DurabilityPolicy.TRANSIENT_LOCAL)
            cell.weights_data_pub = self.create_publisher(Weights, f"{cell.ns}/policy/weights_data", qos)
        for msg in self.weights_messages:
            cell.weights_data_pub.publish(msg)

    def _actor_state(self):
        tensors, meta = self.learner.actor_state()
        return tensors, meta | {"obs_size": self.p["obs_size"]}

    def send_schedules(self) -> None:
        """Epsilon and temperature to each cell's policy node, lambda1 and lambda2 to its reward
        node (whose logged r_tot is then the learner's), when they change (for each cell whose
        node answers)."""
        eps = (round(self.learner.epsilon(), 3), float(self.learner.temperature()))
        lam = (float(self.learner.cfg.lambda1), round(self.learner.lambda2(), 3)) if self.p["algorithm"] == "ursfo" else None
        for cell in self.live_cells():
            if eps != cell.sent_epsilon and cell.policy_params.services_are_ready():
                cell.policy_params.set_parameters([Parameter("epsilon", value=float(eps[0])), Parameter("temperature", value=eps[1])])
                cell.sent_epsilon = eps
            if lam is not None and lam != cell.sent_lambdas and cell.reward_params.services_are_ready():
                cell.reward_params.set_parameters([Parameter("lambda1", value=lam[0]), Parameter("lambda2", value=float(lam[1]))])
                cell.sent_lambdas = lam

    def check_failure_rules(self) -> None:
        """Ask the executor of each cell of another command for its failure rule, once its
        parameter services answer; one that differs from this run's is refused once, with the
        option that fixes it, and the cell dropped (transitions of two rules do not mix; an
        episode it began meanwhile goes to another cell)."""
        for c, cell in enumerate(self.cells):
            if c < self.p["cells"] or cell.gone or cell.failure_asked or not cell.executor_params.services_are_ready():
                continue
            cell.failure_asked = True
            future = cell.executor_params.get_parameters(["failure"])
            future.add_done_callback(lambda f, c=c: self.on_failure_rule(c, f))

    def on_failure_rule(self, c: int, future) -> None:
        cell, rule = self.cells[c], self.p["failure"]
        values = future.result().values if future.result() is not None else []
        theirs = values[0].string_value if values else ""
        if cell.gone or theirs in ("", rule):  # ('': not a parameter of it; the checks of its results hold)
            return
        why = f"its executor's failure rule is {theirs}, this run's is {rule}"
        self.get_logger().error(f"{cell.ns}: {why}: start its cells with `pickcell cells --failure {rule}`")
        self.diagnostics.fail(f"{cell.ns}: {why}")
        self.drop_cell(c, why)

    # --- episodes
    def drive(self) -> None:
        """Start an episode on every idle cell while steps remain and at most an episode's
        results, of all cells together, wait for the learner (so the weights the cells act
        with stay close to the learner's, and a slow learner is not buried in cells that run
        ahead of it), once every cell asked for is there (remote_cells); finish when done."""
        if self.exit_code is not None:
            raise SystemExit(self.exit_code)
        if self.learner.step >= self.p["steps"]:
            self.finish()
        self.send_schedules()
        self.check_failure_rules()
        if sum(len(cell.transitions.pending) for cell in self.cells) > C.ATTEMPTS_PER_EPISODE:
            return  # the cells together run at most an episode ahead of the learner
        if self.waited_too_long():
            return
        if not self.begun and len(self.live_cells()) < self.p["cells"] + self.p["remote_cells"]:
            return  # waiting for the cells asked for
        for c, cell in enumerate(self.cells):
            if cell.gone:
                continue
            if cell.playing() and time.monotonic() - cell.progress_s > self.p["stall_timeout_s"]:
                self.start_over(c)
            elif cell.idle() and not cell.resetting and cell.reset_client.service_is_ready() and self.policy_listens(c):
                self.start_episode(c)

    def live_cells(self) -> list[CellStream]:
        """The cells not dropped (candidates included)."""
        return [cell for cell in self.cells if not cell.gone]

    def waited_too_long(self) -> bool:
        """True (and the run ends, exit code 1, saying what it found) once it has waited
        cells_wait_s for the cells asked for to count (before they all did once) or, later,
        for any cell that counts and whose reset service is there."""
        target = 1 if self.assembled else self.p["cells"] + self.p["remote_cells"]
        have = sum(cell.counted and cell.reset_client.service_is_ready() for cell in self.live_cells())
        if have >= target:
            self.assembled, self.waiting_s = True, time.monotonic()
            return False
        if time.monotonic() - self.waiting_s < self.p["cells_wait_s"]:
            return False
        waiting = [c for c, cell in enumerate(self.cells) if not cell.gone and not cell.counted]
        candidates = "; ".join(f"{self.cells[c].ns}: {self.why_not_counted(c)}" for c in waiting)
        self.get_logger().error(
            f"gave up after {self.p['cells_wait_s']:.0f} s: {have} of the {target} cells asked for answer like cells "
            f"(camera_info from its camera, episode events from its executor, a reset answered by an episode); "
            f"candidates: {candidates or 'none'}; dropped: {', '.join(sorted(self.dropped_ns)) or 'none'}"
        )
        self.exit_code = 1
        return True

    def why_not_counted(self, c: int) -> str:
        """Why candidate cell ``c`` has not started an episode."""
        cell = self.cells[c]
        if not cell.reset_client.service_is_ready():
            return "its reset_scene is gone"
        if cell.resetting:
            return "its reset is not answered by an episode"
        return "no policy node listens to its frames" if not self.policy_listens(c) else "not asked yet"

    def policy_listens(self, c: int) -> bool:
        topic = f"{self.cells[c].ns}/camera/color/image_raw"
        return any(i.node_name == "policy" for i in self.get_subscriptions_info_by_topic(topic))

    def start_episode(self, c: int, seed: int | None = None) -> None:
        """Reset cell ``c`` to a new episode: of ``seed`` (one started over), of a seed whose
        cell went away, or of the next seed."""
        cell = self.cells[c]
        if seed is None and self.redo:
            seed = self.redo.pop(0)
        elif seed is None:
            seed, self.next_episode = self.p["first_seed"] + self.next_episode, self.next_episode + 1
        self.begun = True
        cell.resetting, cell.seed, cell.key, cell.progress_s = True, seed, cell.key + 1, time.monotonic()
        cell.floor = dict(cell.started)
        cell.reset_future = cell.reset_client.call_async(ResetScene.Request(seed=seed, mode=self.p["mode"]))
        cell.reset_future.add_done_callback(lambda f, c=c: self.on_reset(c, f))

    def on_reset(self, c: int, future) -> None:
        """The reset's answer. Only the cell's executor's STARTED event begins the episode (a
        second server on the service's name can answer first, either way); a refusal is
        logged, and a candidate cell that refuses is dropped."""
        cell, answer = self.cells[c], future.result()
        if future is not cell.reset_future or not cell.resetting or cell.gone:
            return  # a reset given up on (and sent again), or answered by the executor's event already
        if not answer.success:
            self.refuse(f"{cell.ns}/reset_scene", "its server", Refusal("success", f"the reset was refused: {answer.message[:200]!r}"))
            if not cell.counted and c >= self.p["cells"]:
                self.drop_cell(c, f"it refused a reset: {answer.message[:200]!r}")

    def begin(self, c: int, episode: int, gid: bytes) -> None:
        """Cell ``c``'s executor started the episode asked for, numbered ``episode``, on its
        publisher ``gid``: the episode's results and end count only from that process."""
        cell = self.cells[c]
        cell.executor = participant(gid)
        cell.ended, cell.resetting, cell.progress_s, cell.counted = False, False, time.monotonic(), True
        cell.keys[(episode, cell.seed)] = cell.key
        cell.seeds[cell.key] = cell.seed
        cell.transitions.start(cell.key)
        self.get_logger().info(f"{cell.ns}: episode {episode} started (seed {cell.seed})")

    def start_over(self, c: int) -> None:
        """Cell ``c`` showed nothing for stall_timeout_s while it played: its reset or its
        episode is lost (its executor died); drop what is left of the episode and start it
        over with its seed, or, if the cell is gone (no reset service), leave the seed to the
        next cell that starts an episode."""
        cell = self.cells[c]
        if cell.resetting and not cell.counted and c >= self.p["cells"]:
            cell.reset_client.remove_pending_request(cell.reset_future)
            self.drop_cell(c, f"no episode started in {self.p['stall_timeout_s']:.0f} s after its reset")
            return
        if cell.resetting:
            cell.reset_client.remove_pending_request(cell.reset_future)
            lost = "its reset was not answered"
        else:
            lost = f"its episode is lost, {cell.transitions.drop(cell.key)} results not learned from dropped"
            cell.seeds.pop(cell.key, None)
        cell.keys = {k: key for k, key in cell.keys.items() if key != cell.key}
        cell.executor = None  # (a restarted executor is another process: its STARTED names it)
        quiet = f"nothing for {self.p['stall_timeout_s']:.0f} s"
        if not cell.reset_client.service_is_ready():
            cell.resetting = False
            cell.transitions.drop(cell.key)
            self.redo.append(cell.seed)
            self.get_logger().warning(f"{cell.ns} is gone ({quiet}; {lost}): seed {cell.seed} goes to the next cell that starts")
            return
        self.get_logger().warning(f"{cell.ns}: {quiet} ({lost}; did its executor restart?): seed {cell.seed} starts over")
        self.start_episode(c, cell.seed)

    def episode_key(self, cell: CellStream, episode: int, seed: int) -> int | None:
        """The trainer's number of a cell's episode (the executor's number and the seed name
        it); None for one the trainer did not start or gave up on."""
        key = cell.keys.get((episode, seed))
        if key is None and cell.resetting and seed == cell.seed:
            return cell.key  # a result that came before the reset's answer
        return key

    def on_episode(self, c: int, msg: EpisodeEvent, gid: bytes) -> None:
        """The cell's executor started an episode (the one asked for, if it is of its seed and
        newer than what it announced before the reset went out) or ended one."""
        cell, topic = self.cells[c], f"{self.cells[c].ns}/episode"
        if msg.event == EpisodeEvent.STARTED:
            if cell.resetting and msg.seed == cell.seed and msg.episode > cell.floor.get(gid, 0):
                self.begin(c, msg.episode, gid)
            cell.started[gid] = max(cell.started.get(gid, 0), msg.episode)
            return
        key = self.episode_key(cell, msg.episode, msg.seed)
        if msg.event != EpisodeEvent.ENDED or key is None or key != cell.transitions.episode or cell.ended:
            return
        refusal = cell.transitions.end_refusal(msg.attempts) or self.participant_refusal(cell, gid)
        if refusal is not None:
            self.refuse(topic, f"{cell.ns}/executor", refusal)
            return
        cell.ended, cell.ended_s, cell.attempts = True, time.monotonic(), msg.attempts

    @staticmethod
    def participant_refusal(cell: CellStream, gid: bytes) -> Refusal | None:
        """Why a message of the cell's episode from publisher ``gid`` is not its executor's:
        it comes from another process than the one whose STARTED began the episode (a second
        graph's executor, or a peer, with the same node name), or before any did (the cell's
        first episode, or one started over); None if it does not."""
        if cell.executor is None:
            return Refusal("publisher", "no STARTED event of this cell's executor yet names the process whose messages count")
        if participant(gid) != cell.executor:
            return Refusal("publisher", f"another process than the one that started episode {cell.key} (same name: a twin)")
        return None

    # --- transitions
    def on_camera_info(self, c: int, msg: CameraInfo, gid: bytes) -> None:
        """A cell whose camera sends another image size than the learner's obs_size is named
        once, with the option that fixes it (a network takes one input size): a cell of
        another command is dropped (tried again later), this command's own keeps running with
        its frames refused."""
        size = self.p["obs_size"]
        if (msg.height, msg.width) == (size, size) or c in self.wrong_cameras:
            return
        self.wrong_cameras.add(c)
        why = f"its camera sends {msg.height}x{msg.width} px images, this run learns on {size} px"
        self.diagnostics.fail(f"{self.cells[c].ns}: {why}")
        if c >= self.p["cells"]:
            self.get_logger().error(f"{self.cells[c].ns}: {why}: start its cells with `pickcell cells --obs-size {size}`")
            self.drop_cell(c, why)
        else:
            self.get_logger().error(f"{self.cells[c].ns}: {why}")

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
        key = self.episode_key(cell, msg.episode, msg.seed)
        if key is None:
            self.refuse(topic, sender, Refusal("episode", f"episode {msg.episode} of seed {msg.seed} is none this run started"))
            return
        stamp = (msg.frame_stamp.sec, msg.frame_stamp.nanosec)
        outcome = OUTCOME_NAMES.get(msg.outcome, f"code {msg.outcome}")
        record = PickRecord(key, msg.step, stamp, (msg.row, msg.col), msg.task_reward, outcome, msg.parcels_left, msg.accuracy_error_m, msg)
        refusal = record_refusal(record, self.p["obs_size"]) or self.participant_refusal(cell, gid)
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
        """Feed the next ready transition, the cells in turn, to the run; False if none was ready."""
        step = self.next_transition()
        if step is not None:
            self.learn(*step)
        return step is not None

    def next_transition(self) -> tuple[int, Transition] | None:
        """The next cell's (in turn) next transition whose s' has arrived; None if none."""
        for _ in self.cells:
            c, self.turn = self.turn, (self.turn + 1) % len(self.cells)
            transitions = self.cells[c].transitions
            dropped = transitions.dropped
            ready = transitions.ready(limit=1)
            if transitions.dropped > dropped:
                self.dropped += transitions.dropped - dropped
                self.get_logger().warning(f"{self.cells[c].ns}: a frame was lost; {self.dropped} transitions dropped")
            if ready:
                return c, ready[0]
        return None

    def learn(self, c: int, t: Transition) -> None:
        """One transition of cell ``c`` into the run (replay, an update when due, checkpoints)."""
        cell = self.cells[c]
        self.share_cores()
        if t.first:
            self.run.start_episode(t.obs, c)
            cell.picked = cell.learned = 0
        self.run.step(t.pixel, t.reward, t.next_obs, t.terminated, t.truncated, t.outcome, c)
        self.diagnostics.count("transitions")
        self.diagnostics.set("step", self.learner.step)
        self.bar.update()
        cell.picked += t.outcome == "success"
        cell.learned += 1
        if t.last:
            steps = t.record.step + 1
            self.get_logger().info(f"{cell.ns}: episode {t.record.episode} learned from ({steps} steps, {cell.picked} picked)")
            if cell.learned < steps:
                never = cell.subscriptions["pick_result"].sender_lost
                lost = sum(n for gid, n in never.items() if self.senders.names.get(gid) == f"{cell.ns}/executor")
                self.get_logger().warning(
                    f"{cell.ns}: {steps - cell.learned} of episode {t.record.episode}'s {steps} steps were not learned from "
                    f"(results of its executor never taken so far: {lost})"
                )
            self.run.end_episode(cell.picked, cell.seeds.pop(t.record.episode, -1), c, cell.ns)
            self.bar.set_postfix(picked=cell.picked, eps=f"{self.learner.epsilon():.2f}")
        self.log_reward(c, t.obs, t.record.source, t.next_obs)
        if self.learner.step % self.p["sync_every"] == 0:
            self.publish_weights()

    def share_cores(self) -> None:
        """Leave a core to each cell that is playing: an update's threads meet at a barrier
        after every layer, and one that shares its core with a cell's process waits a whole
        time slice there (a 0.2 s update took 2-3 s); with one thread fewer it runs on."""
        if self.p["share_cores"]:
            threads = max(1, self.threads - sum(cell.playing() for cell in self.cells))
            if threads != torch.get_num_threads():
                torch.set_num_threads(threads)

    def log_reward(self, c: int, s: np.ndarray, result: PickResult, s_next: np.ndarray) -> None:
        """Ask the cell's reward service for (f, style, r_tot) of a transition; log it."""
        client = self.cells[c].reward_client
        if not client.service_is_ready():
            return
        request = ComputeReward.Request(state=image_msg(s, "rgb8", Header()), result=result)
        request.next_state = image_msg(s_next, "rgb8", Header())
        request.action.row, request.action.col = result.row, result.col
        step = self.learner.step
        future = client.call_async(request)
        future.add_done_callback(lambda f: self.log_reward_answer(step, c, f.result()))

    def log_reward_answer(self, step: int, c: int, answer: ComputeReward.Response) -> None:
        rewards = (answer.task_reward, answer.style_reward, answer.total_reward)
        if not answer.success or not all(math.isfinite(r) for r in rewards):
            why = answer.message[:200] if not answer.success else f"rewards {rewards} are not finite"
            self.refuse(f"{self.cells[c].ns}/compute_reward", "its server", Refusal("answer", why))
            return
        self.run.log.log(step, "reward", {"task": answer.task_reward, "style": answer.style_reward, "total": answer.total_reward})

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

    # --- bc
    def run_bc(self) -> None:
        """BC from the bags in ``demos`` (the core's loop), announcing each checkpoint."""
        from pickcell_core.data.demos import demonstrations, episode_seeds
        from pickcell_core.learning.bc import BC, BCConfig
        from pickcell_core.learning.train import train_bc

        p = self.p
        try:
            if not p["demos"]:
                raise ValueError("bc needs parameter 'demos': a folder of expert episode bags")
            first = p["max_demos"] or None
            data, seeds = demonstrations(Path(p["demos"]), first), episode_seeds(Path(p["demos"]), first)
        except (FileNotFoundError, ValueError) as err:
            self.get_logger().error(str(err))
            raise SystemExit(2) from err
        cfg = BCConfig(**{k: v for k, v in own_batch(p).items() if k in ("lr", "batch_size", "width", "augment", "seed")})

        def announce(path: Path) -> None:
            self.weights_pub.publish(String(data=str(path.resolve())))

        try:
            learner = BC(cfg, self.bc_device)
            path = train_bc(
                learner,
                data,
                p["steps"],
                self.out_dir,
                p["checkpoint_every"],
                seeds,
                on_checkpoint=announce,
                keep_checkpoints=p["keep_checkpoints"],
            )
        except ValueError as err:  # a checkpoint to resume from that cannot be read or does not fit
            self.get_logger().error(str(err))
            raise SystemExit(2) from err
        self.get_logger().info(f"trained bc on {len(data)} picks for {p['steps']} updates: {path}")
        raise SystemExit(0)


def main() -> None:
    """ros2 run pickcell trainer"""
    runtime.run(TrainerNode, spin=TrainerNode.spin, executor_type=SenderExecutor)
