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
A render request not answered within RENDER_RETRY_S goes again: one sent as the camera's service
has just been matched (a restarted executor's first) can be lost, DDS giving a volatile reader
that matches late nothing written before (seen under load: the episode then never had a frame).
"""

from __future__ import annotations

import threading
import time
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
from pickcell.runtime import steady_timer
from pickcell_core.frames_kept import Stamp, keep_newest
from pickcell_core.sim.camera import Deprojector, Intrinsics
from pickcell_core.sim.world import World
from pickcell_core.topics import DEPTH_INFO_TOPIC, DEPTH_TOPIC
from pickcell_interfaces.srv import RenderScene

IO_NODE = "_executor_camera_io"  # the executor's helper node (hidden: a leading underscore)
DEPTH_FRAMES_KEPT = 4  # the depth frames received last (keyed by stamp): the rendered one is among them
DEPTH_WAIT_S = 0.5  # how long a goal for the rendered frame waits for its depth image
RENDER_RETRY_S = 2.0  # a render request unanswered this long is sent again (a render takes ~20 ms)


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

    def __init__(self, node: Node, diagnostics: Diagnostics, now_ns: Callable[[], int], timeout_s: float) -> None:
        self.logger, self.diagnostics, self.now_ns, self.timeout_s = node.get_logger(), diagnostics, now_ns, timeout_s
        self.deprojector: Deprojector | None = None  # (use) of the camera's intrinsics: none, no depth frame is kept
        self.size_px = 0
        self.lock = threading.Lock()  # the frames and the render requests (the executor's thread and the camera side's)
        self.frame_arrived = threading.Condition(self.lock)
        self.depth_frames: dict[Stamp, np.ndarray] = {}  # stamp -> robot-frame points
        self.rendered = threading.Event()  # the camera has answered the last render request (none yet)
        self.rendered.set()
        self.render_requests = 0  # render requests sent
        self.pending: tuple[RenderScene.Request, float, float] | None = None  # the last request, when it first and last went (monotonic s)
        self.latest: Stamp | None = None  # the frame rendered after the last change: the one to pick on
        self.io_node = Node(IO_NODE, context=node.context, cli_args=["--ros-args", "-r", f"__node:={IO_NODE}"])
        fix_use_sim_time(self.io_node)
        self.render_client = self.io_node.create_client(RenderScene, "camera/render_scene")
        self.depth_sub = self.io_node.create_subscription(Image, DEPTH_TOPIC, self.on_depth, qos_profile_sensor_data)
        steady_timer(self.io_node, RENDER_RETRY_S / 4, self.resend)
        self.io_executor = SingleThreadedExecutor(context=node.context)
        self.io_executor.add_node(self.io_node)
        self.io_thread = threading.Thread(target=self.spin, name="camera_io", daemon=True)
        self.io_thread.start()

    def use(self, deprojector: Deprojector | None, size_px: int) -> None:
        """Deproject the depth frames, of ``size_px`` images, with ``deprojector`` (the executor configured; None:
        keep none, its world gone). The link itself lives as long as the executor: a render request soon after its
        client was made can be lost (seen: an episode's first frame, when the link was made at configure)."""
        with self.frame_arrived:
            self.deprojector, self.size_px = deprojector, size_px
            self.depth_frames.clear()
            self.pending = None  # (a request of the world before is not sent again)

    def on_depth(self, msg: Image) -> None:
        """Keep the depth frames received last as robot-frame points, by stamp (the first one of a stamp)."""
        with self.frame_arrived:
            deprojector, size_px = self.deprojector, self.size_px  # (use may change them from the executor's thread)
        if deprojector is None:
            return
        try:
            depth = received_image(msg, DEPTH, size_px, self.now_ns())
        except ValueError as err:
            self.logger.error(f"dropped a depth image: {err}")
            self.diagnostics.refuse("depth", str(err))
            return
        points = deprojector.xyz(depth)
        with self.frame_arrived:
            if self.deprojector is not deprojector:
                return  # the world it was of is gone
            self.depth_frames.setdefault(stamp_key(msg.header.stamp), points)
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
        with self.lock:
            self.rendered.clear()
            self.render_requests += 1
            number, self.pending = self.render_requests, (request, time.monotonic(), time.monotonic())
        self.render_client.call_async(request).add_done_callback(lambda future: self.on_rendered(future, number))

    def resend(self) -> None:
        """Send the last render request again if it has had no answer for RENDER_RETRY_S (until
        the capture timeout since it first went: then it is given up)."""
        with self.lock:
            if self.rendered.is_set() or self.pending is None or time.monotonic() - self.pending[2] < RENDER_RETRY_S:
                return
            request, first_s, _ = self.pending
            if time.monotonic() - first_s > self.timeout_s:
                self.pending = None
                return
            number, self.pending = self.render_requests, (request, first_s, time.monotonic())
        self.logger.warning(f"render request {number} had no answer in {RENDER_RETRY_S} s: sent again")
        self.diagnostics.count("render_requests_sent_again")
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
        while True:
            try:
                self.io_executor.spin()
                return
            except (ExternalShutdownException, ShutdownException):
                return  # Ctrl-C or shutdown: destroy ends the thread
            except Exception as err:  # a callback's error must not end the cell's frames
                if not self.io_node.context.ok():
                    return
                self.logger.error(f"camera side: {type(err).__name__}: {err}")

    def destroy(self) -> None:
        """Stop the camera-side thread and its node."""
        self.io_executor.shutdown(timeout_sec=1.0)
        self.io_thread.join(timeout=1.0)
        self.io_node.destroy_node()
