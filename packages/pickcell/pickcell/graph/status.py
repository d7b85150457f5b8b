"""What `pickcell status` reads: every node's latest /diagnostics status on a domain, and the
nodes seen there that report none."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor

from pickcell.diagnostics import QOS, TOPIC
from pickcell.graph import processes
from pickcell_core.health import LEVEL_NAMES, OK

PROBE_NAME = "_pickcell_status"  # hidden (a leading underscore): `ros2 node list` leaves it out


@dataclass
class NodeHealth:
    """One node's latest status (level None: the node is on the graph but reports none)."""

    name: str
    level: int | None = None
    message: str = ""
    values: dict[str, str] = field(default_factory=dict)

    @property
    def level_name(self) -> str:
        return "no diagnostics" if self.level is None else LEVEL_NAMES.get(self.level, str(self.level))

    def summary(self) -> str:
        """Its rates and refusal count, as one short text."""
        rates = [f"{k.removesuffix('_per_s')} {v}/s" for k, v in self.values.items() if k.endswith("_per_s")]
        refused = self.values.get("refused", "")
        return ", ".join([*rates, *([f"{refused} refused"] if refused and refused != "0" else [])])


def read_health(domain_id: int, discovery: str, listen_s: float) -> list[NodeHealth]:
    """Listen to /diagnostics on ``domain_id`` for ``listen_s``: each reporting node's latest
    status, then the other (not hidden) nodes seen, sorted by name."""
    context = rclpy.Context()
    processes.init_ros(domain_id, context, discovery)
    try:
        node = rclpy.create_node(PROBE_NAME, context=context, enable_rosout=False, start_parameter_services=False)
        latest: dict[str, NodeHealth] = {}

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for s in msg.status:
                level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                latest[s.name] = NodeHealth(s.name, level, s.message, {kv.key: kv.value for kv in s.values})

        node.create_subscription(DiagnosticArray, TOPIC, on_diagnostics, QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + listen_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        seen = {f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces() if not name.startswith("_")}
        node.destroy_node()
    finally:
        context.try_shutdown()
    silent = [NodeHealth(name) for name in seen - latest.keys()]
    return sorted([*latest.values(), *silent], key=lambda h: h.name)


def healthy(nodes: list[NodeHealth]) -> bool:
    """Some node reports, and every one that does is OK."""
    reporting = [n for n in nodes if n.level is not None]
    return bool(reporting) and all(n.level == OK for n in reporting)
