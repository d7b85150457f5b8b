"""What every actor of the cell shares: frames in, one ``execute_pick`` goal per frame out.

For the newest complete frame (its parts: images, parcel poses; one stamp) not acted on while an
episode runs (``pickcell_core.actor_frames``), ``choose`` gives a pixel: published on ``~/pick``
(PickPoint with the frame's stamp), as a base-frame pose on ``~/pick_pose`` with markers
(``pickcell.pick_poses``), and sent as a goal with that stamp (``send_goals`` false: only published,
e.g. on a played bag). Size and intrinsics come from the camera's latched camera_info
(``pickcell_core.actor_camera``); images of another size or encoding, bad poses, stamps ahead of
this node's clock are logged and dropped. Started mid-episode with no frame to act on, it asks the
executor for one (``capture_frame``). Frames and camera_info are taken only from the camera node,
episode events only from the executor (``camera_node``, ``executor_node``, by publisher GID:
``pickcell.senders``), an end only for the running episode, with attempts an episode can have,
from the process that began it; the rest is refused, logged every 5 s at most.
"""

from __future__ import annotations

import functools
import time

from builtin_interfaces.msg import Time
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from pickcell import runtime
from pickcell.actor_goals import PickGoals
from pickcell.cell_clock import CHECKING_CLOCK_TICKS
from pickcell.conversions import camera_info_intrinsics, check_stamp, parcel_poses
from pickcell.images import DEPTH, received_image
from pickcell.managed import AUTOSTART, ManagedNode
from pickcell.params import FRAME_PREFIX, Param, declare_all
from pickcell.pick_poses import PickPoses
from pickcell.qos import LATCHED, LATCHED_LAST
from pickcell.senders import Publishers, only_from, participant, sender_subscription
from pickcell_core.actor_camera import ActorCamera, camera_text
from pickcell_core.actor_frames import ActorFrames
from pickcell_core.episode_events import end_refusal
from pickcell_core.sim.camera import Intrinsics
from pickcell_core.sim.frames import BASE_FRAME
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC, DEPTH_TOPIC, SEGMENTATION_TOPIC
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses, PickPoint

FRESH_FRAME_AFTER_S = 1.0  # an episode without a frame to act on this long: ask for one (at most this often)
LOG_EVERY_S = 5.0  # a refusal that can come at any rate is logged at most this often
ACTOR_PARAMS = (
    Param("camera_node", "camera", "Node whose frames and camera_info are taken (in this node's namespace, or /absolute; empty: any)"),
    Param("executor_node", "executor", "Node whose episode events are taken (in this node's namespace, or /absolute; empty: any)"),
    Param("send_goals", True, "Send each pick to the executor (false: only publish it on ~/pick, e.g. acting on a played bag)"),
    Param("base_frame", BASE_FRAME, "Frame of the pick poses (the robot's base, REP 105), after frame_prefix"),
    FRAME_PREFIX,
    AUTOSTART,
)
IMAGE_INPUTS = {
    "rgb": (COLOR_TOPIC, "rgb8"),
    "depth": (DEPTH_TOPIC, DEPTH),  # 32FC1 (m) or 16UC1 (mm), in metres
    "segmentation": (SEGMENTATION_TOPIC, "32SC1"),
}


class ActorNode(ManagedNode):
    """Base of the expert and policy nodes: subclasses name their ``parts`` (more with
    ``take_part``), their parameters and ``choose`` (and may set up for, or refuse, a
    camera in ``use_camera``)."""

    def __init__(self, name: str, parts: tuple[str, ...], params: tuple[Param, ...]) -> None:
        super().__init__(name)
        self.params = declare_all(self, params, CHECKING_CLOCK_TICKS)  # (its frames are checked against its clock)
        self.camera = ActorCamera()  # the intrinsics it acts with, from the camera's camera_info
        self.frames = ActorFrames()  # the parts of the newest frames, and which of them were acted on
        self.episode: EpisodeEvent | None = None
        self.episode_from = b""  # the participant (GID prefix) of its STARTED event: only it ends the episode
        self.senders = Publishers(self)  # the nodes of publisher GIDs
        camera, executor = (self.node_name(self.params[k]) for k in ("camera_node", "executor_node"))
        # Subscribed first, so that an episode's end is read before a frame that came with it
        # (callbacks ready together run in the order their subscriptions were made).
        self.take(EpisodeEvent, "episode", executor, self.on_episode, LATCHED)
        self.take(CameraInfo, COLOR_INFO_TOPIC, camera, lambda raw, _: self.on_camera_info(raw), LATCHED_LAST, raw=True)
        self.camera_node = camera  # (full name) the only sender of the images taken
        self.poses = PickPoses(self, self.diagnostics, self.params["frame_prefix"] + self.params["base_frame"])
        self.subscribe_image("depth")  # always: the picks' poses need it
        for part in parts:
            self.take_part(part)
        self.goals = PickGoals(self, self.diagnostics, self.goal_ended)
        self.pick_pub = self.create_lifecycle_publisher(PickPoint, "~/pick", 10)
        self.frame_id = ""  # the colour images' (the camera's optical frame): the picks' frame
        self.capture_client = self.create_client(Trigger, "capture_frame")
        self.last_progress_s = 0.0  # when the episode began, a goal ended or a frame was asked for (monotonic)
        runtime.steady_timer(self, 0.25, self.on_timer)

    def node_name(self, name: str) -> str:
        """The full name of a node given in this node's namespace or absolute ('': any node)."""
        return name if not name or name.startswith("/") else f"{self.get_namespace().rstrip('/')}/{name}"

    def take_part(self, part: str) -> None:
        """Take ``part`` (an image of IMAGE_INPUTS, or the parcel poses) of every frame too: a
        frame is complete once it has every part taken. For ``parts`` here; a subclass whose
        parts follow from its parameters takes the others in its own ``__init__``."""
        self.frames.parts.add(part)
        if part == "poses":
            self.create_subscription(ParcelPoses, "parcel_poses", self.on_poses, QoSProfile(depth=5))
            return
        if part != "depth":
            self.subscribe_image(part)

    def subscribe_image(self, part: str) -> None:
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
        self.refuse("input", f"{topic} from {sender}: {reason}", f"refused {topic} from {sender}: {reason}")

    def refuse(self, kind: str, reason: str, line: str) -> None:
        """A refusal of ``kind``: counted on /diagnostics, ``line`` logged at most every LOG_EVERY_S with that count."""
        self.diagnostics.refuse(kind, reason)
        self.get_logger().warning(f"{line} [{self.diagnostics.health.refused[kind]} refused]", throttle_duration_sec=LOG_EVERY_S)

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        """The pick pixel (row, col) for a complete frame, or None to send nothing."""
        raise NotImplementedError

    def use_camera(self, intrinsics: Intrinsics) -> str:
        """Set up for the images of a camera with these intrinsics; why this actor cannot
        act on them ('' if it can)."""
        return ""

    def activate(self) -> None:
        """Act on the newest frame at once (an episode may be running)."""
        self.act()

    def on_camera_info(self, raw: bytes) -> None:
        """Take the image size and intrinsics of the camera (when they change between
        episodes: frames of the old size are forgotten); a camera_info that is no pinhole
        camera, or one that changes the camera during an episode once an image of it came, is
        refused and logged; one the actor cannot act on leaves it without a camera."""
        episode = self.episode.episode if self.running else None
        intrinsics, refusal = self.camera.offer(raw, camera_info_intrinsics, episode)
        if refusal:
            self.refuse("camera_info", refusal, f"refused a camera_info: {refusal}")
        if intrinsics is None:
            return
        refused = self.use_camera(intrinsics)
        self.diagnostics.problem(f"not acting on this camera: {refused}" if refused else "")
        if refused:
            self.camera.intrinsics = None
            self.get_logger().error(f"not acting on this camera: {refused}")
            return
        self.camera.intrinsics = intrinsics
        self.frames.forget()
        self.get_logger().info(f"camera: {camera_text(intrinsics)}", throttle_duration_sec=LOG_EVERY_S)

    def on_timer(self) -> None:
        """If an episode runs and for a second no goal ran and no frame to act on came (this
        actor was restarted mid-episode, the episode's first frame beat its start event, or
        the executor refused the last goal), ask the executor for a fresh frame; act."""
        stalled = self.running and not self.goals.in_flight and time.monotonic() - self.last_progress_s > FRESH_FRAME_AFTER_S
        if stalled and self.active and self.frames.actable() is None and self.capture_client.service_is_ready():
            self.last_progress_s = time.monotonic()
            self.capture_client.call_async(Trigger.Request())
        self.act()

    def on_image(self, msg: Image, part: str, encoding: str) -> None:
        if self.camera.intrinsics is None:
            self.get_logger().warning(f"dropped {part} image: no usable camera_info yet", throttle_duration_sec=5.0)
            return
        try:
            array = received_image(msg, encoding, self.camera.intrinsics.width_px, self.get_clock().now().nanoseconds)
        except ValueError as err:
            self.get_logger().warning(f"dropped {part} image: {err}")
            self.diagnostics.refuse("image", f"{part}: {err}")
            return
        self.diagnostics.count(f"{part}_images")
        self.camera.seen, self.frame_id = True, msg.header.frame_id  # (every image of the camera has its optical frame)
        if part == "depth":
            self.poses.depth_image((msg.header.stamp.sec, msg.header.stamp.nanosec), array)
        if part in self.frames.parts:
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
            if not self.running or (msg.episode, msg.seed) != (self.episode.episode, self.episode.seed):
                return  # not the episode that runs: nothing to end
            reason, sender = end_refusal(msg.attempts, participant(gid), self.episode_from)
            if reason:
                self.refuse_input(topic, reason, sender)
                return
        elif msg.event != EpisodeEvent.STARTED:
            self.refuse_input(topic, f"event {msg.event} is neither STARTED nor ENDED", "its executor")
            return
        else:
            started = (msg.episode, msg.seed, participant(gid))
            if not self.running or started != (self.episode.episode, self.episode.seed, self.episode_from):
                self.goals.forget()  # a new start (a restarted executor's too): no goal of before is waited for
            self.episode_from = started[2]
        self.episode, self.last_progress_s = msg, time.monotonic()
        self.act()

    def add_part(self, stamp: Time, part: str, value: object) -> None:
        """``part`` of the frame of ``stamp`` came (checked): act if a frame is complete."""
        self.frames.add((stamp.sec, stamp.nanosec), part, value, self.running)
        self.act()

    @property
    def running(self) -> bool:
        """An episode runs: its start came, its end not yet."""
        return self.episode is not None and self.episode.event == EpisodeEvent.STARTED

    def act(self) -> None:
        """Send a goal for the newest complete frame not acted on, while an episode runs (a
        new frame comes once the arm is out of view: its goal waits at the executor while
        the arm finishes the last pick)."""
        key = self.frames.actable() if self.running and self.active else None
        if key is None or (self.params["send_goals"] and not self.goals.client.server_is_ready()):
            return
        pixel = self.choose(key, self.frames.frames[key])
        if pixel is None:
            return
        self.frames.acted_on(key)
        stamped = Header(stamp=Time(sec=key[0], nanosec=key[1]), frame_id=self.frame_id)
        self.pick_pub.publish(PickPoint(header=stamped, row=int(pixel[0]), col=int(pixel[1])))
        self.poses.picked(key, self.frame_id, (int(pixel[0]), int(pixel[1])), self.camera.intrinsics)
        if self.params["send_goals"]:
            self.goals.send(key, pixel)

    def goal_ended(self, message: str) -> None:
        self.last_progress_s = time.monotonic()
        self.act()
