"""A node's health on /diagnostics: one diagnostic_msgs/DiagnosticStatus a second.

As diagnostic_updater does for C++ nodes: the status is named after the node (its full
name), its hardware_id is the node's namespace (the cell), its level and message say
whether it refused or failed lately, and its key values hold the counts and rates of what it
handled and refused (``pickcell_core.health``). ``pickcell status`` reads them.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile

from pickcell import runtime
from pickcell_core.health import Health

TOPIC = "/diagnostics"
PERIOD_S = 1.0
QOS = QoSProfile(depth=10)


class Diagnostics:
    """Counts and refusals of ``node`` (from any of its threads), published every PERIOD_S."""

    def __init__(self, node: Node) -> None:
        self.node, self.health, self.lock = node, Health(), threading.Lock()
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC, QOS)
        runtime.steady_timer(node, PERIOD_S, self.publish)

    def count(self, what: str, n: int = 1) -> None:
        with self.lock:
            self.health.count(what, n)

    def refuse(self, kind: str, reason: str) -> None:
        with self.lock:
            self.health.refuse(kind, reason, time.monotonic())

    def fail(self, message: str) -> None:
        with self.lock:
            self.health.fail(message, time.monotonic())

    def problem(self, text: str) -> None:
        """A standing condition that keeps the node from its work (ERROR while it holds; '' clears it)."""
        with self.lock:
            self.health.problem = text

    def set(self, key: str, value: object) -> None:
        """A fact of this node's own (weights step, episode ...), reported as text."""
        with self.lock:
            self.health.values[key] = str(value)

    def publish(self) -> None:
        with self.lock:
            level, message, values = self.health.report(time.monotonic())
        status = DiagnosticStatus(level=bytes([level]), name=self.node.get_fully_qualified_name(), message=message)
        status.hardware_id = self.node.get_namespace().strip("/")
        status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(msg)
