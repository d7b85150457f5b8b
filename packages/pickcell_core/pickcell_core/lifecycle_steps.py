"""The transitions that bring managed (lifecycle) nodes to a state, in the order nav2's
lifecycle manager makes them: up, every node is configured (in the order given) before any
is activated (in that order); down, every node is deactivated (in reverse order) before any
is cleaned up (in reverse order). States and transitions by their labels (lifecycle_msgs'
``State`` and ``Transition``: what ``ros2 lifecycle`` prints); no ROS here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

LEVELS = ("unconfigured", "inactive", "active")  # the primary states a node is driven between, lowest first
UP = ("configure", "activate")  # UP[i]: LEVELS[i] -> LEVELS[i + 1]
DOWN = ("cleanup", "deactivate")  # DOWN[i]: LEVELS[i + 1] -> LEVELS[i]
PHASES = ("deactivate", "cleanup", "configure", "activate")  # a plan's transitions, by kind, in this order
GOAL_STATES = {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured"}


def transitions(state: str, goal: str) -> list[str]:
    """The transitions, in order, from primary ``state`` to ``goal`` (each one of LEVELS);
    ValueError for any other state (finalized, a transition state such as configuring)."""
    for label in (state, goal):
        if label not in LEVELS:
            raise ValueError(f"state '{label}' is not one a node is driven between ({', '.join(LEVELS)})")
    here, there = LEVELS.index(state), LEVELS.index(goal)
    if there >= here:
        return list(UP[here:there])
    return list(reversed(DOWN[there:here]))


def plan(names: Sequence[str], states: Mapping[str, str], goal: str) -> list[tuple[str, str]]:
    """(node, transition) pairs that bring every node of ``names`` from its state in
    ``states`` to ``goal``: phase by phase (PHASES), the nodes of an upward phase in the order
    of ``names``, those of a downward one in reverse; ValueError naming a node whose state
    cannot be driven."""
    steps: dict[str, list[str]] = {}
    for name in names:
        try:
            steps[name] = transitions(states[name], goal)
        except ValueError as err:
            raise ValueError(f"node {name}: {err}") from err
    pairs = []
    for phase in PHASES:
        order = names if phase in UP else list(reversed(names))
        pairs += [(name, phase) for name in order if phase in steps[name]]
    return pairs


def failure_text(node: str, transition: str, before: str, now: str | None, answered: bool) -> str:
    """What to say of a transition that failed (``answered``: the node said so) or was not
    answered in time: the node, the transition, the state it was in and the one it is in
    (``now`` None: it did not say)."""
    what = "failed" if answered else "was not answered in time"
    where = f"it is '{now}' now" if now is not None else "it does not answer get_state (still in the transition, or gone)"
    return f"node {node}: transition '{transition}' (from '{before}') {what}; {where}"
