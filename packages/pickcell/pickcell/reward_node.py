"""reward: the reward of a transition, r_tot = lambda1 * f + lambda2 * style.

``compute_reward`` answers the task reward f(s, a) = 1 - 2 * accuracy_error on a
successful pick, else 0; with ``use_discriminator`` the style term
max(0, 1 - (D(s, s') - 1)^2 / 4) from the discriminator service (URSfO), else 0; and
r_tot. ``lambda2`` follows the trainer's schedule: the trainer sets it, and ``style_on``
(success: the style term only where f > 0), at run time. A
request whose images are not two rgb8 images of one size, whose outcome is not a pick's, or
whose successful pick has an accuracy error outside [0, 0.5 m] (where f reaches 0) is refused
(``success`` false, the reason in ``message`` and the log).
"""

from __future__ import annotations

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from pickcell import runtime
from pickcell.conversions import OUTCOME_NAMES
from pickcell.diagnostics import Diagnostics
from pickcell.images import image_array
from pickcell.params import Param, declare_all
from pickcell.qos import REQUESTS
from pickcell.qos_watch import GraphWarnings
from pickcell_core.learning.style import STYLE_ON, shaped_reward, style_reward
from pickcell_core.task import accuracy_error_problem, task_reward
from pickcell_interfaces.msg import PickResult
from pickcell_interfaces.srv import ComputeReward, ScoreTransitions

DISCRIMINATOR_WAIT_S = 1.0
PARAMS = (
    Param("lambda1", 1.0, "Weight of the task reward f in r_tot", 0.0, 100.0, runtime=True),
    Param("lambda2", 0.0, "Weight of the style term in r_tot (set by the trainer as its schedule runs)", 0.0, 100.0, runtime=True),
    Param("style_on", "all", "Transitions that earn the style term: all, or success (f > 0)", choices=STYLE_ON, runtime=True),
    Param("use_discriminator", False, "Ask the discriminator service for the style term (URSfO)"),
    Param("discriminator_service", "/discriminator/score_transitions", "The discriminator's ScoreTransitions service"),
)


class RewardNode(GraphWarnings):
    """Serves the reward of transitions."""

    def __init__(self) -> None:
        super().__init__("reward")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.lambda1, self.lambda2, self.use_discriminator = p["lambda1"], p["lambda2"], p["use_discriminator"]
        self.style_on = p["style_on"]
        self.add_on_set_parameters_callback(self.on_set_parameters)
        # the discriminator's answer comes in on its own callback group while a request waits
        self.disc_client = self.create_client(ScoreTransitions, p["discriminator_service"], callback_group=MutuallyExclusiveCallbackGroup())
        self.srv = self.create_service(ComputeReward, "compute_reward", self.on_request, qos_profile=REQUESTS)

    def on_set_parameters(self, params) -> SetParametersResult:
        """Apply lambda1, lambda2 and style_on, all of a request or none of it."""
        for param in params:
            if param.name not in ("lambda1", "lambda2", "style_on"):
                return SetParametersResult(successful=False, reason=f"'{param.name}' is fixed at start-up")
            if param.name == "style_on" and param.value not in STYLE_ON:
                return SetParametersResult(successful=False, reason=f"style_on must be one of {STYLE_ON}, got {param.value!r}")
        for param in params:
            setattr(self, param.name, param.value)
        return SetParametersResult(successful=True)

    def on_request(self, request: ComputeReward.Request, response: ComputeReward.Response) -> ComputeReward.Response:
        reason = refusal(request)
        if reason:
            self.get_logger().warning(f"refused a reward request: {reason}")
            self.diagnostics.refuse("request", reason)
            response.success, response.message = False, reason
            return response
        response.success = True
        self.diagnostics.count("requests")
        response.task_reward = task_reward(request.result.outcome == PickResult.SUCCESS, request.result.accuracy_error_m)
        response.style_reward = self.style(request) if self.use_discriminator else 0.0
        response.total_reward = shaped_reward(response.task_reward, response.style_reward, self.lambda1, self.lambda2, self.style_on)
        return response

    def style(self, request: ComputeReward.Request) -> float:
        """The style term of (s, s') from the discriminator; 0 (and a warning) without one."""
        if not self.disc_client.wait_for_service(timeout_sec=DISCRIMINATOR_WAIT_S):
            self.get_logger().warning("no discriminator service: style term 0")
            self.diagnostics.fail("no discriminator service: style term 0")
            return 0.0
        answer = self.disc_client.call(ScoreTransitions.Request(states=[request.state], next_states=[request.next_state]))
        if len(answer.scores) != 1:
            self.get_logger().warning("the discriminator refused the pair (size or encoding): style term 0")
            return 0.0
        return float(style_reward(np.asarray(answer.scores))[0])


def refusal(request: ComputeReward.Request) -> str:
    """Why a reward request cannot be answered ('' if it can)."""
    try:
        image_array(request.state, "rgb8", request.state.height)
        image_array(request.next_state, "rgb8", request.state.height)
    except ValueError as err:
        return f"state and next_state must be rgb8 images of one square size: {err}"
    outcome = request.result.outcome
    if outcome not in OUTCOME_NAMES or outcome == PickResult.REJECTED:
        return f"outcome {outcome} is not the outcome of a pick"
    return accuracy_error_problem(outcome == PickResult.SUCCESS, request.result.accuracy_error_m)


def main() -> None:
    """ros2 run pickcell reward"""
    runtime.run(RewardNode, threads=2)
