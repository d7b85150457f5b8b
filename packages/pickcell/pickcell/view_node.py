"""view: the running graph over the Foxglove WebSocket protocol (what foxglove_bridge serves on
a ROS install; it is not on the package index), for Foxglove to show the cell live.

Every topic of the graph (but ``/rosout`` and ``/parameter_events``) becomes a channel as it
appears (looked for every ``discover_every_s``): its messages go out as they came (CDR, with the
topic's type as a ``ros2msg`` schema: the full definition, as ros2 bag's MCAP files hold it), so
Foxglove decodes them as it does a bag's: colour, depth and Q-map images, tf and tf_static,
robot_description, joint_states, pick results, episode events, /diagnostics. Each topic is
read with its publishers' reliability and durability (``qos.like_publishers``): a client gets
tf_static and robot_description when it subscribes. The server listens on ``host`` (127.0.0.1
by default: this host only) at ``port``; a topic whose type is not known (no definition on this
install) is skipped, and logged once.
"""

from __future__ import annotations

import time
from pathlib import Path

import foxglove
from ament_index_python.packages import get_package_share_directory
from rosbags.typesys.base import TypesysError

from pickcell import runtime
from pickcell.conversions import message_type
from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, ParameterError, declare_all
from pickcell.qos import like_publishers
from pickcell.qos_watch import GraphWarnings
from pickcell_core.data.bags import pickcell_typestore

SKIPPED = ("/rosout", "/parameter_events")
DEPTH = 100  # messages of a topic queued for the server (it keeps what a slow client cannot take yet)
PARAMS = (
    Param("host", "127.0.0.1", "Address the WebSocket server listens on (127.0.0.1: this host only; 0.0.0.0: every interface)"),
    Param("port", 8765, "Its TCP port (Foxglove's default 8765; 0: any free one, logged)", 0, 65535),
    Param("discover_every_s", 1.0, "How often the graph is looked through for new topics, s", 0.1, 60.0),
)


class ViewNode(GraphWarnings):
    """Serves every topic of the graph to Foxglove clients."""

    def __init__(self) -> None:
        super().__init__("view")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.store = pickcell_typestore([Path(get_package_share_directory("pickcell_interfaces")) / "msg"])
        try:
            self.server = foxglove.start_server(name="pickcell", host=p["host"], port=p["port"])
        except RuntimeError as err:
            raise ParameterError(f"cannot serve on {p['host']}:{p['port']}: {err}") from err
        self.channels: dict[str, foxglove.Channel] = {}
        self.unknown: set[str] = set()
        self.get_logger().info(f"serving the graph to Foxglove at ws://{p['host']}:{self.server.port}")
        runtime.steady_timer(self, p["discover_every_s"], self.discover)

    def discover(self) -> None:
        """A channel and a subscription for every topic that appeared (with a publisher) since the last look."""
        for topic, types in self.get_topic_names_and_types():
            if topic in SKIPPED or topic in self.channels or topic in self.unknown:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:  # seen through a subscriber only: its publishers' QoS is not known yet
                continue
            msgtype = types[0]
            try:
                definition, _ = self.store.generate_msgdef(msgtype, ros_version=2)
            except TypesysError:
                self.unknown.add(topic)
                self.get_logger().warning(f"not serving {topic}: its type {msgtype} is not known here")
                continue
            schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=definition.encode())
            self.channels[topic] = foxglove.Channel(topic, message_encoding="cdr", schema=schema)
            qos, _ = like_publishers(publishers, DEPTH)
            self.create_subscription(message_type(msgtype), topic, lambda raw, t=topic: self.forward(t, raw), qos, raw=True)
            self.diagnostics.count("topics")

    def forward(self, topic: str, raw: bytes) -> None:
        self.channels[topic].log(raw, log_time=time.time_ns())
        self.diagnostics.count("messages")

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main() -> None:
    """ros2 run pickcell view [--ros-args -p port:=8765]"""
    runtime.run(ViewNode)
