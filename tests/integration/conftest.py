"""Graph fixtures: real node processes over real DDS, isolated per test session."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node

from pickcell import processes

BIN = Path(sys.executable).parent


def free_domain_id() -> int:
    """A ROS_DOMAIN_ID of its own for this test session (0-232 are valid)."""
    return 101 + os.getpid() % 100


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """One cell (executor, camera, reward, recorder, expert) in /cell_0 and a probe node."""
    domain = free_domain_id()
    g = processes.Graph(
        cells=1, actor="expert", domain_id=domain, log_dir=tmp_path_factory.mktemp("logs"), record_dir=tmp_path_factory.mktemp("bags")
    )
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    g.start()
    yield g, probe
    g.stop()
    probe.destroy_node()
    rclpy.try_shutdown()


def spin_until(node: Node, condition, timeout_s: float = 60.0, graph=None) -> None:
    """Spin ``node`` until ``condition()``; fail after ``timeout_s`` (a hung graph)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if graph is not None:
            graph.check()
        assert time.monotonic() < deadline, "timed out"
        rclpy.spin_once(node, timeout_sec=0.05)
