"""camera: renders the cell's world on request and publishes what the camera sees.

Connects to the executor's PyBullet world through shared memory. On each
``camera/capture`` request it renders one frame and publishes, all with one stamp:
colour, depth (32FC1, metres) and their camera_info (sensor-data QoS), and for the
scripted expert (simulation only) the segmentation and the true parcel poses.
"""

from __future__ import annotations

import time

import pybullet as pb
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from pickcell import runtime
from pickcell.conversions import camera_info_msg, image_msg, pose_msg
from pickcell.params import Param, ParameterError, declare_all
from pickcell_core.sim.camera import RENDER_PATHS, Camera
from pickcell_interfaces.msg import ParcelPoses

PARAMS = (
    Param("obs_size", 160, "Side of the square observation, pixels", 16, 1024),
    Param("render_path", "fast", "fast: render the crop only; full: render 720x1280, crop, resize", choices=RENDER_PATHS),
    Param("shared_memory_key", 12347, "PyBullet shared-memory key of the executor's world", 1, 2**31 - 1),
    Param("connect_timeout_s", 30.0, "How long to wait for the executor's world to come up, s", 0.1, 600.0),
    Param("frame_id", "camera_color_optical_frame", "Frame of the images (REP 103 optical frame)"),
)


class CameraNode(Node):
    """Publishes one frame of the shared world per capture request."""

    def __init__(self) -> None:
        super().__init__("camera")
        p = declare_all(self, PARAMS)
        self.frame_id = p["frame_id"]
        self.client_id = connect_shared_world(p["shared_memory_key"], p["connect_timeout_s"])
        self.camera = Camera(self.client_id, p["obs_size"], p["render_path"])
        self.color_pub = self.create_publisher(Image, "camera/color/image_raw", qos_profile_sensor_data)
        self.color_info_pub = self.create_publisher(CameraInfo, "camera/color/camera_info", qos_profile_sensor_data)
        self.depth_pub = self.create_publisher(Image, "camera/depth/image_raw", qos_profile_sensor_data)
        self.depth_info_pub = self.create_publisher(CameraInfo, "camera/depth/camera_info", qos_profile_sensor_data)
        self.segmentation_pub = self.create_publisher(Image, "camera/segmentation/image_raw", qos_profile_sensor_data)
        self.poses_pub = self.create_publisher(ParcelPoses, "parcel_poses", QoSProfile(depth=5))
        self.capture_srv = self.create_service(Trigger, "camera/capture", self.on_capture)
        self.get_logger().info(f"rendering world {p['shared_memory_key']} at {p['obs_size']} px ({p['render_path']} path)")

    def on_capture(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Render and publish one frame; the response message carries its stamp."""
        frame = self.camera.capture()
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.frame_id)
        info = camera_info_msg(self.camera.intrinsics, header)
        self.color_pub.publish(image_msg(frame.rgb, "rgb8", header))
        self.color_info_pub.publish(info)
        self.depth_pub.publish(image_msg(frame.depth_m, "32FC1", header))
        self.depth_info_pub.publish(info)
        self.segmentation_pub.publish(image_msg(frame.segmentation, "32SC1", header))
        self.poses_pub.publish(self.parcel_poses(header))
        response.success = True
        response.message = f"{header.stamp.sec}.{header.stamp.nanosec:09d}"
        return response

    def parcel_poses(self, header: Header) -> ParcelPoses:
        """True poses of the free bodies (the parcels), ids as in the segmentation."""
        cid = self.client_id
        pb.syncBodyInfo(physicsClientId=cid)
        msg = ParcelPoses(header=Header(stamp=header.stamp, frame_id="base_link"))
        for i in range(pb.getNumBodies(physicsClientId=cid)):
            body = pb.getBodyUniqueId(i, physicsClientId=cid)
            if pb.getNumJoints(body, physicsClientId=cid) == 0 and pb.getDynamicsInfo(body, -1, physicsClientId=cid)[0] > 0:
                pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
                msg.ids.append(body)
                msg.poses.append(pose_msg(pos, quat))
        return msg


def connect_shared_world(key: int, timeout_s: float) -> int:
    """Client id of the PyBullet world served under ``key``; waits for it to come up."""
    deadline = time.monotonic() + timeout_s
    while True:
        client = pb.connect(pb.SHARED_MEMORY, key=key)
        if client >= 0:
            return client
        if time.monotonic() > deadline:
            raise ParameterError(f"no PyBullet world is served under shared_memory_key {key} (is the executor running?)")
        time.sleep(0.1)


def main() -> None:
    """ros2 run pickcell camera"""
    runtime.run(CameraNode)
