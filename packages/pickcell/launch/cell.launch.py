"""One picking cell on a ROS 2 Jazzy install: `ros2 launch pickcell cell.launch.py`.

Starts executor, camera, reward and the actor in namespace `namespace`, each with its
parameter file from share/pickcell/params (override with params_dir:=...). The actor is
the scripted expert (actor:=expert) or the learned Q-map policy (actor:=policy
checkpoint:=PATH, or await_weights:=true for a cell that serves `pickcell train --remote-cells` on
another host: its weights come over DDS; use namespace:=<host>/cell_<i> there, unique across
hosts); actor:=policy with neither is refused at launch, with the reason, before any node
starts. failure:=discard|keep sets the executor's failure rule. Each node's /clock
is the cell's simulated clock (the executor's `clock`); use_sim_time:=true puts every node on
it. Frame ids are prefixed with the namespace (cell_0/base_link ...). A node that dies is
started again after 1 s, up to RESPAWNS (3) times, then left dead. In the venv, `pickcell up`
does the same with its own process handling (restarts after 1, 2, 4 ... s, then the run ends).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import EqualsSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from pickcell.cell_nodes import ACTORS, CELL_NODES, FRAMED_NODES, RESPAWNS, launch_refusal  # one of the actors runs, by actor:=


def _node(name: str, params_dir: LaunchConfiguration, namespace: LaunchConfiguration, **kwargs) -> Node:
    common = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    if name in FRAMED_NODES:  # the cell's frames are its own on a shared /tf: <namespace>/base_link ...
        common["frame_prefix"] = [namespace, "/"]
    parameters = [PathJoinSubstitution([params_dir, f"{name}.yaml"]), *kwargs.pop("overrides", []), common]
    return Node(
        package="pickcell",
        executable=name,
        name=name,
        namespace=namespace,
        parameters=parameters,
        remappings=[("/clock", "clock")],  # the cell's own clock: /<namespace>/clock
        output="screen",
        respawn=True,  # a node that dies is started again (as `pickcell up --restarts` does), RESPAWNS times at most
        respawn_delay=1.0,
        respawn_max_retries=RESPAWNS,
        **kwargs,
    )


def _refuse_an_actor_without_weights(context) -> list:
    """RuntimeError with launch_refusal's reason (ros2 launch prints it and exits 1) before
    any node is started; no entities otherwise."""
    reason = launch_refusal(*(LaunchConfiguration(name).perform(context) for name in ("actor", "checkpoint", "await_weights")))
    if reason:
        raise RuntimeError(reason)
    return []


def generate_launch_description() -> LaunchDescription:
    """The cell's nodes, namespaced, with their parameter files."""
    default_params = os.path.join(get_package_share_directory("pickcell"), "params")
    namespace, params_dir, actor = LaunchConfiguration("namespace"), LaunchConfiguration("params_dir"), LaunchConfiguration("actor")
    failure = {"failure": LaunchConfiguration("failure")}
    nodes = [_node(name, params_dir, namespace, **({"overrides": [failure]} if name == "executor" else {})) for name in CELL_NODES]
    nodes.append(_node("expert", params_dir, namespace, condition=IfCondition(EqualsSubstitution(actor, "expert"))))
    nodes.append(
        _node(
            "policy",
            params_dir,
            namespace,
            condition=IfCondition(EqualsSubstitution(actor, "policy")),
            overrides=[
                {
                    "checkpoint": LaunchConfiguration("checkpoint"),
                    "await_weights": ParameterValue(LaunchConfiguration("await_weights"), value_type=bool),
                    "weights_key": LaunchConfiguration("weights_key"),
                }
            ],
        )
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="cell_0", description="ROS namespace of the cell"),
            DeclareLaunchArgument("params_dir", default_value=default_params, description="Folder of <node>.yaml files"),
            DeclareLaunchArgument("actor", default_value="expert", choices=list(ACTORS), description="The cell's actor"),
            DeclareLaunchArgument("checkpoint", default_value="", description="actor:=policy: the .safetensors checkpoint"),
            DeclareLaunchArgument(
                "await_weights", default_value="false", description="actor:=policy without a checkpoint: act once weights come over DDS"
            ),
            DeclareLaunchArgument(
                "weights_key", default_value="", description="actor:=policy: load only weights over DDS signed with the key in this file"
            ),
            DeclareLaunchArgument("use_sim_time", default_value="false", description="Every node on the cell's simulated clock"),
            DeclareLaunchArgument(
                "failure", default_value="discard", choices=["discard", "keep"], description="What a failed attempt does (executor)"
            ),
            OpaqueFunction(function=_refuse_an_actor_without_weights),  # (after the arguments, before the nodes)
            *nodes,
        ]
    )
