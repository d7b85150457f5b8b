"""The executor's camera side: depth frames in, render requests out.

It runs on a node of its own, spun by its own thread: a pick blocks the executor node's
(single-threaded) executor, while frames and render answers keep arriving. (rclpy's
multi-threaded executor would poll the running pick and take the GIL from the physics.)
The node is named by a remap of its own: a launch file's ``__node:=`` remap names every node
of the process, and two nodes of one name answer each other's parameter services. Its name
starts with "_": a hidden node, which `ros2 node list` leaves out unless -a.

The depth frames received last are kept as robot-frame points, keyed by stamp (the first one
of a stamp; the oldest to arrive goes first): the rendered one is among them. A render request's answer says the stamp of the
frame it rendered; frames older than the newest request's show the world as it was before
the last change (a failure under ``discard`` can change it again after a first render).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.wait_for_message import wait_for_message
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA

from pickcell.conversions import camera_intrinsics, pose_msg
from pickcell.diagnostics import Diagnostics
from pickcell.images import DEPTH, received_image
from pickcell.params import ParameterError, fix_use_sim_time
from pickcell.qos import LATCHED_LAST
from pickcell_core.frames_kept import Stamp, keep_newest
from pickcell_core.sim.camera import Deprojector, Intrinsics
from pickcell_core.sim.world import World
from pickcell_core.topics import DEPTH_INFO_TOPIC, DEPTH_TOPIC
from pickcell_interfaces.srv import RenderScene

IO_NODE = "_executor_camera_io"  # the executor's helper node (hidden: a leading underscore)
DEPTH_FRAMES_KEPT = 4  # the depth frames received last (keyed by stamp): the rendered one is among them
DEPTH_WAIT_S = 0.5  # how long a goal for the rendered frame waits for its depth image


def stamp_key(stamp: Time) -> Stamp:
    """A stamp, ordered."""
    return stamp.sec, stamp.nanosec


def render_request(world: World, episode: int, stamp: Time) -> RenderScene.Request:
    """The request that has the camera render ``world`` as it is now, stamped ``stamp``."""
    request = RenderScene.Request(episode=episode, joint_positions=[float(q) for q in world.joint_positions()])
    request.stamp = stamp
    for body in world.parcels:
        request.ids.append(body)
        request.poses.append(pose_msg(*world.parcel_quat(body)))
        r, g, b, a = world.parcel_rgba[body]
        request.colors.append(ColorRGBA(r=r, g=g, b=b, a=a))
    return request


def wait_for_intrinsics(node: Node, wait_s: float) -> Intrinsics:
    """The image size and intrinsics of the cell's camera, from its latched camera_info (read
    by the executor ``node``); ParameterError if none that makes sense comes within ``wait_s``."""
    topic = node.resolve_topic_name(DEPTH_INFO_TOPIC)
    got, msg = wait_for_message(CameraInfo, node, topic, qos_profile=LATCHED_LAST, time_to_wait=wait_s)
    if not got:
        raise ParameterError(f"node 'executor': no camera_info on {topic} within {wait_s:.0f} s (is the camera of this cell running?)")
    try:
        return camera_intrinsics(msg)
    except ValueError as err:
        raise ParameterError(f"node 'executor': {topic}: {err}") from err


class CameraLink:
    """The executor's depth frames and render requests, on a hidden node spun by a thread."""

    def __init__(
        self, node: Node, diagnostics: Diagnostics, deprojector: Deprojector, size_px: int, now_ns: Callable[[], int], timeout_s: float
    ) -> None:
        self.logger, self.diagnostics = node.get_logger(), diagnostics
        self.deprojector, self.size_px, self.now_ns, self.timeout_s = deprojector, size_px, now_ns, timeout_s
        self.frame_arrived = threading.Condition()
        self.depth_frames: dict[Stamp, np.ndarray] = {}  # stamp -> robot-frame points
        self.rendered = threading.Event()  # the camera has answered the last render request (none yet)
        self.rendered.set()
        self.render_requests = 0  # render requests sent
        self.latest: Stamp | None = None  # the frame rendered after the last change: the one to pick on
        self.io_node = Node(IO_NODE, context=node.context, cli_args=["--ros-args", "-r", f"__node:={IO_NODE}"])
        fix_use_sim_time(self.io_node)
        self.render_client = self.io_node.create_client(RenderScene, "camera/render_scene")
        self.depth_sub = self.io_node.create_subscription(Image, DEPTH_TOPIC, self.on_depth, qos_profile_sensor_data)
        self.io_executor = SingleThreadedExecutor(context=node.context)
        self.io_executor.add_node(self.io_node)
        self.io_thread = threading.Thread(target=self.spin, name="camera_io", daemon=True)
        self.io_thread.start()

    def on_depth(self, msg: Image) -> None:
        """Keep the depth frames received last as robot-frame points, by stamp (the first one of a stamp)."""
        try:
            depth = received_image(msg, DEPTH, self.size_px, self.now_ns())
        except ValueError as err:
            self.logger.error(f"dropped a depth image: {err}")
            self.diagnostics.refuse("depth", str(err))
            return
        with self.frame_arrived:
            self.depth_frames.setdefault(stamp_key(msg.header.stamp), self.deprojector.xyz(depth))
            keep_newest(self.depth_frames, DEPTH_FRAMES_KEPT, by_arrival=True)
            self.frame_arrived.notify_all()

    def wait_rendered(self) -> None:
        """Wait (up to the capture timeout) until the camera has answered the last render request."""
        self.rendered.wait(timeout=self.timeout_s)

    def wait_depth(self, stamp: Stamp) -> None:
        """Wait (up to DEPTH_WAIT_S) for the depth image of ``stamp``: it may still be on its way."""
        with self.frame_arrived:
            self.frame_arrived.wait_for(lambda: stamp in self.depth_frames, timeout=DEPTH_WAIT_S)

    def ready(self) -> bool:
        """True if the camera's render service is there (waiting up to the capture timeout); else logged."""
        if self.render_client.wait_for_service(timeout_sec=self.timeout_s):
            return True
        self.logger.error("camera/render_scene is not available: no new frame")
        self.diagnostics.fail("camera/render_scene is not available: no new frame")
        return False

    def send(self, request: RenderScene.Request) -> None:
        """Have the camera render, without waiting: its depth frame comes by topic."""
        self.rendered.clear()
        self.render_requests += 1
        number = self.render_requests
        self.render_client.call_async(request).add_done_callback(lambda future: self.on_rendered(future, number))

    def on_rendered(self, future, number: int) -> None:
        """The camera's answer to render request ``number``: the first valid frame if it is the newest's."""
        answer = future.result()
        if not answer.success:
            self.logger.error(f"the camera did not render: {answer.message}")
            self.diagnostics.fail(f"the camera did not render: {answer.message}")
        if number != self.render_requests:
            return  # a newer render is on its way: its frame is the first valid one
        self.latest = stamp_key(answer.stamp)
        self.rendered.set()

    def spin(self) -> None:
        """The camera-side thread: spin until the node or the process shuts down."""
        try:
            self.io_executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass  # Ctrl-C or shutdown: destroy ends the thread

    def destroy(self) -> None:
        """Stop the camera-side thread and its node."""
        self.io_executor.shutdown(timeout_sec=1.0)
        self.io_thread.join(timeout=1.0)
        self.io_node.destroy_node()
