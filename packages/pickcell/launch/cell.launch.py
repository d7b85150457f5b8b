"""One picking cell on a ROS 2 Jazzy install: `ros2 launch pickcell cell.launch.py`.

Starts executor, camera, reward and the actor (expert) in namespace `namespace`, each
with its parameter file from share/pickcell/params (override with params_dir:=...).
In the venv, `pickcell up` does the same with its own process handling.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

NODES = ("executor", "camera", "reward", "expert")


def generate_launch_description() -> LaunchDescription:
    """The cell's nodes, namespaced, with their parameter files."""
    default_params = os.path.join(get_package_share_directory("pickcell"), "params")
    namespace = LaunchConfiguration("namespace")
    params_dir = LaunchConfiguration("params_dir")
    nodes = [
        Node(
            package="pickcell",
            executable=name,
            name=name,
            namespace=namespace,
            parameters=[PathJoinSubstitution([params_dir, f"{name}.yaml"])],
            output="screen",
        )
        for name in NODES
    ]
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="cell_0", description="ROS namespace of the cell"),
            DeclareLaunchArgument("params_dir", default_value=default_params, description="Folder of <node>.yaml files"),
            *nodes,
        ]
    )
