"""Closed-form IK of the arm, checked against PyBullet's forward kinematics of the URDF."""

from __future__ import annotations

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim import kinematics as K
from pickcell_core.sim.world import World


def test_fk_matches_pybullet_and_ik_round_trips():
    world = World()
    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(100):
        q = rng.uniform(K.LOWER_RAD * 0.9, K.UPPER_RAD * 0.9)
        q[2] = abs(q[2]) + 0.05  # elbow up
        world.reset_joints(q)
        pos, rot = world.tool_pose()
        pos_k, rot_k = K.tool_pose(q)
        assert np.allclose(pos, pos_k, atol=1e-6) and np.allclose(rot, rot_k, atol=1e-6)
        q_ik = K.solve_ik(pos, rot, q + rng.normal(0.0, 0.05, 6))
        if q_ik is not None:
            solved += 1
            pos_ik, rot_ik = K.tool_pose(q_ik)
            assert np.allclose(pos_ik, pos, atol=1e-9) and np.allclose(rot_ik, rot, atol=1e-9)
            assert np.all(q_ik >= K.LOWER_RAD) and np.all(q_ik <= K.UPPER_RAD)
    world.close()
    assert solved >= 95


def test_out_of_reach_pose_has_no_solution():
    assert K.solve_ik(np.array([3.5, 0.0, 1.0]), np.eye(3), np.array(C.REST_JOINTS_RAD)) is None


def test_rest_pose_is_the_out_of_camera_pose():
    pos, rot = K.tool_pose(np.array(C.REST_JOINTS_RAD))
    assert np.allclose(pos, C.OUT_OF_CAMERA_POSE[0], atol=1e-3)
    assert np.allclose(rot, K.euler_matrix(C.OUT_OF_CAMERA_POSE[1]), atol=1e-3)
