"""Peers that cannot match, found from the graph instead of from per-entity middleware events.

rclpy gives every subscription and publisher two event handlers by default (incompatible QoS,
incompatible type: each warns once a peer that cannot match is discovered). Each is one more
entity that the single-threaded executor puts in its wait set at every wake-up: 26 in an
actor node, about a quarter of its CPU time in an episode (README, "Node graph"). A node
built on ``GraphWarnings`` makes its publishers and subscriptions without them, and warns of
the same peers from the graph instead: every CHECK_S (a timer), for each of its topics, a peer
whose QoS cannot match its own (``rclpy.qos.qos_check_compatible``) or whose type differs is
warned of once, in the words of rclpy's own handlers, with the peer's node named.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, qos_check_compatible

CHECK_S = 2.0  # the graph is looked at this often (a peer's warning comes within it of its discovery)


def mismatch(topic: str, ours, peer, ours_publishes: bool) -> str:
    """The warning of a peer that cannot match our endpoint on ``topic`` (both
    ``TopicEndpointInfo``s, as the graph gives them: their QoS durations alike; ours a
    publisher if ``ours_publishes``), '' if it can."""
    if peer.topic_type != ours.topic_type:
        side = "sent to" if ours_publishes else "received from"
        return f"Incompatible type on topic '{topic}' ({peer.topic_type}), no messages will be {side} it."
    writer, reader = (ours, peer) if ours_publishes else (peer, ours)
    compatibility, reason = qos_check_compatible(writer.qos_profile, reader.qos_profile)
    if compatibility != QoSCompatibility.ERROR:
        return ""
    if ours_publishes:
        return f"New subscription discovered on topic '{topic}', requesting incompatible QoS. No messages will be sent to it. {reason}"
    return f"New publisher discovered on topic '{topic}', offering incompatible QoS. No messages will be received from it. {reason}"


class GraphWarnings(Node):
    """A node (mixed in before ``Node`` or ``LifecycleNode``) whose publishers and
    subscriptions have no default event handlers, and that warns of peers that cannot match
    them from the graph (see the module)."""

    def create_publisher(self, *args, **kwargs):
        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        publisher = super().create_publisher(*args, **kwargs)
        self._watch_graph()
        return publisher

    def create_subscription(self, *args, **kwargs):
        kwargs.setdefault("event_callbacks", SubscriptionEventCallbacks(use_default_callbacks=False))
        subscription = super().create_subscription(*args, **kwargs)
        self._watch_graph()
        return subscription

    def _watch_graph(self) -> None:
        """Start the graph check once (the first endpoint comes while Node.__init__ runs)."""
        if getattr(self, "_graph_timer", None) is None and getattr(self, "_clock", None) is not None:
            self.mismatches_warned: set[tuple[str, bytes]] = set()  # (topic, peer GID) warned of
            self._graph_timer = self.create_timer(CHECK_S, self.check_graph)

    def check_graph(self) -> None:
        """Warn once of each peer of our publishers and subscriptions that cannot match."""
        me = (self.get_name(), self.get_namespace())
        sides = [(p.topic_name, True) for p in self.publishers] + [(s.topic_name, False) for s in self.subscriptions]
        for topic, publishes in dict.fromkeys(sides):
            writers, readers = self.get_publishers_info_by_topic(topic), self.get_subscriptions_info_by_topic(topic)
            mine, peers = (writers, readers) if publishes else (readers, writers)
            for ours in (i for i in mine if (i.node_name, i.node_namespace) == me):
                for peer in peers:
                    key = (topic, bytes(peer.endpoint_gid))
                    warning = "" if key in self.mismatches_warned else mismatch(topic, ours, peer, publishes)
                    if warning:
                        self.mismatches_warned.add(key)
                        self.get_logger().warning(f"{warning} (from {peer.node_namespace.rstrip('/')}/{peer.node_name})")
