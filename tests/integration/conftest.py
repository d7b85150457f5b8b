"""Graph fixtures: real node processes over real DDS, isolated per test session."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
import rclpy
from domains import free_domain_id
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from pickcell.graph import processes
from pickcell_core.topics import COLOR_TOPIC, DEPTH_TOPIC, SEGMENTATION_TOPIC

CAMERA_TOPICS = {"color": COLOR_TOPIC, "depth": DEPTH_TOPIC, "segmentation": SEGMENTATION_TOPIC}  # by part, as the fakes publish them

__all__ = ["free_domain_id"]  # the tests' domains, imported from here by the integration tests

BIN = Path(sys.executable).parent


def running_graph(g: processes.Graph):
    """Start ``g`` with a probe node on its domain; yield (g, probe); stop both."""
    rclpy.init(args=None, domain_id=g.domain_id)
    probe = Node("probe")
    g.start()
    yield g, probe
    g.stop()
    probe.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """One cell (executor, camera, reward, recorder, expert) in /cell_0 and a probe node."""
    logs, bags = tmp_path_factory.mktemp("logs"), tmp_path_factory.mktemp("bags")
    yield from running_graph(processes.Graph(cells=1, actor="expert", domain_id=free_domain_id(), log_dir=logs, record_dir=bags))


@pytest.fixture
def twin_camera(graph):
    """A node named like the cell's camera (a second graph's, or a stale one): the actors take
    its frames as their camera's, so what they refuse of them is refused for what it is."""
    node = Node("camera", namespace="/cell_0", start_parameter_services=False)  # (the real camera answers for its name)
    yield node
    node.destroy_node()


def spin_until(node: Node, condition, timeout_s: float = 60.0, graph=None) -> None:
    """Spin ``node`` until ``condition()``; fail after ``timeout_s`` (a hung graph)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if graph is not None:
            graph.check()
        assert time.monotonic() < deadline, "timed out"
        rclpy.spin_once(node, timeout_sec=0.05)


REACHED = {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured"}


def lifecycle(probe: Node, node: str, transition: str = "", graph=None) -> str:
    """As ``ros2 lifecycle set NODE TRANSITION`` (change_state by label), then ``ros2
    lifecycle get NODE``: the state ``node`` (a full name) is in. A request lost to a service
    matched only now is sent again once get_state shows it did not arrive."""
    change = probe.create_client(ChangeState, f"{node}/change_state")
    get = probe.create_client(GetState, f"{node}/get_state")

    def state() -> str:
        for _ in range(30):  # a minute at most
            asked, until = get.call_async(GetState.Request()), time.monotonic() + 2.0
            spin_until(probe, lambda a=asked, u=until: a.done() or time.monotonic() > u, graph=graph)
            if asked.done():
                return asked.result().current_state.label
        raise AssertionError(f"{node}: no answer from get_state")

    spin_until(probe, lambda: change.service_is_ready() and get.service_is_ready(), graph=graph)
    now = state()
    for _ in range(3 if transition else 0):
        if now == REACHED[transition]:
            break
        sent, until = change.call_async(ChangeState.Request(transition=Transition(label=transition))), time.monotonic() + 10
        spin_until(probe, lambda s=sent, u=until: s.done() or time.monotonic() > u, 20, graph)
        assert not sent.done() or sent.result().success, f"{node}: {transition} from {now} failed"
        now = state()
    probe.destroy_client(change)
    probe.destroy_client(get)
    return now


def check_parameter_sets(probe: Node, node: str, runtime: set[str]) -> set[str]:
    """Set every declared parameter of ``node`` (a full name) to the value it has: those in
    ``runtime`` must be accepted, every other one refused as read-only or fixed at
    start-up (use_sim_time too: rclpy declares it on every node). The names of the
    parameters tried."""
    client = AsyncParameterClient(probe, node)
    spin_until(probe, client.services_are_ready)
    listed = client.list_parameters()
    spin_until(probe, listed.done)
    names = sorted(listed.result().result.names)
    got = client.get_parameters(names)
    spin_until(probe, got.done)
    values = [Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)) for n, v in zip(names, got.result().values, strict=True)]
    for param in values:
        answer = client.set_parameters([param])
        spin_until(probe, answer.done)
        result = answer.result().results[0]
        assert result.successful == (param.name in runtime), (node, param.name, result.reason)
        if not result.successful:
            assert "read-only" in result.reason or "fixed at start-up" in result.reason
    return set(names)
