"""The ROS domain a command's graph runs on: a free one (checked) unless given."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.node import Node

from pickcell.graph import processes

pytestmark = pytest.mark.slow


def test_the_default_domain_skips_one_with_nodes_on_it(monkeypatch):
    busy = 1 + (os.getpid() + 50) % 100  # a default candidate (1-100); the suite's graphs use 101-232
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert processes.nodes_seen(busy) == []
    context = rclpy.Context()
    rclpy.init(args=None, context=context, domain_id=busy)
    other = Node("other_graph", namespace="/cell_0", context=context)
    try:
        assert processes.nodes_seen(busy) == ["/cell_0/other_graph"]
        assert processes.choose_domain(busy) == (busy, "as given")
        monkeypatch.setattr(processes.os, "getpid", lambda: busy - 1)  # makes `busy` the first candidate
        domain, how = processes.choose_domain(None)
        monkeypatch.undo()
        assert domain != busy and how.startswith("free: no other node"), (busy, domain, how)
        monkeypatch.setenv("ROS_DOMAIN_ID", str(busy))
        assert processes.choose_domain(None)[0] == busy  # the environment's, as given
    finally:
        other.destroy_node()
        context.try_shutdown()
