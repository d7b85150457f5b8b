"""What every actor of the cell shares: frames in, one ``execute_pick`` goal per frame out.

An actor collects the image parts it needs (and the parcel poses, if it needs them)
of each new frame, all with one stamp; once a frame is complete while an episode runs,
it asks ``choose`` for a pixel and sends one goal carrying that stamp: for the newest
complete frame it has not acted on (the last few frames are kept, so that a stray part
with a newer stamp does not hide the real frame; a frame whose goal the executor refused
is not tried again, and with nothing left to act on the actor asks for a fresh one).
The image size and intrinsics come from the camera's camera_info (latched): frames before
it, or of another size, are dropped. A camera_info is taken serialised and read only when
its bytes differ from the last one's (a flood of one message costs a comparison each; one
that does not deserialise is dropped, not raised in the executor); one that changes the
camera while an episode runs, once an image has shown the camera's size, is refused (logged
at most every 5 s, with the count): the executor's frames keep their size. Images of the wrong size or encoding, parcel poses that
do not match their ids or are not finite, and anything stamped ahead of this node's clock
are logged and dropped. A frame that came while
no episode ran (the last one of an episode) is not acted on, in the next episode either.
Started (or restarted) during an episode and given no frame to act on, it asks the executor
for one (``capture_frame``), and so picks up the episode where it stands.
Frames and camera_info are taken only from the cell's camera node, episode events only from
its executor (``camera_node``, ``executor_node``: by publisher GID, see ``pickcell.senders``;
a second graph or a stray process on the domain publishes on the same topics), and an end
event only for the episode that runs, with attempts an episode can have; anything else is
refused and logged at most every 5 s, with the count. An end event counts only from the
process whose start event began the episode (a twin with the executor's name in another
process is refused).
"""

from __future__ import annotations

import functools
import time

from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from pickcell import runtime
from pickcell.cell_clock import CHECKING_CLOCK_TICKS
from pickcell.conversions import camera_intrinsics, check_stamp, parcel_poses, received_image
from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, declare_all
from pickcell.qos import LATCHED, LATCHED_LAST
from pickcell.senders import Publishers, only_from, participant, sender_subscription
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Intrinsics
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses

FRESH_FRAME_AFTER_S = 1.0  # an episode without a frame to act on this long: ask for one (at most this often)
FRAMES_KEPT = 4  # the newest stamps whose parts are kept
MAX_CAMERA_INFO_BYTES = 4096  # a pinhole camera_info (5 distortion coefficients) is ~400 bytes serialised
LOG_EVERY_S = 5.0  # a refusal that can come at any rate is logged at most this often
ACTOR_PARAMS = (
    Param("camera_node", "camera", "Node whose frames and camera_info are taken (in this node's namespace, or /absolute; empty: any)"),
    Param("executor_node", "executor", "Node whose episode events are taken (in this node's namespace, or /absolute; empty: any)"),
)
IMAGE_INPUTS = {
    "rgb": ("camera/color/image_raw", "rgb8"),
    "depth": ("camera/depth/image_raw", "32FC1"),
    "segmentation": ("camera/segmentation/image_raw", "32SC1"),
}


class ActorNode(Node):
    """Base of the expert and policy nodes: subclasses name their ``parts`` (more with
    ``take_part``), their parameters and ``choose`` (and may set up for, or refuse, a
    camera in ``use_camera``)."""

    def __init__(self, name: str, parts: tuple[str, ...], params: tuple[Param, ...]) -> None:
        super().__init__(name)
        self.params = declare_all(self, params, CHECKING_CLOCK_TICKS)  # (its frames are checked against its clock)
        self.diagnostics = Diagnostics(self)
        self.intrinsics: Intrinsics | None = None  # the camera's, once its camera_info came and was accepted
        self.camera_info_raw = b""  # the last camera_info read (serialised): the same bytes again are not read
        self.camera_seen = False  # an image of the camera's intrinsics came: they hold until the episode's end
        self.refused_camera_infos = 0
        self.frames: dict[tuple[int, int], dict] = {}  # stamp -> parts received so far (the newest FRAMES_KEPT)
        self.between: set[tuple[int, int]] = set()  # stamps of frames that came while no episode ran
        self.tried: set[tuple[int, int]] = set()  # stamps of frames a goal was sent for
        self.episode: EpisodeEvent | None = None
        self.episode_from = b""  # the participant (GID prefix) of its STARTED event: only it ends the episode
        self.senders, self.refused_inputs = Publishers(self), 0  # the nodes of publisher GIDs; messages refused
        camera, executor = (self.node_name(self.params[k]) for k in ("camera_node", "executor_node"))
        # Subscribed first, so that an episode's end is read before a frame that came with it
        # (callbacks ready together run in the order their subscriptions were made).
        self.take(EpisodeEvent, "episode", executor, self.on_episode, LATCHED)
        self.take(CameraInfo, "camera/color/camera_info", camera, lambda raw, _: self.on_camera_info(raw), LATCHED_LAST, raw=True)
        self.camera_node = camera  # (full name) the only sender of the images taken
        self.parts: set[str] = set()
        for part in parts:
            self.take_part(part)
        self.pick_client = ActionClient(self, ExecutePick, "execute_pick")
        self.capture_client = self.create_client(Trigger, "capture_frame")
        self.in_flight = 0  # goals on their way or running
        self.last_progress_s = 0.0  # when the episode began, a goal ended or a frame was asked for (monotonic)
        runtime.steady_timer(self, 0.25, self.on_timer)

    def node_name(self, name: str) -> str:
        """The full name of a node given in this node's namespace or absolute ('': any node)."""
        return name if not name or name.startswith("/") else f"{self.get_namespace().rstrip('/')}/{name}"

    def take_part(self, part: str) -> None:
        """Take ``part`` (an image of IMAGE_INPUTS, or the parcel poses) of every frame too: a
        frame is complete once it has every part taken. For ``parts`` here; a subclass whose
        parts follow from its parameters takes the others in its own ``__init__``."""
        self.parts.add(part)
        if part == "poses":
            self.create_subscription(ParcelPoses, "parcel_poses", self.on_poses, QoSProfile(depth=5))
            return
        topic, encoding = IMAGE_INPUTS[part]
        callback = functools.partial(self.on_image, part=part, encoding=encoding)
        self.take(Image, topic, self.camera_node, lambda msg, _: callback(msg), qos_profile_sensor_data)

    def take(self, msg_type, topic: str, node: str, handle, qos: QoSProfile, raw: bool = False) -> None:
        """Subscribe ``topic``, handing on what ``node`` publishes (see ``senders.only_from``)."""
        full = self.resolve_topic_name(topic)
        refuse = functools.partial(self.refuse_input, full, f"not from {node}")
        sender_subscription(self, msg_type, full, only_from(self.senders, full, node, handle, refuse), qos, raw)

    def refuse_input(self, topic: str, reason: str, sender: str) -> None:
        """A message refused: counted, logged at most every LOG_EVERY_S."""
        self.refused_inputs += 1
        self.diagnostics.refuse("input", f"{topic} from {sender}: {reason}")
        self.get_logger().warning(
            f"refused {topic} from {sender}: {reason} [{self.refused_inputs} refused]", throttle_duration_sec=LOG_EVERY_S
        )

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        """The pick pixel (row, col) for a complete frame, or None to send nothing."""
        raise NotImplementedError

    def use_camera(self, intrinsics: Intrinsics) -> str:
        """Set up for the images of a camera with these intrinsics; why this actor cannot
        act on them ('' if it can)."""
        return ""

    def on_camera_info(self, raw: bytes) -> None:
        """Take the image size and intrinsics of the camera (when they change between
        episodes: frames of the old size are forgotten); a camera_info that is no pinhole
        camera, or one that changes the camera during an episode once an image of it came, is
        refused and logged; one the actor cannot act on leaves it without a camera."""
        if raw == self.camera_info_raw:
            return
        try:
            if len(raw) > MAX_CAMERA_INFO_BYTES:
                raise ValueError(f"{len(raw)} bytes, a pinhole camera's is at most {MAX_CAMERA_INFO_BYTES}")
            intrinsics = camera_intrinsics(deserialize_message(raw, CameraInfo))
        except (ValueError, RuntimeError) as err:  # (rclpy's RMWError for bytes that are no CameraInfo is a RuntimeError)
            self.refuse_camera_info(str(err))
            return
        if intrinsics == self.intrinsics:
            self.camera_info_raw = raw
            return
        running = self.episode is not None and self.episode.event == EpisodeEvent.STARTED
        if running and self.camera_seen:
            now, was = (f"{k.width_px} px, fx {k.fx_px:.2f} px" for k in (intrinsics, self.intrinsics))
            self.refuse_camera_info(f"{now} instead of {was} (its images') during episode {self.episode.episode}")
            return
        self.camera_info_raw, self.camera_seen = raw, False
        refused = self.use_camera(intrinsics)
        self.diagnostics.problem(f"not acting on this camera: {refused}" if refused else "")
        if refused:
            self.intrinsics = None
            self.get_logger().error(f"not acting on this camera: {refused}")
            return
        self.intrinsics = intrinsics
        self.frames.clear()
        self.get_logger().info(f"camera: {intrinsics.width_px} px, fx {intrinsics.fx_px:.2f} px", throttle_duration_sec=LOG_EVERY_S)

    def refuse_camera_info(self, reason: str) -> None:
        self.refused_camera_infos += 1
        self.diagnostics.refuse("camera_info", reason)
        self.get_logger().warning(
            f"refused a camera_info: {reason} [{self.refused_camera_infos} refused]", throttle_duration_sec=LOG_EVERY_S
        )

    def on_timer(self) -> None:
        """If an episode runs and for a second no goal ran and no frame to act on came (this
        actor was restarted mid-episode, the episode's first frame beat its start event, or
        the executor refused the last goal), ask the executor for a fresh frame; act."""
        running = self.episode is not None and self.episode.event == EpisodeEvent.STARTED
        stalled = running and not self.in_flight and time.monotonic() - self.last_progress_s > FRESH_FRAME_AFTER_S
        if stalled and self.actable() is None and self.capture_client.service_is_ready():
            self.last_progress_s = time.monotonic()
            self.capture_client.call_async(Trigger.Request())
        self.act()

    def on_image(self, msg: Image, part: str, encoding: str) -> None:
        if self.intrinsics is None:
            self.get_logger().warning(f"dropped {part} image: no usable camera_info yet", throttle_duration_sec=5.0)
            return
        try:
            array = received_image(msg, encoding, self.intrinsics.width_px, self.get_clock().now().nanoseconds)
        except ValueError as err:
            self.get_logger().warning(f"dropped {part} image: {err}")
            self.diagnostics.refuse("image", f"{part}: {err}")
            return
        self.diagnostics.count(f"{part}_images")
        self.camera_seen = True
        self.add_part(msg.header.stamp, part, array)

    def on_poses(self, msg: ParcelPoses) -> None:
        try:
            check_stamp(msg.header.stamp, self.get_clock().now().nanoseconds)
            poses = parcel_poses(msg)
        except ValueError as err:
            self.get_logger().warning(f"dropped parcel poses: {err}")
            self.diagnostics.refuse("poses", str(err))
            return
        self.add_part(msg.header.stamp, "poses", poses)

    def on_episode(self, msg: EpisodeEvent, gid: bytes) -> None:
        """An episode started, or the running one ended (with the attempts an episode can
        have, sent by the process that started it: not a twin of the executor's name)."""
        topic = self.resolve_topic_name("episode")
        if msg.event == EpisodeEvent.ENDED:
            running = self.episode is not None and self.episode.event == EpisodeEvent.STARTED
            if not running or (msg.episode, msg.seed) != (self.episode.episode, self.episode.seed):
                return  # not the episode that runs: nothing to end
            if not 1 <= msg.attempts <= C.ATTEMPTS_PER_EPISODE:
                self.refuse_input(topic, f"an end with {msg.attempts} attempts", "its executor")
                return
            if participant(gid) != self.episode_from:
                self.refuse_input(topic, "an end from another process than the one that started the episode", "a twin of its executor")
                return
        elif msg.event != EpisodeEvent.STARTED:
            self.refuse_input(topic, f"event {msg.event} is neither STARTED nor ENDED", "its executor")
            return
        else:
            self.episode_from = participant(gid)
        self.episode, self.last_progress_s = msg, time.monotonic()
        self.act()

    def add_part(self, stamp, part: str, value) -> None:
        key = (stamp.sec, stamp.nanosec)
        self.frames.setdefault(key, {})[part] = value
        if self.episode is None or self.episode.event != EpisodeEvent.STARTED:
            self.between.add(key)
        for old in sorted(self.frames)[:-FRAMES_KEPT]:
            del self.frames[old]
        self.between &= self.frames.keys()
        self.tried &= self.frames.keys()
        self.act()

    def actable(self) -> tuple[int, int] | None:
        """The newest complete frame of the running episode not acted on yet, if any."""
        done = self.between | self.tried
        ready = [k for k, parts in self.frames.items() if self.parts <= parts.keys() and k not in done]
        return max(ready, default=None)

    def act(self) -> None:
        """Send a goal for the newest complete frame not acted on, while an episode runs (a
        new frame comes once the arm is out of view: its goal waits at the executor while
        the arm finishes the last pick)."""
        running = self.episode is not None and self.episode.event == EpisodeEvent.STARTED
        key = self.actable() if running else None
        if key is None or not self.pick_client.server_is_ready():
            return
        pixel = self.choose(key, self.frames[key])
        if pixel is None:
            return
        self.tried.add(key)
        self.in_flight += 1
        self.diagnostics.count("goals")
        goal = ExecutePick.Goal(row=float(pixel[0]), col=float(pixel[1]))
        goal.frame_stamp.sec, goal.frame_stamp.nanosec = key
        self.pick_client.send_goal_async(goal).add_done_callback(self.on_goal_sent)

    def on_goal_sent(self, future) -> None:
        handle = future.result()
        if not handle.accepted:
            self.diagnostics.count("goals_refused_by_executor")
            self.goal_ended("the executor refused the goal")
            return
        handle.get_result_async().add_done_callback(self.on_result)

    def on_result(self, future) -> None:
        self.goal_ended(future.result().result.message)

    def goal_ended(self, message: str) -> None:
        self.get_logger().debug(f"pick ended: {message}")
        self.in_flight, self.last_progress_s = self.in_flight - 1, time.monotonic()
        self.act()
