"""reward: the task reward service f(s, a) of the paper (the style term comes with learning).

``compute_reward`` answers f = 1 - 2 * accuracy_error on a successful pick, else 0,
the style term (0 until a discriminator is attached) and r_tot = lambda1 * f + style.
"""

from __future__ import annotations

from rclpy.node import Node

from pickcell import runtime
from pickcell.params import Param, declare_all
from pickcell_core.sim.cell import task_reward
from pickcell_interfaces.msg import PickResult
from pickcell_interfaces.srv import ComputeReward

PARAMS = (Param("lambda1", 1.0, "Weight of the task reward f in r_tot", 0.0, 100.0),)


class RewardNode(Node):
    """Serves the reward of transitions."""

    def __init__(self) -> None:
        super().__init__("reward")
        self.lambda1 = declare_all(self, PARAMS)["lambda1"]
        self.srv = self.create_service(ComputeReward, "compute_reward", self.on_request)

    def on_request(self, request: ComputeReward.Request, response: ComputeReward.Response) -> ComputeReward.Response:
        response.task_reward = task_reward(request.result.outcome == PickResult.SUCCESS, request.result.accuracy_error_m)
        response.style_reward = 0.0
        response.total_reward = self.lambda1 * response.task_reward + response.style_reward
        return response


def main() -> None:
    """ros2 run pickcell reward"""
    runtime.run(RewardNode)
