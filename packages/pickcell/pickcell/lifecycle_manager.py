"""The bring-up's lifecycle manager, as nav2's drives its nodes: from a node of the command's
own (the driver), managed nodes (``rclpy.lifecycle``; full names such as /cell_0/executor)
are brought to active, each configured in order before any is activated, and back to
unconfigured in reverse order (``pickcell_core.lifecycle_steps``), over their
``~/get_state`` and ``~/change_state`` services (what ``ros2 lifecycle get`` / ``set``
call). A transition that fails or is not answered in time is a ``LifecycleError`` naming
the node, the transition and the state the node is in; the node's reason is in its log.

While it waits, the driver node is spun by an executor of its own context (its other
callbacks run too: the bring-up's driver keeps taking results), so no other thread may spin it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pickcell_core.lifecycle_steps import GOAL_STATES, failure_text, plan, transitions

SERVICE_WAIT_S = 60.0  # a node's lifecycle services come within this of its start (the policy imports torch first; as READY_TIMEOUT_S)
TRANSITION_TIMEOUT_S = 90.0  # above the executor's camera_wait_s (60 s): its configure waits for the camera
STATE_WAIT_S = 2.0  # a get_state not answered by then is sent again (the service can look ready before it is matched)
RESEND_S = 5.0  # a change_state neither answered nor taken by then is sent again, likewise
POLL_S = 0.05
TRANSITION_IDS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
    "cleanup": Transition.TRANSITION_CLEANUP,
}


class LifecycleError(RuntimeError):
    """A managed node did not come to the state asked for: ``node`` (its full name), the
    ``transition`` tried ('' if none was) and the ``state`` it is in (None: not known)."""

    def __init__(self, message: str, node: str, transition: str = "", state: str | None = None) -> None:
        super().__init__(message)
        self.node, self.transition, self.state = node, transition, state


class _Peer:
    """The lifecycle service clients of one managed node."""

    def __init__(self, node: Node, name: str) -> None:
        self.name = name
        self.change = node.create_client(ChangeState, f"{name}/change_state")
        self.get = node.create_client(GetState, f"{name}/get_state")

    def ready(self) -> bool:
        return self.change.service_is_ready() and self.get.service_is_ready()


def drive(
    node: Node,
    names: Sequence[str],
    goal: str,
    service_wait_s: float = SERVICE_WAIT_S,
    transition_timeout_s: float = TRANSITION_TIMEOUT_S,
    check: Callable[[], None] | None = None,
) -> None:
    """Bring every node of ``names`` (each once) from the state it is in to ``goal``, in the
    order of ``lifecycle_steps.plan``: to active, each configured (in order), then each
    activated (in order); to unconfigured, each deactivated (in reverse order), then each
    cleaned up (in reverse order; a finalized node is down already). LifecycleError if a
    node's services do not come within ``service_wait_s`` or a transition fails or takes over
    ``transition_timeout_s``; ``check`` is called while waiting (the bring-up's ``Graph.check``:
    a dead node's error)."""
    names = list(dict.fromkeys(names))
    peers = {name: _Peer(node, name) for name in names}
    spin = _Spinner(node, check)
    try:
        if not spin.until(lambda: all(p.ready() for p in peers.values()), service_wait_s):
            missing = [name for name, p in peers.items() if not p.ready()]
            message = f"no lifecycle services of {', '.join(missing)} within {service_wait_s:.0f} s (is it running, and a managed node?)"
            raise LifecycleError(message, missing[0])
        states = _states(spin, peers, goal, service_wait_s)
        for name, label in plan([n for n in names if n in states], states, goal):
            states[name] = _change(spin, peers[name], label, states[name], transition_timeout_s)
    finally:
        spin.close()
        for peer in peers.values():
            node.destroy_client(peer.change)
            node.destroy_client(peer.get)


class _Spinner:
    """Spins the driver node (an executor of its context: the driver's other callbacks run
    too), calling ``check`` between spins."""

    def __init__(self, node: Node, check: Callable[[], None] | None) -> None:
        self.node, self.check = node, check
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    def until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``condition()`` (True) or ``timeout_s`` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if self.check is not None:
                self.check()
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=POLL_S)
        return True

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()


def _states(spin: _Spinner, peers: dict[str, _Peer], goal: str, wait_s: float) -> dict[str, str]:
    """The state of each node (a finalized one left out on the way down: it is down already);
    LifecycleError naming one that does not answer within ``wait_s`` or is in a state from which
    it cannot be brought to ``goal`` (finalized, on the way up)."""
    states = {}
    for name, peer in peers.items():
        state = _state(spin, peer, wait_s)
        if state is None:
            raise LifecycleError(f"node {name}: get_state not answered within {wait_s:.0f} s", name)
        if state == "finalized" and goal == "unconfigured":
            continue
        try:
            transitions(state, goal)
        except ValueError as err:
            raise LifecycleError(f"node {name}: {err}", name, state=state) from err
        states[name] = state
    return states


def _change(spin: _Spinner, peer: _Peer, label: str, before: str, timeout_s: float) -> str:
    """Make transition ``label``; the state it led to. The node's state is what counts (a
    lost answer, or a refused duplicate of a request that went through, changes nothing): a
    request neither answered nor taken after RESEND_S, the node idle in ``before``, is sent
    again (lost to a service that looked ready before it was matched). LifecycleError unless
    the node ends in the transition's goal state within ``timeout_s``."""
    request = ChangeState.Request(transition=Transition(id=TRANSITION_IDS[label], label=label))
    deadline = time.monotonic() + timeout_s
    future = peer.change.call_async(request)
    while not spin.until(future.done, min(RESEND_S, max(0.0, deadline - time.monotonic()))):
        now = _state(spin, peer, STATE_WAIT_S)  # (None while the node is busy in the transition)
        if now == GOAL_STATES[label] or time.monotonic() >= deadline:
            peer.change.remove_pending_request(future)
            break
        if now == before and not future.done():
            peer.change.remove_pending_request(future)
            future = peer.change.call_async(request)
    now = _state(spin, peer, STATE_WAIT_S)
    if now == GOAL_STATES[label]:
        return now
    raise LifecycleError(failure_text(peer.name, label, before, now, future.done()), peer.name, label, now)


def _state(spin: _Spinner, peer: _Peer, wait_s: float) -> str | None:
    """The label of ``peer``'s state; None if it does not answer within ``wait_s`` (a request
    unanswered after STATE_WAIT_S is sent again)."""
    deadline = time.monotonic() + wait_s
    while True:
        future = peer.get.call_async(GetState.Request())
        if spin.until(future.done, min(STATE_WAIT_S, max(0.0, deadline - time.monotonic()))):
            return future.result().current_state.label
        peer.get.remove_pending_request(future)
        if time.monotonic() >= deadline:
            return None
