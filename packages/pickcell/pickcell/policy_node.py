"""policy: the learned actor, a Q-map network choosing the pick pixel of each new frame.

Loads a bc/dql/ursfo/bco checkpoint; greedy by default, exploring while a trainer sets
``epsilon`` (a uniformly random pixel with that probability) and ``temperature`` (> 0: a
pixel drawn from softmax(Q / temperature), Boltzmann), ROS parameters changeable at run time. For every colour frame it acts on
it publishes the Q map as a colour image (``policy/q_map``, rgb8, same stamp and frame
as the observation; view it in rqt_image_view or Foxglove). A checkpoint path published
on ``policy/weights`` (latched) replaces the weights without a restart, if it lies in ``weights_dir`` (default:
the start-up checkpoint's folder) and loads; otherwise the old weights stay. Weights sent
as data (``policy/weights_data``) are checked before any of their bytes are kept (see
pickcell.weights), within a byte budget, signed with ``weights_key`` if it is set; each
refusal is counted and logged (rate-limited, with a summary of the counts).

``mask`` (fixed at start-up) says which pixels it may pick: ``none`` (every pixel) or
``workspace`` (those whose point, deprojected from the frame's depth,
``camera/aligned_depth_to_color/image_raw``, with the camera_info's intrinsics, lies in the safety workspace:
learning/mask.py; a pixel without a finite depth is out); empty, the start-up checkpoint's
(its meta ``mask``; none if it has none, or with no checkpoint). With ``workspace`` it waits
for each frame's depth too, and every pick, greedy or exploring, lies in the mask; weights
loaded later do not change it.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String

from pickcell import runtime
from pickcell.actor import ACTOR_PARAMS, ActorNode
from pickcell.images import image_msg
from pickcell.params import (
    WEIGHTS_DIR,
    Param,
    ParameterError,
    check_weights_path,
    load_checkpoint_param,
    weights_folder,
)
from pickcell.qos import LATCHED, weights_data_reader
from pickcell.senders import SenderExecutor
from pickcell.weights import CHUNK_BYTES, MAX_CHUNKS, WEIGHTS_KEY, WeightsAssembler, key_param
from pickcell_core.learning import checkpoint
from pickcell_core.learning.device import DEVICES, resolve_device, set_threads
from pickcell_core.learning.mask import MASKS, checkpoint_mask, workspace_mask
from pickcell_core.learning.policy import QMapPolicy, choose_pixel, heat_image
from pickcell_core.sim.camera import Deprojector, Intrinsics
from pickcell_core.sim.frames import CAMERA_FRAME
from pickcell_interfaces.msg import Weights

PARAMS = (
    Param("checkpoint", "", "Path of the bc/dql/ursfo/bco .safetensors checkpoint to act with"),
    Param("await_weights", False, "With no checkpoint: act once weights come on policy/weights_data (a cell serving a remote trainer)"),
    WEIGHTS_DIR,
    Param("epsilon", 0.0, "Probability of a uniformly random pixel instead of the arg-max (0: greedy)", 0.0, 1.0, runtime=True),
    Param("temperature", 0.0, "Boltzmann exploration: draw from softmax(Q / temperature) (0: arg-max)", 0.0, 1e6, runtime=True),
    Param("seed", 0, "Seeds the exploration (set: a new stream from this seed)", 0, 2**31 - 1, runtime=True),
    Param(
        "mask",
        "",
        "Pixels it may pick: none (every pixel) or workspace (those whose depth point lies in the workspace); empty: the checkpoint's",
        choices=("", *MASKS),
    ),
    Param(
        "torch_threads",
        1,
        "Torch intra-op threads of this process (inference of one frame at a time beside the other nodes; 0: every core)",
        0,
        256,
    ),
    Param("device", "cpu", "Where the network runs (auto: CUDA when present)", choices=DEVICES),
    Param("frame_id", CAMERA_FRAME, "Frame of the Q-map image (the observation's), after frame_prefix"),
    WEIGHTS_KEY,
    Param("weights_budget_mb", 256, "Bytes of weights_data contents whose chunks are still coming, all together, MiB", 1, 1024),
    Param("weights_expiry_s", 30.0, "A weights_data content with no new chunk for this long is dropped, s", 0.1, 3600.0),
    *ACTOR_PARAMS,
)
REFUSAL_LOG_S = 2.0  # at most one line per refused weights message this often; then a summary of the counts


class PolicyNode(ActorNode):
    """Sends the Q-map policy's pick for each new colour frame."""

    def __init__(self) -> None:
        super().__init__("policy", ("rgb",), PARAMS)
        p = self.params
        set_threads(p["torch_threads"])
        self.device = resolve_device(p["device"])
        self.policy: QMapPolicy | None = None  # unconfigured, or await_weights: none until the first weights come
        self.mask, self.deprojector = "none", None  # (configure) the pixels it may pick; (workspace) of the camera's intrinsics
        self.epsilon, self.temperature, self.rng = p["epsilon"], p["temperature"], np.random.default_rng(p["seed"])
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.q_map_pub = self.create_lifecycle_publisher(Image, "policy/q_map", qos_profile_sensor_data)
        self.last_refusal, self.summarised = "", 0  # the last weights refusal; the count the last summary said
        self.start(p["autostart"])

    def configure(self) -> None:
        """Load the weights (or wait for them: await_weights), fix the mask, take weights as they come."""
        p = self.params
        key = key_param(p["weights_key"])
        if p["checkpoint"] or not p["await_weights"]:
            self.policy = self.load(p["checkpoint"])
            self.diagnostics.set("weights_step", self.policy.meta.get("step"))
        else:
            self.get_logger().info("no checkpoint: acting once weights come on policy/weights_data")
            self.diagnostics.set("weights_step", "none yet")
        try:
            self.mask = checkpoint_mask(p["mask"], self.policy.meta if self.policy is not None else None)
        except ValueError as err:  # a checkpoint's meta that names no mask
            raise ParameterError(f"parameter 'mask' of node '{self.get_name()}': {err}") from err
        if self.mask == "workspace":
            self.take_part("depth")
        if self.camera.intrinsics is not None:  # its camera_info came while it was unconfigured
            self.use_camera(self.camera.intrinsics)
        origin = "its parameter" if p["mask"] else "the checkpoint's" if self.policy is not None else "no checkpoint"
        self.get_logger().info(f"mask: {self.mask} ({origin})")
        # paths on policy/weights are loaded only from this folder (none: only weights_data)
        self.weights_dir = weights_folder(p["weights_dir"], p["checkpoint"]) if p["weights_dir"] or p["checkpoint"] else None
        self.create_subscription(String, "policy/weights", self.on_weights, LATCHED)
        budget_bytes = p["weights_budget_mb"] * 2**20
        self.assembler = WeightsAssembler(budget_bytes, p["weights_expiry_s"], key, on_drop=self.refuse_weights)
        depth = min(MAX_CHUNKS, budget_bytes // CHUNK_BYTES + 1)
        self.create_subscription(Weights, "policy/weights_data", self.on_weights_data, weights_data_reader(depth))
        runtime.steady_timer(self, REFUSAL_LOG_S, self.on_weights_timer)
        if key is not None:
            self.get_logger().info(f"weights over DDS: only contents signed with the key of {p['weights_key']}")

    def cleanup(self) -> None:
        """Drop the weights and the depth part (configure takes them again: the weights topics are latched)."""
        self.policy = None
        self.frames.parts.discard("depth")  # (its subscription, made in configure, goes with the cleanup)

    def load(self, path: str, source: str = "parameter 'checkpoint'") -> QMapPolicy:
        """The policy of a checkpoint; ParameterError naming the problem."""
        policy = load_checkpoint_param(self, path, source=source, load=lambda p: QMapPolicy.from_checkpoint(p, self.device))
        return self.fitting(policy, path)

    def fitting(self, policy: QMapPolicy, source: str) -> QMapPolicy:
        """``policy`` if it was trained on the camera's image size; else ParameterError."""
        size = self.camera.intrinsics.width_px if self.camera.intrinsics is not None else None
        if size is not None and policy.meta.get("obs_size", size) != size:  # (not an int, from a peer: no fit)
            raise ParameterError(f"checkpoint {source} was trained on {policy.meta['obs_size']} px frames, the camera's are {size} px")
        return policy

    def use_camera(self, intrinsics: Intrinsics) -> str:
        if self.mask == "workspace":
            self.deprojector = Deprojector(intrinsics)
        if self.policy is None:
            return ""
        trained = self.policy.meta.get("obs_size", intrinsics.width_px)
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
            self.diagnostics.refuse("weights_path", refused)
            return
        try:
            self.policy = self.load(msg.data, "a path on policy/weights")
        except ParameterError as err:
            self.get_logger().error(f"kept the current weights: {err}")
            self.diagnostics.refuse("weights_path", str(err))
            return
        self.loaded(msg.data)

    def on_weights_data(self, msg: Weights) -> None:
        """A chunk of weights sent over DDS: loaded once its content is whole and checks out."""
        source = f"policy/weights_data (step {msg.step})"
        try:
            whole = self.assembler.add(msg, time.monotonic())
            if whole is None:
                return
            tensors, meta = checkpoint.load_bytes(whole[0], whole[1], source, self.device)
            self.policy = self.fitting(QMapPolicy.from_state(tensors, meta, self.device, source), source)
        except Exception as err:  # a peer's message, whatever it holds, must not end the node
            self.refuse_weights(getattr(err, "kind", "load"), f"{source}: {str(err)[:300]}")
            return
        self.loaded(source)

    def loaded(self, source: str) -> None:
        step = self.policy.meta.get("step")
        self.get_logger().info(f"loaded weights of step {step} from {source}")
        self.diagnostics.set("weights_step", step)

    def refuse_weights(self, kind: str, reason: str) -> None:
        """Count a refused weights message (or a dropped partial content) and log it, rate-limited."""
        self.last_refusal = reason
        self.diagnostics.refuse(f"weights_{kind}", reason)
        line = f"kept the current weights: {reason} [{self.weights_refused().total()} refused]"
        self.get_logger().error(line, throttle_duration_sec=REFUSAL_LOG_S)

    def weights_refused(self) -> Counter[str]:
        """Refused weights_data messages and dropped partial contents, by kind (as /diagnostics counts them)."""
        counts = self.diagnostics.health.refused
        return Counter(
            {kind.removeprefix("weights_"): n for kind, n in counts.items() if kind.startswith("weights_") and kind != "weights_path"}
        )

    def on_weights_timer(self) -> None:
        """Drop expired partial contents; log the refusal counts when they changed."""
        self.assembler.expire(time.monotonic())
        refused = self.weights_refused()
        total = refused.total()
        if total != self.summarised:
            self.summarised = total
            kinds = ", ".join(f"{kind} {n}" for kind, n in refused.most_common())
            self.get_logger().warning(f"weights data: {total} refused so far ({kinds}); the last: {self.last_refusal}")

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        if self.policy is None:
            self.get_logger().warning("no weights yet: not acting", throttle_duration_sec=5.0)
            return None
        q = self.policy.q_values(parts["rgb"])
        header = Header(frame_id=self.params["frame_prefix"] + self.params["frame_id"])
        header.stamp.sec, header.stamp.nanosec = stamp
        self.q_map_pub.publish(image_msg(heat_image(q), "rgb8", header))
        mask = workspace_mask(parts["depth"], self.deprojector) if self.mask == "workspace" else None
        return choose_pixel(q, self.epsilon, self.temperature, self.rng, mask)


def main() -> None:
    """ros2 run pickcell policy"""
    runtime.run(PolicyNode, executor_type=SenderExecutor)
