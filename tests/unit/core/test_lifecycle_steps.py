"""The transitions that bring managed nodes up and down, in nav2's order (no ROS)."""

from __future__ import annotations

import pytest

from pickcell_core.lifecycle_steps import GOAL_STATES, LEVELS, failure_text, plan, transitions

CELL = ["/cell_0/executor", "/cell_0/policy"]


@pytest.mark.parametrize(
    ("state", "goal", "expected"),
    [
        ("unconfigured", "active", ["configure", "activate"]),
        ("inactive", "active", ["activate"]),
        ("active", "active", []),
        ("active", "unconfigured", ["deactivate", "cleanup"]),
        ("inactive", "unconfigured", ["cleanup"]),
        ("active", "inactive", ["deactivate"]),
        ("unconfigured", "inactive", ["configure"]),
        ("unconfigured", "unconfigured", []),
    ],
)
def test_transitions_from_each_state_to_each_goal(state, goal, expected):
    assert transitions(state, goal) == expected


def test_each_transition_ends_in_its_goal_state():
    for state in LEVELS:
        for goal in LEVELS:
            here = state
            for transition in transitions(state, goal):
                here = GOAL_STATES[transition]
            assert here == goal, (state, goal)


@pytest.mark.parametrize("state", ["finalized", "configuring", "errorprocessing", "unknown", ""])
def test_a_state_that_cannot_be_driven_is_refused_by_name(state):
    with pytest.raises(ValueError, match=f"state '{state}' is not one a node is driven between"):
        transitions(state, "active")
    with pytest.raises(ValueError, match=f"'{state}'"):
        transitions("active", state)


def test_up_configures_every_node_in_order_before_activating_any():
    states = dict.fromkeys(CELL, "unconfigured")
    assert plan(CELL, states, "active") == [
        ("/cell_0/executor", "configure"),
        ("/cell_0/policy", "configure"),
        ("/cell_0/executor", "activate"),
        ("/cell_0/policy", "activate"),
    ]


def test_down_deactivates_every_node_in_reverse_order_before_cleaning_any_up():
    states = dict.fromkeys(CELL, "active")
    assert plan(CELL, states, "unconfigured") == [
        ("/cell_0/policy", "deactivate"),
        ("/cell_0/executor", "deactivate"),
        ("/cell_0/policy", "cleanup"),
        ("/cell_0/executor", "cleanup"),
    ]


def test_a_plan_starts_each_node_from_the_state_it_is_in():
    states = {"/cell_0/executor": "active", "/cell_0/policy": "unconfigured", "/cell_1/policy": "inactive"}
    names = [*CELL, "/cell_1/policy"]
    assert plan(names, states, "active") == [
        ("/cell_0/policy", "configure"),
        ("/cell_0/policy", "activate"),
        ("/cell_1/policy", "activate"),
    ]
    assert plan(names, states, "inactive") == [("/cell_0/executor", "deactivate"), ("/cell_0/policy", "configure")]
    assert plan(names, dict.fromkeys(names, "active"), "active") == []


def test_a_plan_names_the_node_whose_state_cannot_be_driven():
    with pytest.raises(ValueError, match="node /cell_0/policy: state 'finalized'"):
        plan(CELL, {"/cell_0/executor": "unconfigured", "/cell_0/policy": "finalized"}, "active")


def test_failure_text_names_node_transition_and_states():
    failed = failure_text("/cell_0/policy", "configure", "unconfigured", "unconfigured", answered=True)
    assert failed == "node /cell_0/policy: transition 'configure' (from 'unconfigured') failed; it is 'unconfigured' now"
    lost = failure_text("/cell_0/executor", "activate", "inactive", None, answered=False)
    assert lost.startswith("node /cell_0/executor: transition 'activate' (from 'inactive') was not answered in time;")
    assert "does not answer get_state" in lost
