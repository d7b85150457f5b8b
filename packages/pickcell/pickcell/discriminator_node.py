"""discriminator: URSfO's D(s, s') as a service, for the reward node's style term.

``/discriminator/score_transitions`` takes a batch of (s, s') colour frames and answers
D for each (LSGAN scale: +1 looks like the expert, -1 like the agent). Weights come from a ursfo
checkpoint; a path published on ``discriminator/weights`` (latched) replaces them
without a restart, if it lies in ``weights_dir`` (default: the start-up checkpoint's
folder) and loads; otherwise the old weights stay.
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import String

from pickcell import runtime
from pickcell.diagnostics import Diagnostics
from pickcell.images import image_array
from pickcell.params import WEIGHTS_DIR, Param, ParameterError, check_weights_path, declare_all, load_checkpoint_param, weights_folder
from pickcell.qos import LATCHED, REQUESTS
from pickcell.qos_watch import GraphWarnings
from pickcell_core.learning.device import DEVICES, resolve_device, set_threads
from pickcell_core.learning.ursfo import load_discriminator, score
from pickcell_interfaces.srv import ScoreTransitions

PARAMS = (
    Param("checkpoint", "", "Path of the ursfo .safetensors checkpoint whose discriminator to serve"),
    WEIGHTS_DIR,
    Param(
        "torch_threads", 1, "Torch intra-op threads of this process (scores a pair at a time beside the other nodes; 0: every core)", 0, 256
    ),
    Param("device", "cpu", "Where the network runs (auto: CUDA when present)", choices=DEVICES),
)


class DiscriminatorNode(GraphWarnings):
    """Serves D for batches of observation pairs."""

    def __init__(self) -> None:
        super().__init__("discriminator")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        set_threads(p["torch_threads"])
        self.device = resolve_device(p["device"])
        self.disc = self.load(p["checkpoint"])
        self.weights_dir = weights_folder(p["weights_dir"], p["checkpoint"])
        self.create_subscription(String, "discriminator/weights", self.on_weights, LATCHED)
        self.srv = self.create_service(ScoreTransitions, "~/score_transitions", self.on_request, qos_profile=REQUESTS)

    def load(self, path: str, source: str = "parameter 'checkpoint'"):
        """The discriminator of a checkpoint; ParameterError naming the problem."""
        return load_checkpoint_param(self, path, source=source, load=lambda p: load_discriminator(p, self.device))

    def on_weights(self, msg: String) -> None:
        refused = check_weights_path(msg.data, self.weights_dir)
        if refused:
            self.get_logger().error(f"kept the current weights: {refused}")
            self.diagnostics.refuse("weights_path", refused)
            return
        try:
            self.disc = self.load(msg.data, "a path on discriminator/weights")
        except ParameterError as err:
            self.get_logger().error(f"kept the current weights: {err}")
            self.diagnostics.refuse("weights_path", str(err))
            return
        self.get_logger().info(f"loaded the discriminator from {msg.data}")

    def on_request(self, request: ScoreTransitions.Request, response: ScoreTransitions.Response) -> ScoreTransitions.Response:
        if len(request.states) != len(request.next_states):
            reason = f"{len(request.states)} states but {len(request.next_states)} next states"
            self.get_logger().warning(f"refused: {reason}")
            self.diagnostics.refuse("batch", reason)
            return response
        size = self.disc.obs_size
        try:
            obs = [image_array(m, "rgb8", size) for m in request.states]
            nxt = [image_array(m, "rgb8", size) for m in request.next_states]
        except ValueError as err:
            self.get_logger().warning(f"refused a batch: {err}")
            self.diagnostics.refuse("batch", str(err))
            return response
        self.diagnostics.count("pairs", len(obs))
        if obs:
            response.scores = score(self.disc, np.stack(obs), np.stack(nxt)).astype(np.float32).tolist()
        return response


def main() -> None:
    """ros2 run pickcell discriminator"""
    runtime.run(DiscriminatorNode)
