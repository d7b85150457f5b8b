"""Two cells up: the global /tf_static (where tf2, RViz and Foxglove look, unremapped) holds both
cells' camera frames under their prefixes, and the node list (what
`ros2 node list` shows: hidden nodes left out) holds only the nodes the README names."""

from __future__ import annotations

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from tf2_msgs.msg import TFMessage

from pickcell.cell_nodes import CELL_NODES
from pickcell.graph import processes
from pickcell_core.sim.frames import CAMERA_FRAME

from .conftest import free_domain_id, spin_until

# as tf2's static listener reads /tf_static: each cell's executor latches one message there, and a
# reader one deep keeps only the last to arrive (seen: one cell's frames missing)
STATIC_LISTENER = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
README_NODES = {"executor", "camera", "reward", "expert", "policy", "recorder", "play", "view", "trainer", "discriminator"}


def test_two_cells_share_one_tf_tree_and_list_only_the_readme_nodes(tmp_path):
    domain = free_domain_id() + 37
    g = processes.Graph(cells=2, actor="expert", domain_id=domain, log_dir=tmp_path)
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    static: dict[str, str] = {}  # child frame -> parent
    parents = lambda m: static.update({t.child_frame_id: t.header.frame_id for t in m.transforms})  # noqa: E731
    probe.create_subscription(TFMessage, "/tf_static", parents, STATIC_LISTENER)
    try:
        g.start()
        cameras = {f"cell_{c}/{CAMERA_FRAME}" for c in range(2)}
        spin_until(probe, lambda: cameras <= static.keys(), 60, g)
        assert {static[f"cell_{c}/{CAMERA_FRAME}"] for c in range(2)} == {"cell_0/base_link", "cell_1/base_link"}
        assert all(frame.split("/")[0] in ("cell_0", "cell_1") for frame in [*static, *static.values()])
        nodes = lambda: {(ns, n) for n, ns in probe.get_node_names_and_namespaces() if not n.startswith("_")}  # noqa: E731
        expected = {(f"/cell_{c}", n) for c in range(2) for n in (*CELL_NODES, "expert")} | {("/", "probe")}
        spin_until(probe, lambda: expected <= nodes(), 60, g)
        assert nodes() == expected, nodes() - expected
        assert {n for _, n in nodes()} - {"probe"} <= README_NODES
    finally:
        g.stop()
        probe.destroy_node()
        rclpy.try_shutdown()
