"""An actor's picks as standard messages: ``~/pick_pose`` (geometry_msgs/PoseStamped) and
``~/markers`` (visualization_msgs/MarkerArray).

For each pick (a pixel of a frame), once that frame's depth image is in: the pose in the robot's
base frame (pickcell_core.pick_pose), from the depth, the camera_info's intrinsics and the
camera's transform read from ``tf_static`` (a static-transform reader over tf2_msgs: tf2_ros is
not on the package index), stamped with the frame's stamp; and the pick as an arrow into the
surface, with, in simulation, the parcels of the latest ``parcel_poses`` as cubes. A transform,
pose or image that does not check out is refused with a count on /diagnostics; picks and depth
images wait for each other in short queues (the newest few).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import ColorRGBA, Header
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from pickcell.conversions import parcel_poses, pose_msg, tf_transforms
from pickcell.diagnostics import Diagnostics
from pickcell.qos import LATCHED
from pickcell_core.frames_kept import Stamp, keep_newest
from pickcell_core.pick_pose import approach_axis, pick_pose
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector, Intrinsics
from pickcell_core.sim.frames import Transform, transform_between
from pickcell_interfaces.msg import ParcelPoses

KEPT = 4  # picks waiting for their depth image, and depth images for their pick
MAX_STATIC_FRAMES = 1000  # frames kept from tf_static (the cell's tree has a handful)
ARROW_LENGTH_M = 0.3
PICK_RGBA = (0.1, 0.9, 0.2, 1.0)
PARCEL_RGBA = (*(c / 255.0 for c in C.PARCEL_BASE_RGB), 0.6)


def rgba(values: tuple[float, float, float, float]) -> ColorRGBA:
    r, g, b, a = (float(v) for v in values)
    return ColorRGBA(r=r, g=g, b=b, a=a)


class PickPoses:
    """Publishes the poses and markers of ``node``'s picks in ``base_frame``."""

    def __init__(self, node: Node, diagnostics: Diagnostics, base_frame: str) -> None:
        self.node, self.diagnostics, self.base_frame = node, diagnostics, base_frame
        self.static: dict[str, Transform] = {}  # child frame -> its transform, from tf_static
        self.depth: dict[Stamp, np.ndarray] = {}
        self.waiting: dict[Stamp, tuple[str, tuple[int, int], Intrinsics]] = {}  # stamp -> (camera frame, pixel, intrinsics)
        self.parcels: ParcelPoses | None = None  # the latest that checked out
        self.deprojector: tuple[tuple, Deprojector] | None = None  # (intrinsics and camera pose it was built for, it)
        self.pose_pub = node.create_publisher(PoseStamped, "~/pick_pose", 10)
        self.marker_pub = node.create_publisher(MarkerArray, "~/markers", 10)
        node.create_subscription(TFMessage, "tf_static", self.on_tf_static, LATCHED)
        node.create_subscription(ParcelPoses, "parcel_poses", self.on_parcels, QoSProfile(depth=5))

    def on_tf_static(self, msg: TFMessage) -> None:
        try:
            transforms = tf_transforms(msg)
        except ValueError as err:
            self.diagnostics.refuse("tf_static", str(err))
            return
        for transform in transforms:
            if transform[1] in self.static or len(self.static) < MAX_STATIC_FRAMES:
                self.static[transform[1]] = transform
        self.publish_ready()

    def on_parcels(self, msg: ParcelPoses) -> None:
        try:
            parcel_poses(msg)
        except ValueError as err:
            self.diagnostics.refuse("parcel_poses", str(err))
            return
        self.parcels = msg

    def depth_image(self, stamp: Stamp, depth_m: np.ndarray) -> None:
        """The depth image (metres, checked) of the frame of ``stamp``."""
        self.depth.setdefault(stamp, depth_m)
        keep_newest(self.depth, KEPT)
        self.publish_ready()

    def picked(self, stamp: Stamp, camera_frame: str, pixel: tuple[int, int], intrinsics: Intrinsics) -> None:
        """The actor picked ``pixel`` (row, col) of the frame of ``stamp`` seen in ``camera_frame``."""
        self.waiting[stamp] = camera_frame, pixel, intrinsics
        keep_newest(self.waiting, KEPT)
        self.publish_ready()

    def publish_ready(self) -> None:
        """Publish every waiting pick whose depth image and camera transform are in."""
        for stamp in sorted(s for s in self.waiting if s in self.depth):
            camera_frame, (row, col), intrinsics = self.waiting[stamp]
            camera = transform_between(list(self.static.values()), camera_frame, self.base_frame)
            if camera is None:
                continue  # its transform may be on its way: it waits (the newest KEPT)
            del self.waiting[stamp]
            pose = pick_pose(self.deprojector_for(intrinsics, camera), self.depth[stamp], row, col)
            if pose is None:
                self.diagnostics.count("picks_without_depth")
                continue
            header = Header(frame_id=self.base_frame)
            header.stamp.sec, header.stamp.nanosec = stamp
            self.pose_pub.publish(PoseStamped(header=header, pose=pose_msg(*pose)))
            if self.marker_pub.get_subscription_count():  # (43 markers a pick: built only for a viewer or a recorder)
                self.marker_pub.publish(self.markers(header, *pose))
            self.diagnostics.count("pick_poses")

    def deprojector_for(self, intrinsics: Intrinsics, camera: tuple[np.ndarray, np.ndarray]) -> Deprojector:
        """The deprojector of these intrinsics and camera pose: built again only when they change."""
        key = (intrinsics, camera[0].tobytes(), camera[1].tobytes())
        if self.deprojector is None or self.deprojector[0] != key:
            self.deprojector = key, Deprojector(intrinsics, camera)
        return self.deprojector[1]

    def markers(self, header: Header, position_m: np.ndarray, quat_xyzw: tuple) -> MarkerArray:
        """The pick as an arrow ending at its point, and the latest parcels as cubes (all others cleared)."""
        start = position_m - ARROW_LENGTH_M * approach_axis(quat_xyzw)
        arrow = Marker(header=header, ns="pick", id=0, type=Marker.ARROW, action=Marker.ADD, color=rgba(PICK_RGBA))
        arrow.points = [Point(x=float(v[0]), y=float(v[1]), z=float(v[2])) for v in (start, position_m)]
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.02, 0.05, 0.08  # shaft and head diameters, head length, m
        arrow.pose.orientation.w = 1.0
        out = MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL), arrow])
        if self.parcels is not None:
            for body, pose in zip(self.parcels.ids, self.parcels.poses, strict=True):
                cube = Marker(header=self.parcels.header, ns="parcels", id=int(body), type=Marker.CUBE, action=Marker.ADD, pose=pose)
                cube.scale.x = cube.scale.y = cube.scale.z = C.PARCEL_EDGE_M
                cube.color = rgba(PARCEL_RGBA)
                out.markers.append(cube)
        return out
