"""Cells on other hosts, without a graph: discovery specs, cell names, and the command
line's refusals (a real subprocess each)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pickcell.cell_nodes import cell_namespace, host_name
from pickcell.graph import processes

PICKCELL = Path(sys.executable).with_name("pickcell")


def run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(PICKCELL), *args], capture_output=True, text=True, timeout=120, env=env)


def test_discovery_specs_become_the_ros_and_fast_dds_variables():
    assert processes.discovery_variables("localhost") == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert processes.discovery_variables("subnet") == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    peers = processes.discovery_variables("peers:10.0.0.2,cell-host.local")
    assert peers == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.2;cell-host.local"}
    server = processes.discovery_variables("server:10.0.0.1:11811")
    assert server["ROS_DISCOVERY_SERVER"] == "10.0.0.1:11811"
    bad_specs = (
        "",
        "lan",
        "subnet:x",
        "peers:",
        "peers:a,,b",
        "peers:a;rm",
        "server:10.0.0.1",
        "server::11811",
        "server:h:0",
        "server:h:99999",
    )
    for bad in bad_specs:
        with pytest.raises(ValueError, match="discovery must be one of"):
            processes.discovery_variables(bad)


def test_a_graph_environment_drops_inherited_discovery_settings(monkeypatch):
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.1")
    monkeypatch.setenv("ROS_DISCOVERY_SERVER", "192.0.2.1:11811")
    env = processes.isolated_env(7)
    assert env["ROS_DOMAIN_ID"] == "7" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env and "ROS_DISCOVERY_SERVER" not in env
    assert processes.isolated_env(7, "peers:192.0.2.9")["ROS_STATIC_PEERS"] == "192.0.2.9"


def test_cell_names_are_unique_per_host_and_valid_ros_names():
    assert cell_namespace(3) == "/cell_3"
    assert cell_namespace(0, "rack2_pc") == "/rack2_pc/cell_0"
    for bad in ("2pc", "pc-1", "pc/1", "pç", "_pc"):
        with pytest.raises(ValueError, match="host name"):
            cell_namespace(0, bad)
    assert host_name("Sim-Node-07.lab") == "sim_node_07_lab"
    assert host_name("42box") == "h42box"
    assert host_name("---") == "host"
    for name in ("Sim-Node-07.lab", "42box", "---", "ünï"):
        cell_namespace(0, host_name(name))  # always a valid name
    graph = processes.Graph(cells=2, actor="policy", domain_id=1, log_dir=Path("logs"), host="b1")
    assert [graph.namespace(c) for c in range(2)] == ["/b1/cell_0", "/b1/cell_1"]
    with pytest.raises(ValueError, match="discovery"):
        processes.Graph(cells=1, actor="policy", domain_id=1, log_dir=Path("logs"), discovery="everywhere")


def test_the_command_line_refuses_what_cannot_make_a_remote_graph():
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    bad = run("cells", "--discovery", "everywhere", env=env)
    assert bad.returncode == 2 and "discovery must be one of" in bad.stderr
    no_domain = run("cells", "--discovery", "subnet", env=env)
    assert no_domain.returncode == 2 and "needs --domain-id" in no_domain.stderr
    bad_host = run("cells", "--host", "pc-1", "--domain-id", "5", env=env)
    assert bad_host.returncode == 2 and "host name" in bad_host.stderr
    no_cells = run("train", "dql", "--cells", "0", "--steps", "1", env=env)
    assert no_cells.returncode == 2 and "no cell to learn from" in no_cells.stderr
    path = run("train", "dql", "--cells", "0", "--remote-cells", "1", "--weights-transport", "path", env=env)
    assert path.returncode == 2 and "--weights-transport data" in path.stderr
