"""recorder: writes chosen topics into rosbag2 directories (MCAP), one per episode.

Subscribes to each topic in ``topics`` as soon as it appears in the graph (serialised,
with the publishers' reliability), and writes ``output_dir/episode_NNNN_seed_S/``: a
rosbag2 directory opened at each episode's start and closed at its end, so a crash
loses at most the episode in progress. Each topic is stored with its publishers' QoS
profiles (as ``ros2 bag record`` does), so that playback offers the same durability and
reliability. A bag closed before its episode's end (the next episode started, or the
recorder was stopped: a node of the cell died) is marked incomplete (``_incomplete``
name, ``custom_data``). A latched topic's last message (tf_static, robot_description,
camera_info) opens every bag, as a subscriber joining then would get it. Stops cleanly on
SIGINT/SIGTERM, after writing what had reached it (for at most DRAIN_S). A recorder
started during an episode (after its predecessor died) records from the next episode on:
episode events sent before its start (by their DDS source time, wall clock whatever the
stamps' clock) are the topic's history. Pick results are latched for an episode's worth
(``qos.RESULTS``), so that results sent before the executor matched this recorder's reader
still reach it; what a history holds from before the open bag's episode started (or before
the recorder started) is not recorded. An ended episode's bag closes close_delay_s after its
end once it holds every pick result the end counts (its attempts), or RESULTS_WAIT_S later
without them (history comes late to a reader that joined late, on a loaded machine). Under use_sim_time a bag's
message times are the cell's simulated clock (as `ros2 bag record --use-sim-time`).
What a killed recorder left is rebuilt by pickcell_core.data.bags.repair_bags (`pickcell bag
repair`, and a supervisor before it starts the recorder again).
"""

from __future__ import annotations

import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rclpy.qos import QoSProfile
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from pickcell import runtime
from pickcell.conversions import message_type
from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, ParameterError, declare_all
from pickcell.qos import LATCHED, RESULTS_LIVE, like_publishers
from pickcell.qos_watch import GraphWarnings
from pickcell_core.data.bags import BagWriter, pickcell_typestore, unused_path
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC
from pickcell_interfaces.msg import EpisodeEvent, PickResult

EPISODE_TYPES = ("pickcell_interfaces/msg/EpisodeEvent", "pickcell_interfaces/msg/PickResult")  # of one episode, never repeated
RECORDED_TOPICS = (COLOR_TOPIC, COLOR_INFO_TOPIC, "pick_result", "episode")  # the default
# --record-all: also what a viewer (Foxglove, RViz) needs to show the arm moving and the image placed
VIEWER_TOPICS = ("joint_states", "tf", "tf_static", "robot_description", "clock")
PARAMS = (
    Param("output_dir", "", "Folder for the episode bags (required); each episode gets a new sub-folder"),
    Param("topics", list(RECORDED_TOPICS), "Topics to record, relative to the node's namespace"),
    Param("close_delay_s", 1.0, "After an episode ends, wait this long for its last messages, s", 0.0, 60.0),
)
PENDING_NS = 2_000_000_000
SUBSCRIPTION_DEPTH = 1000  # a burst of an attempt's messages (physics outruns real time) waits for the writer
# joint_states and tf: an episode's worth (the executor's STATE_DEPTH), so that a recorder
# starved of CPU loses none of a burst (at 1000 one was lost under load)
STATE_TOPIC_DEPTH = 10_000
DRAIN_S = 1.0  # on SIGINT/SIGTERM, what already reached the recorder is written first, for at most this long
RESULTS_WAIT_S = 10.0  # an ended episode's bag waits at most this much longer for the results its end counts


class RecorderNode(GraphWarnings):
    """Records episodes of one cell."""

    def __init__(self) -> None:
        super().__init__("recorder")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        if not p["output_dir"]:
            raise ParameterError("parameter 'output_dir' of node 'recorder' is empty: say where to write the bags")
        self.output_dir = Path(p["output_dir"])
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.close_delay_s = p["close_delay_s"]
        self.topics = [self.resolve_topic_name(t) for t in p["topics"]]
        self.results_topic = self.resolve_topic_name("pick_result")
        self.bag_results = self.expected_results = 0  # pick results in the open bag; how many its end counts
        self.close_by_s = 0.0  # (monotonic) an ended episode's bag closes by then, results or not
        self.typestore = pickcell_typestore([Path(get_package_share_directory("pickcell_interfaces")) / "msg"])
        self.bag: BagWriter | None = None
        self.close_timer = None
        self.subscribed: dict[str, tuple[str, list[Qos]]] = {}  # topic -> type, its publishers' QoS
        self.pending: list[tuple[str, int, bytes, int]] = []  # (topic, receipt stamp, bytes, DDS source time)
        self.bag_episode = 0  # the episode id of the open bag
        self.bag_started_ns = 0  # the DDS source time of its STARTED event (wall clock)
        self.ended = False  # the episode of the open bag ended
        self.latched: dict[str, bytes] = {}  # the last message of each latched topic: every bag starts with it
        self.started_ns = time.time_ns()  # events sent before (DDS source time): history, not recorded
        self.create_subscription(EpisodeEvent, "episode", self.on_episode, LATCHED)
        self.create_subscription(PickResult, "pick_result", self.on_pick_result, RESULTS_LIVE)
        runtime.steady_timer(self, 0.2, self.subscribe_new_topics)

    def subscribe_new_topics(self) -> None:
        """Subscribe to the wanted topics whose publishers have appeared since the last
        look, with the publishers' reliability and durability."""
        for topic, types in self.get_topic_names_and_types():
            if topic not in self.topics or topic in self.subscribed:
                continue
            msgtype = types[0]
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:  # seen through a subscriber only: its publishers' QoS is not known yet
                continue
            depth = STATE_TOPIC_DEPTH if topic.rsplit("/", 1)[-1] in ("joint_states", "tf") else SUBSCRIPTION_DEPTH
            qos, latched = like_publishers(publishers, depth)
            callback = lambda raw, info, t=topic: self.on_message(t, raw, info)  # noqa: E731
            self.create_subscription(message_type(msgtype), topic, callback, qos, raw=True)
            self.subscribed[topic] = (msgtype, [bag_qos(i.qos_profile) for i in publishers])
            if latched and msgtype not in EPISODE_TYPES:  # (events and results: each bag has its own)
                self.latched.setdefault(topic, b"")
            self.get_logger().info(f"recording {topic} [{msgtype}]")

    def on_message(self, topic: str, raw: bytes, info: dict) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if topic in self.latched:
            self.latched[topic] = raw
        elif info["source_timestamp"] < (self.bag_started_ns if self.bag is not None else self.started_ns):
            return  # a latched topic's history from before this episode (or this recorder) began
        if self.bag is not None:
            self.write(topic, now_ns, raw)
            self.diagnostics.count("messages")
        else:  # between episodes: keep the last moments, the next episode may claim them
            self.pending = [m for m in self.pending if m[1] > now_ns - PENDING_NS] + [(topic, now_ns, raw, info["source_timestamp"])]

    def write(self, topic: str, stamp_ns: int, raw: bytes) -> None:
        """One message into the open bag, with its topic's type and publishers' QoS."""
        msgtype, qos = self.subscribed[topic]
        self.bag.write(topic, msgtype, stamp_ns, raw, qos)
        self.bag_results += topic == self.results_topic

    def on_episode(self, msg: EpisodeEvent, info: dict) -> None:
        if info["source_timestamp"] < self.started_ns:
            if msg.event == EpisodeEvent.STARTED:
                self.get_logger().info(f"episode {msg.episode} (seed {msg.seed}) started before this recorder: not recorded")
            return
        if msg.event == EpisodeEvent.STARTED:
            self.close_bag()
            wanted = self.output_dir / f"episode_{msg.episode:04d}_seed_{msg.seed}"
            path = unused_path(wanted)
            if path != wanted:  # an executor started again counts from 1; or a second recorder on this folder
                self.get_logger().warning(f"{wanted} exists: recording episode {msg.episode} into {path.name}")
            self.bag, self.bag_episode, self.ended = BagWriter(path, self.typestore), msg.episode, False
            self.bag_results = 0
            self.diagnostics.set("bag", path.name)
            self.bag_started_ns = info["source_timestamp"]
            started_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec  # (rclpy's Time raises for a negative one)
            claimed = [(topic, stamp_ns, raw) for topic, stamp_ns, raw, sent_ns in self.pending if sent_ns >= self.bag_started_ns]
            fresh = {topic for topic, _, _ in claimed}  # written below
            for topic, raw in self.latched.items():  # what a late subscriber gets: tf_static, robot_description, ...
                if raw and topic not in fresh:
                    self.write(topic, started_ns, raw)
            for topic, stamp_ns, raw in claimed:  # sent after this event, arrived before it did
                self.write(topic, max(stamp_ns, started_ns), raw)
            self.pending = []
            self.get_logger().info(f"episode {msg.episode} (seed {msg.seed}, {msg.mode}) -> {path}")
        elif msg.event == EpisodeEvent.ENDED:
            self.episode_ended(msg.episode, msg.attempts)

    def on_pick_result(self, msg: PickResult) -> None:
        """An episode's last result ends it too: its end event can be lost (an executor
        killed before the event's delivery was repaired)."""
        if msg.done:
            self.episode_ended(msg.episode, msg.step + 1)

    def episode_ended(self, episode: int, results: int) -> None:
        """Close the open bag, if it is that episode's (once), after close_delay_s once it holds
        ``results`` pick results (if it records them), or RESULTS_WAIT_S later."""
        if self.bag is not None and episode == self.bag_episode and not self.ended:
            self.ended = True
            self.expected_results = results if self.results_topic in self.topics else 0
            self.close_by_s = time.monotonic() + self.close_delay_s + RESULTS_WAIT_S
            self.close_timer = runtime.steady_timer(self, max(self.close_delay_s, 0.05), self.close_when_complete)

    def close_when_complete(self) -> None:
        if self.bag_results >= self.expected_results or time.monotonic() >= self.close_by_s:
            self.close_bag()

    def close_bag(self) -> None:
        """Finish the bag in progress, if any (marked incomplete if its episode did not end)."""
        if self.close_timer is not None:
            self.destroy_timer(self.close_timer)
            self.close_timer = None
        if self.bag is None:
            return
        bag, self.bag = self.bag, None
        path = bag.close(complete=self.ended)
        if self.ended:
            self.get_logger().info(f"closed {path}: {bag.counts}")
        else:
            self.get_logger().warning(f"closed {path}, marked incomplete (its episode did not end): {bag.counts}")

    def destroy_node(self) -> None:
        """Close the bag in progress before going (SIGINT/SIGTERM)."""
        self.close_bag()
        super().destroy_node()


def bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS profile as rosbag2 stores it (offered_qos_profiles)."""

    def time(duration) -> QosTime:
        return QosTime(*divmod(duration.nanoseconds, 1_000_000_000))

    return Qos(
        QosHistory(int(profile.history)),
        profile.depth,
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        time(profile.deadline),
        time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        time(profile.liveliness_lease_duration),
        profile.avoid_ros_namespace_conventions,
    )


def main() -> None:
    """ros2 run pickcell recorder"""
    runtime.run(RecorderNode, drain_s=DRAIN_S)
