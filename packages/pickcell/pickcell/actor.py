"""What every actor of the cell shares: frames in, one ``execute_pick`` goal per frame out.

An actor collects the image parts it needs (and the parcel poses, if it needs them)
of each new frame, all with one stamp; once a frame is complete while an episode runs,
it asks ``choose`` for a pixel and sends one goal carrying that stamp. Images of the
wrong size or encoding are logged and dropped. A frame that came while no episode ran (the
last one of an episode) is not acted on, in the next episode either. Started (or restarted)
during an episode and given no frame to act on, it asks the camera for one, and so picks up
the episode where it stands.
"""

from __future__ import annotations

import functools
import time

from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from pickcell.conversions import image_array, pose_arrays
from pickcell.params import Param, declare_all
from pickcell.qos import LATCHED
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, ParcelPoses

FRESH_FRAME_AFTER_S = 1.0
OBS_SIZE = Param("obs_size", 160, "Side of the square observation, pixels (as the camera's)", 16, 1024)
IMAGE_INPUTS = {
    "rgb": ("camera/color/image_raw", "rgb8"),
    "depth": ("camera/depth/image_raw", "32FC1"),
    "segmentation": ("camera/segmentation/image_raw", "32SC1"),
}


class ActorNode(Node):
    """Base of the expert and policy nodes: subclasses name their ``parts``, their
    parameters (``OBS_SIZE`` among them) and ``choose``."""

    def __init__(self, name: str, parts: tuple[str, ...], params: tuple[Param, ...]) -> None:
        super().__init__(name)
        self.params = declare_all(self, params)
        self.obs_size, self.parts = self.params["obs_size"], set(parts)
        self.frames: dict[tuple[int, int], dict] = {}  # stamp -> parts received so far
        self.between: set[tuple[int, int]] = set()  # stamps of frames that came while no episode ran
        self.episode: EpisodeEvent | None = None
        self.acted_on: tuple[int, int] | None = None
        # Subscribed first, so that an episode's end is read before a frame that came with it
        # (callbacks ready together run in the order their subscriptions were made).
        self.create_subscription(EpisodeEvent, "episode", self.on_episode, LATCHED)
        for part in self.parts & IMAGE_INPUTS.keys():
            topic, encoding = IMAGE_INPUTS[part]
            callback = functools.partial(self.on_image, part=part, encoding=encoding)
            self.create_subscription(Image, topic, callback, qos_profile_sensor_data)
        if "poses" in self.parts:
            self.create_subscription(ParcelPoses, "parcel_poses", self.on_poses, QoSProfile(depth=5))
        self.pick_client = ActionClient(self, ExecutePick, "execute_pick")
        self.capture_client = self.create_client(Trigger, "camera/capture")
        self.asked_for_frame = False
        self.episode_seen_s = 0.0  # when the latest episode event came in
        self.create_timer(0.25, self.on_timer)

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        """The pick pixel (row, col) for a complete frame, or None to send nothing."""
        raise NotImplementedError

    def on_timer(self) -> None:
        """If an episode has run for a second and no frame to act on came (this actor was
        restarted mid-episode, or the episode's first frame beat its start event), ask the
        camera for one, once an episode; retry acting meanwhile."""
        running = self.episode is not None and self.episode.event == EpisodeEvent.STARTED
        waited = running and time.monotonic() - self.episode_seen_s > FRESH_FRAME_AFTER_S
        nothing = not self.frames or max(self.frames) in self.between
        if not self.asked_for_frame and nothing and waited and self.capture_client.service_is_ready():
            self.asked_for_frame = True
            self.capture_client.call_async(Trigger.Request())
        self.act()

    def on_image(self, msg: Image, part: str, encoding: str) -> None:
        try:
            array = image_array(msg, encoding, self.obs_size)
        except ValueError as err:
            self.get_logger().warning(f"dropped {part} image: {err}")
            return
        self.add_part(msg.header.stamp, part, array)

    def on_poses(self, msg: ParcelPoses) -> None:
        self.add_part(msg.header.stamp, "poses", {i: pose_arrays(p) for i, p in zip(msg.ids, msg.poses, strict=True)})

    def on_episode(self, msg: EpisodeEvent) -> None:
        self.episode, self.episode_seen_s = msg, time.monotonic()
        self.asked_for_frame = False
        self.act()

    def add_part(self, stamp, part: str, value) -> None:
        key = (stamp.sec, stamp.nanosec)
        self.frames.setdefault(key, {})[part] = value
        if self.episode is None or self.episode.event != EpisodeEvent.STARTED:
            self.between.add(key)
        for old in [k for k in self.frames if k < key]:
            del self.frames[old]
        self.between &= self.frames.keys()
        self.act()

    def act(self) -> None:
        """Send a goal for the newest complete frame, once, while an episode runs (a new
        frame comes only once the arm is out of view, i.e. after the last pick)."""
        if self.episode is None or self.episode.event != EpisodeEvent.STARTED or not self.frames:
            return
        key = max(self.frames)
        parts = self.frames[key]
        if key == self.acted_on or key in self.between or not self.parts <= parts.keys() or not self.pick_client.server_is_ready():
            return
        pixel = self.choose(key, parts)
        if pixel is None:
            return
        self.acted_on = key
        goal = ExecutePick.Goal(row=float(pixel[0]), col=float(pixel[1]))
        goal.frame_stamp.sec, goal.frame_stamp.nanosec = key
        self.pick_client.send_goal_async(goal).add_done_callback(self.on_goal_sent)

    def on_goal_sent(self, future) -> None:
        handle = future.result()
        if not handle.accepted:
            return
        handle.get_result_async().add_done_callback(self.on_result)

    def on_result(self, future) -> None:
        self.get_logger().debug(f"pick ended: {future.result().result.message}")
        self.act()
