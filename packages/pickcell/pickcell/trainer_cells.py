"""The trainer node's cells: each one's ROS handles (``CellLinks``, beside its core
``CellStream``), and the part of the node that takes cells in and drops them: this graph's
own, and (remote_cells) those of other commands or hosts that show up on the domain."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rclpy.client import Client
from rclpy.parameter_client import AsyncParameterClient
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String

from pickcell.images import COMPRESSED_SUFFIX
from pickcell.qos import LATCHED, LATCHED_LAST, RESULTS_TAKEN
from pickcell.senders import only_from, sender_subscription
from pickcell_core.learning.cell_stream import CellStream
from pickcell_core.refusals import Refusal
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC
from pickcell_interfaces.msg import EpisodeEvent, PickResult
from pickcell_interfaces.srv import ComputeReward, ResetScene

REMOTE_CELL = re.compile(r"(/[A-Za-z][A-Za-z0-9_]*)*/cell_[0-9]+")  # the namespace of a cell, on any host
RESET_TYPE = "pickcell_interfaces/srv/ResetScene"
FIND_CELLS_S = 1.0  # how often the graph is looked through for cells that joined (remote_cells)
RETRY_DROPPED_S = 60.0  # a candidate cell that was dropped is tried again after this long
# The topics a cell's transitions come from and the node of the cell that alone may publish each.
OWN_PUBLISHERS = {
    COLOR_TOPIC: "camera",
    COLOR_TOPIC + COMPRESSED_SUFFIX: "camera",
    COLOR_INFO_TOPIC: "camera",
    "pick_result": "executor",
    "episode": "executor",
}


@dataclass
class CellLinks:
    """The trainer's handles of one cell's nodes and what it sent them last."""

    reset_client: Client
    reward_client: Client
    policy_params: AsyncParameterClient
    reward_params: AsyncParameterClient
    executor_params: AsyncParameterClient
    weights_pub: Publisher
    subscriptions: dict[str, Subscription] = field(default_factory=dict)  # by topic (in its namespace); destroyed when it is dropped
    weights_data_pub: Publisher | None = None  # made when weights go out as data: its depth is their chunks
    reset_future: Future | None = None  # the reset asked for last
    sent_epsilon: tuple[float, float] | None = None  # (epsilon, temperature) its policy node was sent last
    sent_lambdas: tuple[float, float, str] | None = None  # (lambda1, lambda2, style_on) its reward node was sent last
    failure_asked: bool = False  # (a cell of another command) its executor was asked for its failure rule


class CellRoster:
    """The trainer node's cells (a part of ``TrainerNode``: ``cells`` and ``links`` by index)."""

    def add_cell(self, ns: str) -> None:
        """Learn from the cell in namespace ``ns`` too: its streams, services and parameter
        clients; it gets the newest weights at once."""
        c = len(self.cells)
        cell = CellStream(ns, removed_per_attempt=int(self.p["failure"] == "discard"))  # (a miss takes a parcel away too)
        links = CellLinks(
            self.create_client(ResetScene, f"{ns}/reset_scene"),
            self.create_client(ComputeReward, f"{ns}/compute_reward"),
            AsyncParameterClient(self, f"{ns}/policy"),
            AsyncParameterClient(self, f"{ns}/reward"),
            AsyncParameterClient(self, f"{ns}/executor"),
            self.create_publisher(String, f"{ns}/policy/weights", LATCHED),
        )
        compressed = self.p["image_transport"] == "compressed"
        frames = COLOR_TOPIC + (COMPRESSED_SUFFIX if compressed else "")
        streams = (
            (frames, CompressedImage if compressed else Image, self.on_frame, self.frames_qos),
            (COLOR_INFO_TOPIC, CameraInfo, self.on_camera_info, LATCHED_LAST),
            ("pick_result", PickResult, self.on_result, RESULTS_TAKEN),
            ("episode", EpisodeEvent, self.on_episode, LATCHED),
        )
        for topic, msg_type, handle, qos in streams:
            on_message = self.own(c, ns, topic, handle)
            links.subscriptions[topic] = sender_subscription(self, msg_type, f"{ns}/{topic}", on_message, qos)
        self.cells.append(cell)
        self.links.append(links)
        self.send_weights(links, ns)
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

    def live_cells(self) -> list[int]:
        """The indices of the cells not dropped (candidates included)."""
        return [c for c, cell in enumerate(self.cells) if not cell.gone]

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
        for topic in (COLOR_INFO_TOPIC, "episode"):
            nodes = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in self.get_publishers_info_by_topic(f"{ns}/{topic}")}
            if f"{ns}/{OWN_PUBLISHERS[topic]}" not in nodes:
                return False
        return True

    def policy_listens(self, c: int) -> bool:
        """A policy node subscribes to cell ``c``'s colour frames."""
        topic = f"{self.cells[c].ns}/camera/color/image_raw"
        return any(i.node_name == "policy" for i in self.get_subscriptions_info_by_topic(topic))

    def drop_cell(self, c: int, why: str) -> None:
        """Cell ``c`` did not answer like a cell: forget it (its seed goes to the next cell that
        starts an episode), try it again after RETRY_DROPPED_S."""
        cell, links = self.cells[c], self.links[c]
        seed = cell.drop()
        if seed is not None:
            self.seeds.hand_back(seed)
        self.dropped_ns[cell.ns] = time.monotonic()
        for sub in links.subscriptions.values():
            self.destroy_subscription(sub)
        self.destroy_client(links.reset_client)
        self.destroy_client(links.reward_client)
        self.get_logger().warning(f"dropped {cell.ns} ({why}): it does not count as a cell; tried again in {RETRY_DROPPED_S:.0f} s")

    def check_failure_rules(self) -> None:
        """Ask the executor of each cell of another command for its failure rule, once its
        parameter services answer; one that differs from this run's is refused once, with the
        option that fixes it, and the cell dropped (transitions of two rules do not mix; an
        episode it began meanwhile goes to another cell)."""
        for c, (cell, links) in enumerate(zip(self.cells, self.links, strict=True)):
            if c < self.p["cells"] or cell.gone or links.failure_asked or not links.executor_params.services_are_ready():
                continue
            links.failure_asked = True
            future = links.executor_params.get_parameters(["failure"])
            future.add_done_callback(lambda f, c=c: self.on_failure_rule(c, f))

    def on_failure_rule(self, c: int, future: Future) -> None:
        """The failure rule of cell ``c``'s executor came: a cell of another rule is dropped."""
        cell, rule = self.cells[c], self.p["failure"]
        values = future.result().values if future.result() is not None else []
        theirs = values[0].string_value if values else ""
        if cell.gone or theirs in ("", rule):  # ('': not a parameter of it; the checks of its results hold)
            return
        why = f"its executor's failure rule is {theirs}, this run's is {rule}"
        self.get_logger().error(f"{cell.ns}: {why}: start its cells with `pickcell cells --failure {rule}`")
        self.diagnostics.fail(f"{cell.ns}: {why}")
        self.drop_cell(c, why)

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
