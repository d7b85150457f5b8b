"""Pick primitive on a real PyBullet world: side and top picks, refusals, outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from pickcell_core.policies.expert import ScriptedExpert
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.primitives import Outcome, in_workspace, pick_type_for


def _joints_home(cell) -> bool:
    return np.allclose(cell.world.joint_positions(), cell.primitive.q_out_of_camera, atol=0.01)


def _robot_in_view(cell) -> bool:
    return bool((cell.camera.capture().segmentation == cell.world.robot_id).any())


def test_single_parcel_side_pick_succeeds(lone_parcel_cell):
    cell, body = lone_parcel_cell
    centre, _ = cell.world.parcel_pose(body)
    point = np.array([centre[0] - C.PARCEL_EDGE_M / 2, centre[1], 0.17])
    result = cell.primitive.execute(point, "side")
    assert result.outcome == Outcome.SUCCESS and result.pick_type == "side"
    assert result.parcel_id == body and body not in cell.world.parcels  # delivered, carried away
    assert result.accuracy_error_m < 0.06
    assert _joints_home(cell) and not _robot_in_view(cell)


def test_single_parcel_top_pick_succeeds(lone_parcel_cell):
    cell, body = lone_parcel_cell
    centre, _ = cell.world.parcel_pose(body)
    point = centre + np.array([0.0, 0.0, C.PARCEL_EDGE_M / 2])
    result = cell.primitive.execute(point, "side_top")
    assert result.outcome == Outcome.SUCCESS and result.pick_type == "top"
    assert result.accuracy_error_m < 0.01
    assert _joints_home(cell) and not _robot_in_view(cell)


def test_out_of_workspace_is_refused_before_any_motion(cell):
    steps, joints = cell.world.sim_steps, cell.world.joint_positions()
    for point in ([0.3, 0.0, 1.0], [1.8, 1.2, 1.0], [1.8, 0.0, 0.05], [np.nan, 0.0, 1.0]):
        result = cell.primitive.execute(np.array(point), "side")
        assert result.outcome == Outcome.OUT_OF_WORKSPACE and result.sim_steps == 0
    assert cell.world.sim_steps == steps and np.array_equal(cell.world.joint_positions(), joints)


def test_pick_in_empty_space_ends_without_contact(lone_parcel_cell):
    cell, _ = lone_parcel_cell
    result = cell.primitive.execute(np.array([1.9, -0.6, 1.2]), "side")
    assert result.outcome == Outcome.NO_CONTACT and result.parcel_id == -1
    assert _joints_home(cell)


def test_unreachable_point_is_refused_before_motion(cell):
    steps = cell.world.sim_steps
    result = cell.primitive.execute(np.array([2.5, 1.0, 2.5]), "side")  # a workspace corner out of reach
    assert result.outcome == Outcome.UNREACHABLE and result.sim_steps == 0 and cell.world.sim_steps == steps


def test_pick_type_by_mode():
    assert pick_type_for(0.3, "side") == "side"
    assert pick_type_for(0.3, "side_top") == "top"
    assert pick_type_for(0.5, "side_top") == "top"  # the second row's top face
    assert pick_type_for(0.62, "side_top") == "side"
    assert in_workspace([1.0, 0.0, 1.0]) and not in_workspace([1.0, 0.0, 0.1])


def test_waypoints_are_reported_in_order(lone_parcel_cell):
    cell, body = lone_parcel_cell
    centre, _ = cell.world.parcel_pose(body)
    names = []
    cell.primitive.execute(np.array([centre[0] - C.PARCEL_EDGE_M / 2, centre[1], 0.17]), "side", names.append)
    assert names == ["pre_pick", "approach", "grip", "post_pick", "lift", "turn", "drop", "descent", "release", "out_of_camera"]


def _parcels_at_rest(cell) -> bool:
    import pybullet as pb

    speeds = [np.linalg.norm(pb.getBaseVelocity(b, physicsClientId=cell.world.client_id)[0]) for b in cell.world.parcels]
    return max(speeds) < 0.05


def test_wrong_pick_brings_the_stack_down_and_leaves_a_consistent_world(cell):
    column = {b: p for b, (p, _) in cell.parcel_poses().items() if abs(p[1] - 0.08) < 0.05}
    bottom = min(column, key=lambda b: column[b][2])
    centre = column[bottom]
    result = cell.primitive.execute(np.array([centre[0] - C.PARCEL_EDGE_M / 2, centre[1], 0.17]), "side")
    assert result.parcel_id == bottom
    # nothing floats: every parcel that stood on it came down by (at least) one row
    for body, before in column.items():
        if body != bottom and body in cell.world.parcels:
            assert cell.world.parcel_pose(body)[0][2] < before[2] - 0.2, body
    assert _joints_home(cell) and not _robot_in_view(cell) and _parcels_at_rest(cell)


def test_spent_step_budget_ends_in_timeout_and_the_arm_comes_home(lone_parcel_cell, monkeypatch):
    from pickcell_core.sim import primitives

    cell, body = lone_parcel_cell
    monkeypatch.setattr(primitives, "HOLD_BUDGET_STEPS", 0)
    centre, _ = cell.world.parcel_pose(body)
    result = cell.primitive.execute(np.array([centre[0] - C.PARCEL_EDGE_M / 2, centre[1], 0.17]), "side")
    assert result.outcome == Outcome.TIMEOUT
    assert cell.world.held_parcel is None and _joints_home(cell) and not _robot_in_view(cell)


def test_weak_suction_drops_the_parcel(lone_parcel_cell, monkeypatch):
    cell, body = lone_parcel_cell
    monkeypatch.setattr(C, "SUCTION_MAX_FORCE_N", 2.0)  # cannot hold a 3 kg parcel
    centre, _ = cell.world.parcel_pose(body)
    result = cell.primitive.execute(np.array([centre[0] - C.PARCEL_EDGE_M / 2, centre[1], 0.17]), "side")
    assert result.outcome == Outcome.DROPPED and body in cell.world.parcels  # it stays in the world
    assert cell.world.held_parcel is None and _joints_home(cell) and _parcels_at_rest(cell)


def _same_frame(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("rgb", "depth_m", "segmentation"))


@pytest.mark.parametrize("policy", ["expert", "random"])
def test_the_frame_taken_when_the_view_clears_is_the_world_the_next_pick_finds(policy):
    """The next frame is taken during the attempt (at the drop pose, the wall at rest)
    so the camera can render while the arm finishes; it must equal a frame taken after the
    attempt, once per attempt, whatever the outcome."""
    cell = PickingCell()
    rng = np.random.default_rng(5)
    early_count, outcomes = 0, set()
    for mode in C.MODES:
        cell.reset(4, mode)
        expert = ScriptedExpert(mode)
        for _ in range(12):
            calls = []
            pixel = expert.act(cell.frame, cell.parcel_poses()) if policy == "expert" else tuple(rng.integers(0, 160, 2))
            attempt = cell.pick(pixel, on_view_clear=lambda calls=calls: calls.append(cell.world.sim_steps))
            assert len(calls) == 1
            early_count += calls[0] < cell.world.sim_steps
            outcomes.add(attempt.result.outcome)
            assert _same_frame(cell.frame, cell.camera.capture())
    cell.close()
    if policy == "expert":
        assert early_count == 24  # every expert pick clears the view at the drop pose
    else:
        assert early_count >= 1 and len(outcomes) >= 2
