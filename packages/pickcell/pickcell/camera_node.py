"""camera: renders the cell's world and publishes what the camera sees.

It keeps a visual copy of the executor's world (a PyBullet world that is never
stepped). ``camera/render_scene`` (sent by the executor whenever the arm is out of the
camera's view) puts the copy into the executor's state and renders it, stamped with the
time the request gives (the executor's clock: simulated time under use_sim_time);
``camera/capture`` renders the latest state again under a later stamp (to look at: the
executor picks only on the frames it asks for, and an actor asks it, through
``capture_frame``). Each frame publishes, with one stamp and under a depth-camera driver's
names (pickcell_core.topics): colour (rgb8) and the depth aligned to it (``depth_encoding``:
32FC1 metres, or 16UC1 millimetres as drivers send it; sensor-data QoS) and their
camera_info, and for the scripted expert (simulation only) the segmentation and the true
parcel poses. Ids are the executor's body ids. The camera owns the cell's image size
(``obs_size``): its camera_info, published at start-up too and latched, is where the
executor and the actors read size and intrinsics from.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time as RosTime
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from pickcell import runtime
from pickcell.conversions import camera_info_msg, pose_msg
from pickcell.diagnostics import Diagnostics
from pickcell.images import COMPRESSED_SUFFIX, DEPTH_ENCODINGS, compressed_msg, depth_msg, image_msg
from pickcell.params import FRAME_PREFIX, Param, declare_all
from pickcell.qos import GROUND_TRUTH, LATCHED_LAST
from pickcell.qos_watch import GraphWarnings
from pickcell_core.sim.camera import RENDER_PATHS, Camera
from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX, MAX_OBS_SIZE_PX, MIN_OBS_SIZE_PX
from pickcell_core.sim.frames import BASE_FRAME, CAMERA_FRAME
from pickcell_core.sim.world import World
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC, DEPTH_INFO_TOPIC, DEPTH_TOPIC, SEGMENTATION_TOPIC
from pickcell_interfaces.msg import ParcelPoses
from pickcell_interfaces.srv import RenderScene

PARAMS = (
    Param("obs_size", DEFAULT_OBS_SIZE_PX, "Side of the square observation, pixels", MIN_OBS_SIZE_PX, MAX_OBS_SIZE_PX),
    Param("render_path", "fast", "fast: render the crop only; full: render 720x1280, crop, resize", choices=RENDER_PATHS),
    Param(
        "depth_encoding",
        "32FC1",
        "Depth image encoding: 32FC1 (metres) or 16UC1 (millimetres, 0: none, as drivers send it)",
        choices=DEPTH_ENCODINGS,
    ),
    Param("frame_id", CAMERA_FRAME, "Frame of the images (REP 103 optical frame), after frame_prefix"),
    Param("compressed", False, "Also send the colour image as PNG on camera/color/image_raw/compressed (for a trainer on another host)"),
    FRAME_PREFIX,
)


class CameraNode(GraphWarnings):
    """Publishes one frame per render request."""

    def __init__(self) -> None:
        super().__init__("camera")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.depth_encoding = p["depth_encoding"]
        self.frame_id, self.base_frame = p["frame_prefix"] + p["frame_id"], p["frame_prefix"] + BASE_FRAME
        self.world = World()  # the visual copy, never stepped
        self.camera = Camera(self.world.client_id, p["obs_size"], p["render_path"])
        self.episode: int | None = None
        self.last_stamp = Time()  # of the last frame published
        self.color_pub = self.create_publisher(Image, COLOR_TOPIC, qos_profile_sensor_data)
        compressed = COLOR_TOPIC + COMPRESSED_SUFFIX
        self.compressed_pub = self.create_publisher(CompressedImage, compressed, qos_profile_sensor_data) if p["compressed"] else None
        self.color_info_pub = self.create_publisher(CameraInfo, COLOR_INFO_TOPIC, LATCHED_LAST)
        self.depth_pub = self.create_publisher(Image, DEPTH_TOPIC, qos_profile_sensor_data)
        self.depth_info_pub = self.create_publisher(CameraInfo, DEPTH_INFO_TOPIC, LATCHED_LAST)
        self.segmentation_pub = self.create_publisher(Image, SEGMENTATION_TOPIC, qos_profile_sensor_data)
        self.poses_pub = self.create_publisher(ParcelPoses, "parcel_poses", GROUND_TRUTH)
        self.render_srv = self.create_service(RenderScene, "camera/render_scene", self.on_render_scene)
        self.capture_srv = self.create_service(Trigger, "camera/capture", self.on_capture)
        self.publish_info(Header(stamp=self.get_clock().now().to_msg(), frame_id=self.frame_id))
        self.get_logger().info(f"camera up: {p['obs_size']} px, {p['render_path']} render path")

    def on_render_scene(self, request: RenderScene.Request, response: RenderScene.Response) -> RenderScene.Response:
        """Render a frame of the executor's state; a request that cannot be rendered is refused."""
        response = self.render_scene(request, response)
        if response.success:
            self.diagnostics.count("frames")
        else:
            self.diagnostics.refuse("render", response.message)
        return response

    def render_scene(self, request: RenderScene.Request, response: RenderScene.Response) -> RenderScene.Response:
        """Mirror the executor's state, then render and publish a frame."""
        if len(request.ids) != len(request.poses) or len(request.ids) != len(request.colors) or len(request.joint_positions) != 6:
            response.success, response.message = False, "ids, poses and colors must have one entry per parcel, joint_positions six"
            return response
        if request.stamp.sec < 0 or request.stamp.nanosec >= 10**9:
            response.success, response.message = False, f"stamp {request.stamp.sec} s {request.stamp.nanosec} ns is no time"
            return response
        if request.episode != self.episode:
            self.world.rebuild()
            self.episode = request.episode
        parcels = {
            int(i): (
                (p.position.x, p.position.y, p.position.z),
                (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w),
                (c.r, c.g, c.b, c.a),
            )
            for i, p, c in zip(request.ids, request.poses, request.colors, strict=True)
        }
        try:
            self.world.mirror(request.joint_positions, parcels)
        except ValueError as err:
            response.success, response.message = False, str(err)
            return response
        given = request.stamp.sec > 0 or request.stamp.nanosec > 0
        response.stamp = self.publish_frame(request.stamp if given else self.get_clock().now().to_msg())
        response.success, response.message = True, f"{response.stamp.sec}.{response.stamp.nanosec:09d}"
        return response

    def on_capture(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Render the latest state again, under a stamp later than the last frame's (the
        camera's clock, or 1 ns after the last frame if the clock has not moved on)."""
        if self.episode is None:
            response.success, response.message = False, "no scene yet: the executor has not reset an episode"
            return response
        now_ns = self.get_clock().now().nanoseconds
        stamp = self.publish_frame(RosTime(nanoseconds=max(now_ns, RosTime.from_msg(self.last_stamp).nanoseconds + 1)).to_msg())
        response.success, response.message = True, f"{stamp.sec}.{stamp.nanosec:09d}"
        return response

    def publish_info(self, header: Header) -> None:
        """camera_info of the colour and depth images (one camera: the same intrinsics)."""
        info = camera_info_msg(self.camera.intrinsics, header)
        self.color_info_pub.publish(info)
        self.depth_info_pub.publish(info)

    def publish_frame(self, stamp: Time) -> Time:
        """Render and publish colour, depth, camera_info, segmentation and poses, stamped ``stamp``; the stamp."""
        frame = self.camera.capture()
        header = Header(stamp=stamp, frame_id=self.frame_id)
        self.last_stamp = stamp
        self.publish_info(header)
        self.color_pub.publish(image_msg(frame.rgb, "rgb8", header))
        if self.compressed_pub is not None:
            self.compressed_pub.publish(compressed_msg(frame.rgb, header))
        self.depth_pub.publish(depth_msg(frame.depth_m, self.depth_encoding, header))
        self.segmentation_pub.publish(image_msg(frame.segmentation, "32SC1", header))
        poses = ParcelPoses(header=Header(stamp=header.stamp, frame_id=self.base_frame))
        for body in self.world.parcels:
            poses.ids.append(body)
            poses.poses.append(pose_msg(*self.world.parcel_quat(body)))
        self.poses_pub.publish(poses)
        return header.stamp


def main() -> None:
    """ros2 run pickcell camera"""
    runtime.run(CameraNode)
