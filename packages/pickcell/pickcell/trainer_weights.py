"""What the trainer node sends to and asks of the cells' other nodes: the newest weights to
the policy (and discriminator) nodes, the schedules (epsilon, temperature, lambda1, lambda2)
as their parameters, and the reward service's (f, style, r_tot) of each transition, logged."""

from __future__ import annotations

import math

import numpy as np
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Header, String

from pickcell.images import image_msg
from pickcell.trainer_cells import CellLinks
from pickcell.weights import weights_messages
from pickcell_core.learning import checkpoint
from pickcell_core.refusals import Refusal
from pickcell_interfaces.msg import PickResult, Weights
from pickcell_interfaces.srv import ComputeReward


class WeightsOut:
    """The trainer node's weights, schedules and rewards (a part of ``TrainerNode``)."""

    def publish_weights(self) -> None:
        """Write actor.safetensors (Q network, and D for ursfo) and announce it to every cell
        (its path, or its bytes: weights_transport); the schedules go out again next (to
        nodes started again since)."""
        for links in self.links:
            links.sent_epsilon = links.sent_lambdas = None
        tensors, meta = self.learner.actor_state()
        path = checkpoint.save(self.out_dir / "actor", tensors, meta | {"obs_size": self.p["obs_size"]})
        self.weights_path = path.resolve()
        if self.p["weights_transport"] == "data":  # the tensors themselves, for cells on other hosts
            self.weights_messages = weights_messages(path, self.learner.step, self.get_clock().now().to_msg(), self.weights_key)
        for cell, links in zip(self.cells, self.links, strict=True):
            self.send_weights(links, cell.ns)
        if self.p["algorithm"] == "ursfo":
            self.disc_weights_pub.publish(String(data=str(self.weights_path)))

    def send_weights(self, links: CellLinks, ns: str) -> None:
        """The newest weights to one cell's (in ``ns``) policy node."""
        if self.p["weights_transport"] != "data":
            links.weights_pub.publish(String(data=str(self.weights_path)))
            return
        if links.weights_data_pub is None:  # transient-local, keeping the chunks of the newest content only
            qos = QoSProfile(depth=len(self.weights_messages), durability=DurabilityPolicy.TRANSIENT_LOCAL)
            links.weights_data_pub = self.create_publisher(Weights, f"{ns}/policy/weights_data", qos)
        for msg in self.weights_messages:
            links.weights_data_pub.publish(msg)

    def send_schedules(self) -> None:
        """Epsilon and temperature to each cell's policy node, lambda1, lambda2 and style_on to its
        reward node (whose logged r_tot is then the learner's), when they change (for each cell
        whose node answers)."""
        eps = (round(self.learner.epsilon(), 3), float(self.learner.temperature()))
        cfg = self.learner.cfg
        lam = (float(cfg.lambda1), round(self.learner.lambda2(), 3), cfg.style_on) if self.p["algorithm"] == "ursfo" else None
        for c in self.live_cells():
            links = self.links[c]
            if eps != links.sent_epsilon and links.policy_params.services_are_ready():
                links.policy_params.set_parameters([Parameter("epsilon", value=float(eps[0])), Parameter("temperature", value=eps[1])])
                links.sent_epsilon = eps
            if lam is not None and lam != links.sent_lambdas and links.reward_params.services_are_ready():
                names = ("lambda1", "lambda2", "style_on")
                links.reward_params.set_parameters([Parameter(n, value=v) for n, v in zip(names, lam, strict=True)])
                links.sent_lambdas = lam

    def log_reward(self, c: int, s: np.ndarray, result: PickResult, s_next: np.ndarray) -> None:
        """Ask the cell's reward service for (f, style, r_tot) of a transition; log it."""
        client = self.links[c].reward_client
        if not client.service_is_ready():
            return
        request = ComputeReward.Request(state=image_msg(s, "rgb8", Header()), result=result)
        request.next_state = image_msg(s_next, "rgb8", Header())
        request.action.row, request.action.col = result.row, result.col
        step = self.learner.step
        future = client.call_async(request)
        future.add_done_callback(lambda f: self.log_reward_answer(step, c, f.result()))

    def log_reward_answer(self, step: int, c: int, answer: ComputeReward.Response) -> None:
        """The reward service's answer for the transition of ``step``: logged, or refused if it is no answer."""
        rewards = (answer.task_reward, answer.style_reward, answer.total_reward)
        if not answer.success or not all(math.isfinite(r) for r in rewards):
            why = answer.message[:200] if not answer.success else f"rewards {rewards} are not finite"
            self.refuse(f"{self.cells[c].ns}/compute_reward", "its server", Refusal("answer", why))
            return
        self.run.log.log(step, "reward", {"task": answer.task_reward, "style": answer.style_reward, "total": answer.total_reward})
