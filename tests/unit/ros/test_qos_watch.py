"""A node built on ``qos_watch.GraphWarnings``, over real DDS in this process: its endpoints
have no event handlers in the executor's wait set, and it still warns, once each and within
two checks, of a publisher offering an incompatible QoS, of a subscription requesting one,
and of a publisher of another type; compatible peers are not warned of."""

from __future__ import annotations

import time

import rclpy
from domains import free_domain_id
from rclpy.event_handler import EventHandler
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from std_msgs.msg import Int32, String

from pickcell.graph import processes
from pickcell.qos_watch import CHECK_S, GraphWarnings


class Watched(GraphWarnings, Node):
    """A reliable subscription on /w/in, a reliable publisher on /w/out; its warnings kept."""

    def __init__(self, context: rclpy.Context) -> None:
        super().__init__("watched", context=context)
        self.create_subscription(String, "/w/in", lambda msg: None, QoSProfile(depth=5))
        self.create_publisher(String, "/w/out", qos_profile_sensor_data)
        self.warnings: list[str] = []
        self.get_logger().warning = self.warnings.append


def test_peers_that_cannot_match_are_warned_of_once_from_the_graph_without_event_handlers():
    contexts = [rclpy.Context() for _ in range(3)]  # three participants: one may not hold two types of a topic
    for context in contexts:
        processes.init_ros(free_domain_id() + 13, context)
    executor = SingleThreadedExecutor(context=contexts[0])
    watched = Watched(contexts[0])
    peer, other = (rclpy.create_node(name, context=c) for name, c in (("peer", contexts[1]), ("other", contexts[2])))
    executor.add_node(watched)
    try:
        assert not [w for w in watched.waitables if isinstance(w, EventHandler)]
        assert [w for w in peer.waitables if isinstance(w, EventHandler)]  # (what rclpy gives a plain node)
        peer.create_publisher(String, "/w/in", QoSProfile(depth=5))  # compatible: not warned of
        peer.create_publisher(String, "/w/in", qos_profile_sensor_data)  # best effort to a reliable reader
        peer.create_subscription(String, "/w/out", lambda msg: None, QoSProfile(depth=5))  # reliable from best effort
        other.create_publisher(Int32, "/w/in", QoSProfile(depth=5))  # another type
        end = time.monotonic() + 3 * CHECK_S
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert sorted(watched.warnings) == sorted(
            [
                "Incompatible type on topic '/w/in' (std_msgs/msg/Int32), no messages will be received from it. (from /other)",
                "New publisher discovered on topic '/w/in', offering incompatible QoS. No messages will be received from it. "
                "ERROR: Best effort publisher and reliable subscription; (from /peer)",
                "New subscription discovered on topic '/w/out', requesting incompatible QoS. No messages will be sent to it. "
                "ERROR: Best effort publisher and reliable subscription; (from /peer)",
            ]
        )
    finally:
        executor.shutdown()
        for node in (watched, peer, other):
            node.destroy_node()
        for context in contexts:
            rclpy.try_shutdown(context=context)
