"""Who sent a message: publisher GIDs taken through rcl with each message, over real DDS in
this process, and named from the graph (waiting for a node the graph does not name yet)."""

from __future__ import annotations

import time

import rclpy
from domains import free_domain_id
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.topic_endpoint_info import TopicEndpointInfo
from sensor_msgs.msg import Image

from pickcell.graph import processes
from pickcell.senders import UNKNOWN_NODE, Publishers, SenderExecutor, only_from, sender_subscription

LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_each_message_comes_with_its_publishers_gid_and_only_the_named_node_is_taken():
    context = rclpy.Context()
    processes.init_ros(free_domain_id() + 31, context)
    try:
        make = lambda name, ns="/": rclpy.create_node(name, namespace=ns, context=context)  # noqa: E731
        listener, camera, rogue = make("listener"), make("camera", "/cell_0"), make("rogue")
        taken, refused = [], []
        publishers = Publishers(listener)
        topic = "/cell_0/camera/color/image_raw"
        callback = only_from(publishers, topic, "/cell_0/camera", lambda m, gid: taken.append((m.height, gid)), refused.append)
        sub = sender_subscription(listener, Image, topic, callback, LATCHED)
        genuine, forged = camera.create_publisher(Image, topic, LATCHED), rogue.create_publisher(Image, topic, LATCHED)
        executor = SenderExecutor(context=context)
        executor.add_node(listener)
        deadline = time.monotonic() + 20.0
        while (len(taken) < 3 or len(refused) < 3) and time.monotonic() < deadline:
            genuine.publish(Image(height=1, data=bytes(77_000)))  # a 160 px frame's size
            forged.publish(Image(height=2))
            executor.spin_once(timeout_sec=0.05)
        assert len(taken) >= 3 and {h for h, _ in taken} == {1}
        assert len(refused) >= 3 and set(refused) == {"/rogue"}
        assert publishers.names[taken[0][1]] == "/cell_0/camera"
        assert not any(sub.sender_lost.values())  # nothing overflowed its queue of 10
        executor.shutdown()
    finally:
        context.try_shutdown()


class _Graph:
    """A node's graph queries, answering "unknown node" for the first ``late`` queries (the
    node's announcement not in yet), then the node's name."""

    def __init__(self, late: int) -> None:
        self.late, self.queries = late, 0

    def get_publishers_info_by_topic(self, topic: str) -> list[TopicEndpointInfo]:
        self.queries += 1
        name, ns = (UNKNOWN_NODE, "_NODE_NAMESPACE_UNKNOWN_") if self.queries <= self.late else ("executor", "/cell_0")
        return [TopicEndpointInfo(node_name=name, node_namespace=ns, endpoint_gid=list(range(16)))]


def test_a_publisher_the_graph_does_not_name_yet_is_waited_for_and_a_stranger_costs_one_wait():
    gid = bytes(range(16))
    late = Publishers(_Graph(late=5))
    assert late.name("/cell_0/episode", gid) == "/cell_0/executor"  # after five queries, well within the wait
    never = Publishers(_Graph(late=10**9))
    started = time.monotonic()
    assert never.name("/cell_0/episode", gid).startswith("an unknown publisher")
    waited_s = time.monotonic() - started
    assert never.name("/cell_0/episode", gid).startswith("an unknown publisher")  # no second wait
    assert time.monotonic() - started < waited_s + 0.5
