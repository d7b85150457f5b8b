"""The pick as a base-frame pose: the tree lookup, the rotation's quaternion, position and approach."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from pickcell_core.pick_pose import approach_axis, pick_pose
from pickcell_core.sim.camera import Deprojector, camera_pose, observation_intrinsics
from pickcell_core.sim.frames import camera_transform, quaternion_from_matrix, transform_between


def test_a_frame_is_found_through_the_tree_and_loops_or_other_trees_give_none():
    quarter = tuple(pb.getQuaternionFromEuler((0.0, 0.0, np.pi / 2)))
    tree = [
        ("base", "a", (1.0, 0.0, 0.0), quarter),
        ("a", "b", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
        ("base", "c", (0.0, 2.0, 0.0), quarter),
    ]
    position, rotation = transform_between(tree, "b", "base")
    assert np.allclose(position, (1.0, 1.0, 0.0)) and np.allclose(rotation @ (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    position, _ = transform_between(tree, "b", "c")  # up to the common root, then down
    assert np.allclose(position, (-1.0, -1.0, 0.0))  # (1, -1) from c in the base, c turned a quarter
    assert transform_between(tree, "b", "elsewhere") is None
    assert transform_between([("x", "y", (0, 0, 0), (0, 0, 0, 1)), ("y", "x", (0, 0, 0), (0, 0, 0, 1))], "x", "base") is None
    position, rotation = transform_between([camera_transform()], camera_transform()[1], camera_transform()[0])
    assert np.allclose(position, camera_pose()[0]) and np.allclose(rotation, camera_pose()[1])


def test_the_quaternion_of_a_matrix_is_pybullets_up_to_sign():
    for euler in ((0.0, 0.0, 0.0), (0.3, -1.2, 2.9), (np.pi, 0.0, 0.0), (0.0, np.pi, 0.1), (1.0, 0.5, -np.pi)):
        quat = pb.getQuaternionFromEuler(euler)
        got = quaternion_from_matrix(np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3))
        assert min(np.abs(np.subtract(got, quat)).max(), np.abs(np.add(got, quat)).max()) < 1e-9


def test_a_pixel_on_a_wall_facing_the_robot_is_its_point_approached_along_plus_x():
    """A flat wall at x = 2 m: the pose is the pixel's point on it and the approach runs into it."""
    intrinsics = observation_intrinsics(64)
    deproject = Deprojector(intrinsics, camera_pose())
    unit_depth = deproject.xyz(np.ones((64, 64), np.float32)) - deproject.position_m
    depth = ((2.0 - deproject.position_m[0]) / unit_depth[..., 0]).astype(np.float32)
    position, quat = pick_pose(deproject, depth, 30, 40)
    assert np.allclose(position, deproject.xyz(depth)[30, 40], atol=1e-5) and abs(position[0] - 2.0) < 1e-5
    assert np.allclose(approach_axis(quat), (1.0, 0.0, 0.0), atol=1e-3) and abs(np.linalg.norm(quat) - 1.0) < 1e-9
    assert pick_pose(deproject, np.full((64, 64), np.nan, np.float32), 3, 3) is None
    edge, _ = pick_pose(deproject, depth, 0, 63)  # at the image's corner: one-sided neighbours
    assert np.allclose(edge, deproject.xyz(depth)[0, 63], atol=1e-5)
