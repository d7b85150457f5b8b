"""The arm's state for ROS: ``joint_states`` (positions and velocities) and its moving links on
``tf`` while the world moves, ``tf_static`` (the fixed joints, base_link -> the camera's
optical frame) and ``robot_description`` (the URDF) latched. The transforms go out twice: on
the cell's own ``tf`` / ``tf_static`` (what its bags hold) and on the global ``/tf`` /
``/tf_static``, where tf2, RViz and Foxglove look, one tree for every cell (their frames
prefixed ``cell_i/``, as robot_state_publisher's ``frame_prefix``)."""

from __future__ import annotations

from pathlib import Path

from builtin_interfaces.msg import Time
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from tf2_msgs.msg import TFMessage

from pickcell.conversions import tf_message
from pickcell.qos import LATCHED_LAST
from pickcell_core.sim.frames import ArmTree, camera_transform
from pickcell_core.sim.kinematics import ARM_JOINTS, urdf_path
from pickcell_core.sim.world import World

# joint_states and tf messages a publisher keeps for a slow reader: more than an episode sends
# at 30 Hz (≈ 42 x 900 / 8 ≈ 4700), so that a recorder starved of CPU loses none (at 1000 one
# lost a message under load). They come in bursts while physics outruns real time (an attempt:
# up to ~400 at 30 Hz of simulated time within a fraction of a second).
STATE_DEPTH = 10_000


class ArmState:
    """Publishers of the arm of ``world``: the latched ones sent once, stamped ``stamp``; the
    moving ones at each ``publish``. Frame ids carry ``prefix``."""

    def __init__(self, node: Node, world: World, prefix: str, stamp: Time) -> None:
        self.world, self.prefix = world, prefix
        self.joint_pub = node.create_publisher(JointState, "joint_states", STATE_DEPTH)
        self.tf_pubs = [node.create_publisher(TFMessage, topic, STATE_DEPTH) for topic in ("tf", "/tf")]
        tf_static_pubs = [node.create_publisher(TFMessage, topic, LATCHED_LAST) for topic in ("tf_static", "/tf_static")]
        self.description_pub = node.create_publisher(String, "robot_description", LATCHED_LAST)
        self.description_pub.publish(String(data=Path(urdf_path()).read_text()))
        self.arm_tree = ArmTree.of(world.robot_id, world.client_id)
        _, fixed = self.arm_tree.transforms(world.robot_id, world.client_id)
        for pub in tf_static_pubs:
            pub.publish(tf_message([*fixed, camera_transform()], stamp, prefix))

    def publish(self, stamp: Time) -> None:
        """The arm now: sensor_msgs/JointState (positions, velocities) and its links on tf, stamped ``stamp``."""
        msg = JointState(header=Header(stamp=stamp), name=list(ARM_JOINTS))
        msg.position = [float(q) for q in self.world.joint_positions()]
        msg.velocity = [float(v) for v in self.world.joint_velocities()]
        self.joint_pub.publish(msg)
        moving, _ = self.arm_tree.transforms(self.world.robot_id, self.world.client_id)
        links = tf_message(moving, stamp, self.prefix)
        for pub in self.tf_pubs:
            pub.publish(links)
