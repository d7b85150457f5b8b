"""The arm's state for ROS: ``joint_states`` (positions and velocities) and its moving links on
``tf`` while the world moves, ``tf_static`` (the fixed joints, base_link -> the camera's
optical frame) and ``robot_description`` (the URDF) latched. The transforms go out twice: on
the cell's own ``tf`` / ``tf_static`` (what its bags hold) and on the global ``/tf`` /
``/tf_static``, where tf2, RViz and Foxglove look, one tree for every cell (their frames
prefixed ``cell_i/``, as robot_state_publisher's ``frame_prefix``)."""

from __future__ import annotations

from pathlib import Path

import pybullet as pb
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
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
        self.joints = JointState(name=list(ARM_JOINTS))  # refilled by each publish
        self.links = tf_message(self.arm_tree.transforms(world.robot_id, world.client_id)[0], stamp, prefix)

    def publish(self, stamp: Time) -> None:
        """The arm now: sensor_msgs/JointState (positions, velocities) and its links on tf, stamped
        ``stamp``. Up to 30 times a simulated second while the world moves, in the executor's
        physics loop: only to topics something subscribes (as a camera driver sends no image to
        nobody), the messages built once and refilled, tf serialised once for both its topics."""
        if self.joint_pub.get_subscription_count():
            self.publish_joints(stamp)
        tf_pubs = [pub for pub in self.tf_pubs if pub.get_subscription_count()]
        if not tf_pubs:
            return
        moving, _ = self.arm_tree.transforms(self.world.robot_id, self.world.client_id)
        for t, (_, _, (x, y, z), (qx, qy, qz, qw)) in zip(self.links.transforms, moving, strict=True):
            t.header.stamp = stamp
            p, q = t.transform.translation, t.transform.rotation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = float(x), float(y), float(z), float(qx), float(qy), float(qz), float(qw)
        links = serialize_message(self.links)
        for pub in tf_pubs:
            pub.publish(links)

    def publish_joints(self, stamp: Time) -> None:
        """sensor_msgs/JointState: the arm's joint positions and velocities now."""
        states = pb.getJointStates(self.world.robot_id, self.world.arm_joints, physicsClientId=self.world.client_id)
        self.joints.header.stamp = stamp
        self.joints.position = [float(state[0]) for state in states]
        self.joints.velocity = [float(state[1]) for state in states]
        self.joint_pub.publish(self.joints)
