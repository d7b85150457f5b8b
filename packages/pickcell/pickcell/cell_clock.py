"""A use_sim_time node's clock, driven from its cell's clock topic through a ClockMonitor
(pickcell_core.clock) instead of by rclpy's TimeSource, which sets the clock to every
message on the topic, whoever sends it. A node spun by a ``senders.SenderExecutor`` knows
each message's publisher, and so refuses one that keeps sending times not followed."""

from __future__ import annotations

import time

from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rclpy.time_source import CLOCK_TOPIC, TimeSource
from rosgraph_msgs.msg import Clock

from pickcell.senders import Publishers, sender_subscription
from pickcell_core.clock import ClockMonitor

# Ticks kept: rclpy's one by default (each tick taken costs a callback: a recorder under load,
# taking five of every burst while physics outruns real time, fell behind what it records);
# a node that checks frames against its clock keeps five (at one, a second publisher at
# 100 Hz overwrote nearly every tick of the executor before it was taken: the clock starved).
CLOCK_TICKS, CHECKING_CLOCK_TICKS = 1, 5
CELL_EXECUTOR = "executor"  # the node of a cell that publishes its clock


class CellClock:
    """Sets ``node``'s clock to the times its ClockMonitor follows; reports those it does not
    (WARN, rate-limited) with the topic's publishers other than the cell's executor. Made
    before the node's other subscriptions (as rclpy's own), so that a clock tick is taken
    before a frame that came with it."""

    def __init__(self, node: Node, ticks: int = CLOCK_TICKS) -> None:
        self.node, self.senders = node, Publishers(node)
        self.monitor = ClockMonitor(executor=f"{node.get_namespace().rstrip('/')}/{CELL_EXECUTOR}")
        self.topic = node.resolve_topic_name(CLOCK_TOPIC)
        for sub in list(node.subscriptions):  # the TimeSource's: it sets the clock to every message
            if isinstance(getattr(sub.callback, "__self__", None), TimeSource):
                node.destroy_subscription(sub)
        qos = QoSProfile(depth=ticks, reliability=ReliabilityPolicy.BEST_EFFORT)  # (as rclpy's: any publisher is heard)
        sender_subscription(node, Clock, self.topic, self.on_clock, qos)

    def on_clock(self, msg: Clock, sender: bytes | dict) -> None:
        """A tick, with its publisher's GID (under a SenderExecutor; rclpy's message info otherwise)."""
        name = self.senders.name(self.topic, sender) if isinstance(sender, bytes) else ""
        verdict = self.monitor.offer(msg.clock.sec, msg.clock.nanosec, time.monotonic(), name)
        if verdict.follow:
            self.node.get_clock().set_ros_time_override(Time(nanoseconds=verdict.time_ns, clock_type=ClockType.ROS_TIME))
        if verdict.report:
            self.node.get_logger().warning(f"clock {self.topic} {verdict.report}; {self.publishers()}")

    def publishers(self) -> str:
        """Who publishes the clock besides the cell's executor, as the graph says."""
        infos = self.node.get_publishers_info_by_topic(self.topic)
        own = self.node.get_namespace()
        others = sorted(
            f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos if (i.node_name, i.node_namespace) != (CELL_EXECUTOR, own)
        )
        if others:
            return "its publishers besides this cell's executor: " + ", ".join(others)
        return f"{len(infos)} publisher(s), none but this cell's executor known"
