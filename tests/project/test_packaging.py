"""What a ROS 2 Jazzy install needs: launch file, installed share/ files, docker/ (lint and config)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pickcell.cell_nodes import ACTORS, CELL_NODES, GRAPH_NODES, PLAYER, RECORDER, VIEWER

ROOT = Path(__file__).resolve().parents[2]
NODES = (*CELL_NODES, *ACTORS, RECORDER, PLAYER, VIEWER, *GRAPH_NODES)


def test_launch_file_starts_every_cell_node_with_its_params():
    """The launch file takes the cell's nodes from pickcell.cell_nodes, as bringup does."""
    tree = ast.parse((ROOT / "packages/pickcell/launch/cell.launch.py").read_text())
    imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert {("pickcell.cell_nodes", "CELL_NODES"), ("pickcell.cell_nodes", "ACTORS")} <= imports
    names = CELL_NODES + ACTORS
    installed = ROOT / "install/pickcell/share/pickcell"
    assert (installed / "launch/cell.launch.py").is_file()
    for name in names:
        assert (installed / "params" / f"{name}.yaml").is_file()
        assert (ROOT / "install/pickcell/lib/pickcell" / name).is_file()  # where `ros2 run` looks


def test_the_launch_file_refuses_a_policy_without_weights_and_respawns_within_a_budget(tmp_path):
    """actor:=policy with no checkpoint (and no await_weights:=true), or a checkpoint that is not
    there: refused at launch with the reason, by an OpaqueFunction visited after the arguments
    and before any node; every node respawns RESPAWNS times at most, `pickcell up`'s default.
    (launch is not on the package index: its substitution is read here from a dict.)"""
    import inspect

    from pickcell.cell_nodes import RESPAWNS, launch_refusal
    from pickcell.cli.app import up

    ckpt = tmp_path / "step_1.safetensors"
    ckpt.write_bytes(b"")
    assert "needs checkpoint:=PATH" in launch_refusal("policy", "", "false") and "await_weights:=true" in launch_refusal("policy", "", "")
    assert "no such checkpoint file" in launch_refusal("policy", str(tmp_path / "nope.safetensors"), "false")
    for accepted in (("policy", "", "true"), ("policy", str(ckpt), "false"), ("expert", "", "false")):
        assert launch_refusal(*accepted) == ""
    source = (ROOT / "packages/pickcell/launch/cell.launch.py").read_text()
    tree = ast.parse(source)
    refuse = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "_refuse_an_actor_without_weights")

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context: dict) -> str:
            return context[self.name]

    scope = {"LaunchConfiguration": LaunchConfiguration, "launch_refusal": launch_refusal}
    exec(compile(ast.Module([refuse], []), "cell.launch.py", "exec"), scope)
    with pytest.raises(RuntimeError, match=r"actor:=policy needs checkpoint:=PATH .* or await_weights:=true"):
        scope[refuse.name]({"actor": "policy", "checkpoint": "", "await_weights": "false"})
    assert scope[refuse.name]({"actor": "policy", "checkpoint": "", "await_weights": "true"}) == []
    generate = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description")
    entries = generate.body[-1].value.args[0].elts  # return LaunchDescription([...])
    kinds = [ast.unparse(e.func if isinstance(e, ast.Call) else e) for e in entries]
    assert kinds[-2:] == ["OpaqueFunction", "*nodes"] and set(kinds[:-2]) == {"DeclareLaunchArgument"}
    assert ast.unparse(entries[-2]) == f"OpaqueFunction(function={refuse.name})"
    node_call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and ast.unparse(n.func) == "Node")
    retries = {k.arg: ast.unparse(k.value) for k in node_call.keywords}
    assert retries["respawn"] == "True" and retries["respawn_max_retries"] == "RESPAWNS"
    assert inspect.signature(up).parameters["restarts"].default == RESPAWNS


@pytest.mark.parametrize("node", NODES)
def test_params_file_sets_exactly_the_declared_parameters_at_their_defaults(node):
    module = __import__(f"pickcell.{node}_node", fromlist=["PARAMS"])
    declared = {p.name: p for p in module.PARAMS}
    data = yaml.safe_load((ROOT / "params" / f"{node}.yaml").read_text())
    values = data[f"/**/{node}"]["ros__parameters"]
    assert set(values) == set(declared)
    for name, value in values.items():
        p = declared[name]
        assert type(value) is type(p.default) or (isinstance(p.default, list) and isinstance(value, list)), name
        assert value == p.default, f"{node}.yaml sets {name}: {value!r}, the node's Param table {p.default!r}"
        if p.low is not None:
            assert p.low <= value <= p.high, name


def test_dockerfile_passes_hadolint():
    hadolint = Path(sys.executable).with_name("hadolint")
    proc = subprocess.run([str(hadolint), str(ROOT / "docker/Dockerfile")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.skipif(
    shutil.which("docker-compose") is None, reason="Debian's docker-compose is not installed (make setup installs it as root)"
)
def test_compose_file_is_valid_and_has_one_service_per_node():
    proc = subprocess.run(["docker-compose", "-f", str(ROOT / "docker/compose.yaml"), "config"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    services = yaml.safe_load(proc.stdout)["services"]
    assert set(services) == set(CELL_NODES + ACTORS)
    for name, service in services.items():
        assert service["command"][:4] == ["ros2", "run", "pickcell", name]
        assert service["ipc"] == "host"


def test_the_venvs_tf2_msgs_is_the_jazzy_type():
    """venv_interfaces/tf2_msgs stands in for the package the index lacks: the TFMessage it
    builds must hash as ROS 2 Jazzy's (rosbags' store of the Jazzy types), so that bags and
    peers on a ROS install see the same type."""
    import json

    from rosbags.typesys import Stores, get_typestore

    built = json.loads((ROOT / "install" / "tf2_msgs" / "share" / "tf2_msgs" / "msg" / "TFMessage.json").read_text())
    assert built["type_hashes"][0]["hash_string"] == get_typestore(Stores.ROS2_JAZZY).hash_rihs01("tf2_msgs/msg/TFMessage")
