"""play: a recorded episode bag published as its cell did, so that a node downstream (a
policy) acts on recorded frames with no simulator and no executor running.

Each topic of the bag is published in this node's namespace, the recorded cell's namespace
dropped (``/cell_0/camera/color/image_raw`` -> ``camera/color/image_raw``): camera_info,
tf_static and robot_description latched (their last message, first), the episode events
latched as the executor sends them, the rest reliable. The executor's pick results are not
played. ``pace`` (``pickcell_core.data.playback``): ``recorded`` keeps the recorded gaps
(divided by ``rate``); ``consumer`` publishes the next frame of the episode once the consumer
answered for the last one on ``answer_topic`` (a ``PickPoint`` stamped with the frame, the
policy's ``policy/pick``), or ``frame_wait_s`` passed. Play starts once the colour topic has a
reader and every reader of a played topic matched (at most ``match_wait_s``), and the node exits after the last message (``linger_s``
later, for latched readers), logging the frames left unanswered. For a policy to act on it:
``camera_node:=play executor_node:=play send_goals:=false``.
"""

from __future__ import annotations

import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rclpy.qos import QoSProfile

from pickcell import runtime
from pickcell.conversions import message_type
from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, ParameterError, declare_all
from pickcell.qos import LATCHED, LATCHED_LAST
from pickcell.qos_watch import GraphWarnings
from pickcell_core.data.bags import pickcell_typestore
from pickcell_core.data.playback import EPISODE_TOPIC, LATCHED_TOPICS, NOT_PLAYED, PACES, Schedule, read_episode
from pickcell_core.topics import COLOR_TOPIC
from pickcell_interfaces.msg import PickPoint

TICK_S = 0.005  # how often due messages are looked for
PARAMS = (
    Param("bag", "", "The episode bag (rosbag2 folder) to play (required)"),
    Param("pace", "recorded", "recorded: the recorded gaps / rate; consumer: each frame once the last was answered", choices=PACES),
    Param("rate", 1.0, "recorded pace: speed factor of the recorded gaps", 0.01, 1000.0),
    Param("answer_topic", "policy/pick", "consumer pace: the consumer's PickPoint answers (stamped with the frame)"),
    Param("frame_wait_s", 30.0, "consumer pace: wait at most this long for an answer, s", 0.1, 3600.0),
    Param("match_wait_s", 10.0, "Wait at most this long for a reader of the colour topic before playing, s", 0.0, 3600.0),
    Param("linger_s", 1.0, "After the last message, stay this long (latched readers), s", 0.0, 60.0),
)


class PlayNode(GraphWarnings):
    """Publishes one episode bag at the recorded or the consumer's pace."""

    def __init__(self) -> None:
        super().__init__("play")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        msg_dirs = [Path(get_package_share_directory("pickcell_interfaces")) / "msg"]
        try:
            messages, types = read_episode(Path(p["bag"]).expanduser(), pickcell_typestore(msg_dirs))
            self.schedule = Schedule(messages, p["pace"], p["rate"], p["frame_wait_s"])
        except ValueError as err:
            raise ParameterError(f"bag {p['bag']!r}: {err}") from err
        played = {topic: kind for topic, kind in types.items() if topic not in NOT_PLAYED}
        self.pubs = {topic: self.create_publisher(message_type(kind), topic, self.qos(topic)) for topic, kind in played.items()}
        self.create_subscription(PickPoint, p["answer_topic"], self.on_answer, QoSProfile(depth=10))
        self.p, self.started_s, self.ended_s = p, time.monotonic(), None
        runtime.steady_timer(self, TICK_S, self.on_tick)

    @staticmethod
    def qos(topic: str) -> QoSProfile:
        return LATCHED_LAST if topic in LATCHED_TOPICS else LATCHED if topic == EPISODE_TOPIC else QoSProfile(depth=10)

    def matched(self) -> bool:
        """The colour topic has a reader, and every reader the graph shows of a played topic has matched."""
        full = {topic: self.resolve_topic_name(topic) for topic in self.pubs}
        every = all(pub.get_subscription_count() >= self.count_subscribers(full[topic]) for topic, pub in self.pubs.items())
        return every and self.pubs[COLOR_TOPIC].get_subscription_count() >= 1

    def on_tick(self) -> None:
        now_s = time.monotonic()
        if self.schedule.played == 0 and not self.matched() and now_s - self.started_s < self.p["match_wait_s"]:
            return
        for m in self.schedule.due(now_s):
            self.pubs[m.topic].publish(m.raw)
            self.diagnostics.count("messages")
        if self.schedule.done() and self.ended_s is None:
            self.ended_s = now_s
            unanswered = self.schedule.unanswered
            self.get_logger().info(f"played {self.schedule.played} messages; {len(unanswered)} frames unanswered {unanswered or ''}")
        if self.ended_s is not None and now_s - self.ended_s >= self.p["linger_s"]:
            raise SystemExit(0)

    def on_answer(self, msg: PickPoint) -> None:
        if self.schedule.answered((msg.header.stamp.sec, msg.header.stamp.nanosec)):
            self.diagnostics.count("answers")
            self.on_tick()


def main() -> None:
    """ros2 run pickcell play --ros-args -p bag:=BAG"""
    runtime.run(PlayNode)
