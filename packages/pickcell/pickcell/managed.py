"""The base of the managed nodes (executor, expert, policy): an ``rclpy.lifecycle.LifecycleNode``
whose subclasses set up what they work with in ``configure`` and start acting in ``activate``;
``active`` says whether they act. What a hook creates on the node (publishers, subscriptions,
services, clients, timers, action servers) is destroyed with the transition back (cleanup,
deactivate), after the hook that undoes the rest (``cleanup``, ``deactivate``). With
``autostart`` (default) a node configures and activates itself at start-up, and one whose
configure fails exits as one that refuses its parameters (exit 2, the reason on stderr);
without it (the commands that start a graph pass false) it waits unconfigured for
``pickcell.lifecycle_manager``, and a failed transition leaves it in the state it was in, its
reason logged as an ERROR and on /diagnostics (with the state among the key values).

Around three quirks of rclpy 7.1 (Jazzy): a transition callback's exception is dropped
unlogged (the node goes through errorprocessing back to unconfigured, whatever it had set
up still there); one that returns anything but a ``TransitionCallbackReturn`` raises out of
the executor's spin (the process dies, its state machine stuck in the transition); and a
``change_state`` request by id for a transition its current state does not have raises out
of the spin too: one request from any peer on the domain ends the node (``ros2 lifecycle
set`` sends the label, which rclpy checks; launch_ros sends the id only).
"""

from __future__ import annotations

from collections.abc import Callable

from lifecycle_msgs.srv import ChangeState
from rclpy.client import Client
from rclpy.lifecycle import LifecycleNode, LifecyclePublisher, LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from pickcell.diagnostics import Diagnostics
from pickcell.params import Param, ParameterError
from pickcell.qos_watch import GraphWarnings

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
AUTOSTART = Param("autostart", True, "Configure and activate at start-up (false: wait unconfigured for a lifecycle manager)")


def guard_change_state(node: LifecycleNode) -> None:
    """Have ``node``'s change_state service answer success false (logged as a warning) to a
    request by id for a transition its current state does not have, instead of ending the node."""
    service = node._service_change_state
    answer = service.callback

    def guarded(request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
        available = {t[0] for t in node._state_machine.available_transitions}
        if request.transition.label or request.transition.id in available:
            return answer(request, response)
        state = node._state_machine.current_state[1]
        node.get_logger().warning(f"refused change_state: '{state}' has no transition of id {request.transition.id}")
        response.success = False
        return response

    service.callback = guarded


class ManagedNode(GraphWarnings, LifecycleNode):
    """A lifecycle node with its health on /diagnostics (``diagnostics``) whose transitions
    run the hooks below; a hook that raises fails its transition."""

    def __init__(self, name: str, **kwargs) -> None:
        super().__init__(name, **kwargs)
        guard_change_state(self)
        self.diagnostics = Diagnostics(self)
        self.diagnostics.set("state", "unconfigured")
        self.active = False  # activated: it acts (sends, serves) on what comes
        self.transition_failure = ""  # why its last transition failed
        self.made: dict[str, list] = {"configure": [], "activate": []}  # what each hook created, destroyed with its undoing

    def configure(self) -> None:
        """Set up what the node works with (it raises: configure fails, ``cleanup`` runs)."""

    def cleanup(self) -> None:
        """Undo what ``configure`` did beyond creating entities (whatever part of it there is:
        also after a configure that failed part way)."""

    def activate(self) -> None:
        """Start acting (``active`` is true already; it raises: activate fails, ``deactivate`` runs)."""

    def deactivate(self) -> None:
        """Stop acting (``active`` is false already): undo what ``activate`` did beyond creating entities."""

    def start(self, autostart: bool) -> None:
        """At the end of ``__init__``: with ``autostart``, configure and activate now; if either
        fails, the node destroyed (no one else holds it yet: its threads stop) and ParameterError
        with the reason."""
        if autostart and (self.trigger_configure() != SUCCESS or self.trigger_activate() != SUCCESS):
            reason = f"node '{self.get_name()}': {self.transition_failure}"
            self.destroy_node()
            raise ParameterError(reason)

    def state_label(self) -> str:
        """The label of its current state (rclpy has no getter): unconfigured, inactive, active,
        finalized, or a transition state (configuring ...) within a hook."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.run("configure", self.configure):
            return self.reached("inactive")
        self.undo("configure", self.cleanup)
        return FAILURE  # (back to unconfigured)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.undo("configure", self.cleanup)
        return self.reached("unconfigured")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        super().on_activate(state)  # its lifecycle publishers send from now on
        self.active = True
        if self.run("activate", self.activate):
            return self.reached("active")
        self.on_deactivate(state)
        return FAILURE  # (back to inactive)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        super().on_deactivate(state)  # its lifecycle publishers send nothing from now on
        self.undo("activate", self.deactivate)
        return self.reached("inactive")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Finalized (``ros2 lifecycle set NODE shutdown``): it stops acting and undoes its hooks
        for the state it was in, as ``destroy_node`` does (rclpy's default leaves it acting)."""
        self.active = False
        if state.label == "active":
            super().on_deactivate(state)
            self.undo("activate", self.deactivate)
        if state.label in ("inactive", "active"):
            self.undo("configure", self.cleanup)
        return self.reached("finalized")

    def destroy_node(self) -> None:
        """Undo what the hooks did (rclpy runs no transition at shutdown), then destroy the node."""
        self.active, state = False, self.state_label()
        if state == "active":
            self.undo("activate", self.deactivate)
        if state in ("inactive", "active"):
            self.undo("configure", self.cleanup)
        super().destroy_node()

    def run(self, name: str, hook: Callable[[], None]) -> bool:
        """Run the hook of transition ``name`` (configure, activate), keeping what it creates:
        True; False if it raised, its reason logged as an ERROR and on /diagnostics."""
        before = self.entities()
        try:
            hook()
        except Exception as err:  # whatever it was, the node stays up and says why
            self.transition_failure = f"{name} failed: {err}"
            self.get_logger().error(self.transition_failure)
            self.diagnostics.fail(self.transition_failure)
            return False
        finally:
            self.made[name] += [e for e in self.entities() if e not in before]
        return True

    def undo(self, name: str, hook: Callable[[], None]) -> None:
        """Run ``hook``, then destroy what the hook of ``name`` created (a hook that raises is
        logged: the entities go all the same)."""
        try:
            hook()
        except Exception as err:  # the transition back goes through: the node stops acting
            self.get_logger().error(f"undoing {name}: {err}")
        for entity in reversed(self.made[name]):
            self.destroy_entity(entity)
        self.made[name] = []

    def entities(self) -> set:
        """Every publisher, subscription, client, service, timer and waitable (action server or client) of the node."""
        return {*self.publishers, *self.subscriptions, *self.clients, *self.services, *self.timers, *self.waitables}

    def destroy_entity(self, entity: object) -> None:
        """Destroy one of ``entities()``."""
        for kind, destroy in (
            (LifecyclePublisher, self.destroy_lifecycle_publisher),
            (Publisher, self.destroy_publisher),
            (Subscription, self.destroy_subscription),
            (Client, self.destroy_client),
            (Service, self.destroy_service),
            (Timer, self.destroy_timer),
        ):
            if isinstance(entity, kind):
                destroy(entity)
                return
        entity.destroy()  # an action server or client: removes itself from the node

    def reached(self, state: str) -> TransitionCallbackReturn:
        """SUCCESS, the node's new ``state`` logged and on /diagnostics."""
        self.get_logger().info(f"lifecycle: {state}")
        self.diagnostics.set("state", state)
        return SUCCESS
