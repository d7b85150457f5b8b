"""policy: the learned actor, a Q-map network choosing the pick pixel of each new frame.

Loads a bc/dql/ursfo checkpoint; greedy by default, exploring while a trainer sets
``epsilon`` (a uniformly random pixel with that probability) and ``temperature`` (> 0: a
pixel drawn from softmax(Q / temperature), Boltzmann), ROS parameters changeable at run time. For every colour frame it acts on
it publishes the Q map as a colour image (``policy/q_map``, rgb8, same stamp and frame
as the observation; view it in rqt_image_view or Foxglove). A checkpoint path published
on ``policy/weights`` (latched) replaces the weights without a restart, if it lies in ``weights_dir`` (default:
the start-up checkpoint's folder) and loads; otherwise the old weights stay.
"""

from __future__ import annotations

import cv2
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String

from pickcell import runtime
from pickcell.actor import ActorNode
from pickcell.conversions import image_msg
from pickcell.params import (
    FRAME_PREFIX,
    WEIGHTS_DIR,
    Param,
    ParameterError,
    check_weights_path,
    load_checkpoint_param,
    weights_folder,
)
from pickcell.qos import LATCHED, WEIGHTS_DATA
from pickcell.weights import WeightsAssembler
from pickcell_core.learning import checkpoint
from pickcell_core.learning.device import DEVICES, resolve_device, set_threads
from pickcell_core.learning.policy import QMapPolicy, choose_pixel
from pickcell_core.sim.camera import Intrinsics
from pickcell_core.sim.frames import CAMERA_FRAME
from pickcell_interfaces.msg import Weights

PARAMS = (
    Param("checkpoint", "", "Path of the bc/dql/ursfo .safetensors checkpoint to act with"),
    Param("await_weights", False, "With no checkpoint: act once weights come on policy/weights_data (a cell serving a remote trainer)"),
    WEIGHTS_DIR,
    Param("epsilon", 0.0, "Probability of a uniformly random pixel instead of the arg-max (0: greedy)", 0.0, 1.0, runtime=True),
    Param("temperature", 0.0, "Boltzmann exploration: draw from softmax(Q / temperature) (0: arg-max)", 0.0, 1e6, runtime=True),
    Param("seed", 0, "Seeds the exploration (set: a new stream from this seed)", 0, 2**31 - 1, runtime=True),
    Param(
        "torch_threads",
        1,
        "Torch intra-op threads of this process (inference of one frame at a time beside the other nodes; 0: every core)",
        0,
        256,
    ),
    Param("device", "cpu", "Where the network runs (auto: CUDA when present)", choices=DEVICES),
    Param("frame_id", CAMERA_FRAME, "Frame of the Q-map image (the observation's), after frame_prefix"),
    FRAME_PREFIX,
)


def heat_image(q: np.ndarray) -> np.ndarray:
    """An (H, W) value map as an (H, W, 3) uint8 RGB image (jet colour map, min..max)."""
    span = float(q.max() - q.min())
    scaled = np.zeros(q.shape, np.uint8) if span == 0.0 else ((q - q.min()) / span * 255.0).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_JET), cv2.COLOR_BGR2RGB)


class PolicyNode(ActorNode):
    """Sends the Q-map policy's pick for each new colour frame."""

    def __init__(self) -> None:
        super().__init__("policy", ("rgb",), PARAMS)
        p = self.params
        set_threads(p["torch_threads"])
        self.device = resolve_device(p["device"])
        self.policy: QMapPolicy | None = None  # await_weights: none until the first weights come
        if p["checkpoint"] or not p["await_weights"]:
            self.policy = self.load(p["checkpoint"])
        else:
            self.get_logger().info("no checkpoint: acting once weights come on policy/weights_data")
        # paths on policy/weights are loaded only from this folder (none: only weights_data)
        self.weights_dir = weights_folder(p["weights_dir"], p["checkpoint"]) if p["weights_dir"] or p["checkpoint"] else None
        self.epsilon, self.temperature, self.rng = p["epsilon"], p["temperature"], np.random.default_rng(p["seed"])
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.q_map_pub = self.create_publisher(Image, "policy/q_map", qos_profile_sensor_data)
        self.create_subscription(String, "policy/weights", self.on_weights, LATCHED)
        self.assembler = WeightsAssembler()
        self.create_subscription(Weights, "policy/weights_data", self.on_weights_data, WEIGHTS_DATA)

    def load(self, path: str, source: str = "parameter 'checkpoint'") -> QMapPolicy:
        """The policy of a checkpoint; ParameterError naming the problem."""
        policy = load_checkpoint_param(self, path, source=source, load=lambda p: QMapPolicy.from_checkpoint(p, self.device))
        return self.fitting(policy, path)

    def fitting(self, policy: QMapPolicy, source: str) -> QMapPolicy:
        """``policy`` if it was trained on the camera's image size; else ParameterError."""
        size = self.intrinsics.width_px if self.intrinsics is not None else None
        if size is not None and int(policy.meta.get("obs_size", size)) != size:
            raise ParameterError(f"checkpoint {source} was trained on {policy.meta['obs_size']} px frames, the camera's are {size} px")
        return policy

    def use_camera(self, intrinsics: Intrinsics) -> str:
        if self.policy is None:
            return ""
        trained = int(self.policy.meta.get("obs_size", intrinsics.width_px))
        if trained != intrinsics.width_px:
            return f"its images are {intrinsics.width_px} px, the checkpoint was trained on {trained} px frames"
        return ""

    def on_set_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == "epsilon":
                self.epsilon = param.value
            elif param.name == "temperature":
                self.temperature = param.value
            elif param.name == "seed":
                self.rng = np.random.default_rng(param.value)
            else:
                return SetParametersResult(successful=False, reason=f"'{param.name}' is fixed at start-up")
        return SetParametersResult(successful=True)

    def on_weights(self, msg: String) -> None:
        if self.weights_dir is None:
            self.get_logger().error("kept the current weights: no checkpoint and no weights_dir, so no path is trusted")
            return
        refused = check_weights_path(msg.data, self.weights_dir)
        if refused:
            self.get_logger().error(f"kept the current weights: {refused}")
            return
        try:
            self.policy = self.load(msg.data, "a path on policy/weights")
        except ParameterError as err:
            self.get_logger().error(f"kept the current weights: {err}")
            return
        self.get_logger().info(f"loaded weights of step {self.policy.meta.get('step')} from {msg.data}")

    def on_weights_data(self, msg: Weights) -> None:
        """A chunk of weights sent over DDS: loaded once its content is whole and its hash matches."""
        source = f"policy/weights_data (step {msg.step})"
        try:
            whole = self.assembler.add(msg)
            if whole is None:
                return
            tensors, meta = checkpoint.load_bytes(whole[0], whole[1], source, self.device)
            self.policy = self.fitting(QMapPolicy.from_state(tensors, meta, self.device, source), source)
        except ValueError as err:  # (a ParameterError and the checkpoint's read and mismatch errors are ValueErrors)
            self.get_logger().error(f"kept the current weights: {source}: {err}")
            return
        self.get_logger().info(f"loaded weights of step {self.policy.meta.get('step')} from {source}")

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        if self.policy is None:
            self.get_logger().warning("no weights yet: not acting", throttle_duration_sec=5.0)
            return None
        q = self.policy.q_values(parts["rgb"])
        header = Header(frame_id=self.params["frame_prefix"] + self.params["frame_id"])
        header.stamp.sec, header.stamp.nanosec = stamp
        self.q_map_pub.publish(image_msg(heat_image(q), "rgb8", header))
        return choose_pixel(q, self.epsilon, self.temperature, self.rng)


def main() -> None:
    """ros2 run pickcell policy"""
    runtime.run(PolicyNode)
