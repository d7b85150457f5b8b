"""Camera: intrinsics of the crop, deprojection, and the two render paths agreeing."""

from __future__ import annotations

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import FULL_INTRINSICS, Camera, Deprojector, observation_intrinsics


def test_observation_intrinsics_map_crop_corners_onto_image_corners():
    k = observation_intrinsics(160)
    # the full frame's pixel edges at the crop window land on the observation's edges
    assert np.isclose((C.CROP_COLS_PX[0] - 0.5 - C.CX_PX) * k.fx_px / C.FX_PX + k.cx_px, -0.5)
    assert np.isclose((C.CROP_ROWS_PX[1] - 0.5 - C.CY_PX) * k.fy_px / C.FY_PX + k.cy_px, 159.5)


def test_deprojection_round_trip_is_exact_in_math():
    d = Deprojector(FULL_INTRINSICS)
    points = np.array([[1.77, 0.58, 1.625], [1.9, -0.67, 0.125], [1.0, 0.0, 1.0]])
    rows, cols = d.project(points).T
    depth = (points - d.position_m) @ d.rotation[:, 2]
    rays = np.stack([(cols - FULL_INTRINSICS.cx_px) / C.FX_PX, (rows - FULL_INTRINSICS.cy_px) / C.FY_PX, np.ones(3)], axis=1)
    back = (rays * depth[:, None]) @ d.rotation.T + d.position_m
    assert np.abs(back - points).max() < 1e-9


def test_known_point_rendered_then_deprojected_within_5mm(lone_parcel_cell):
    cell, body = lone_parcel_cell
    camera = Camera(cell.world.client_id, obs_size_px=480)
    frame = camera.capture()
    centre, _ = cell.world.parcel_pose(body)
    for dy, dz in [(0.0, 0.0), (0.06, 0.05), (-0.07, -0.06)]:
        point = centre + np.array([-C.PARCEL_EDGE_M / 2, dy, dz])  # on the front face
        row, col = np.rint(camera.deprojector.project(point)).astype(int)
        assert frame.segmentation[row, col] == body
        assert np.linalg.norm(frame.xyz_m[row, col] - point) < 0.005


def test_deprojection_is_vectorised_and_matches_single_pixels(cell):
    frame = cell.frame
    d = cell.camera.deprojector
    for row, col in [(10, 10), (80, 80), (150, 40)]:
        assert np.allclose(frame.xyz_m[row, col], d.pixel_xyz(row, col, float(frame.depth_m[row, col])), atol=1e-4)


def test_fast_and_full_render_paths_agree(cell):
    fast = Camera(cell.world.client_id, 160, "fast").capture()
    full = Camera(cell.world.client_id, 160, "full").capture()
    agree = fast.segmentation == full.segmentation
    assert agree.mean() >= 0.95
    depth_err = np.abs(fast.depth_m[agree] - full.depth_m[agree])
    # within 1 cm but on faces seen edge-on, where depth changes ~6 cm a pixel
    assert (depth_err < 0.01).mean() >= 0.995 and depth_err.max() < 0.03
    assert fast.rgb.shape == full.rgb.shape == (160, 160, 3) and fast.rgb.dtype == np.uint8


def test_frame_outputs_have_documented_types(cell):
    f = cell.frame
    assert f.rgb.dtype == np.uint8 and f.rgb.shape == (160, 160, 3)
    assert f.depth_m.dtype == np.float32 and f.depth_m.shape == (160, 160)
    assert f.xyz_m.dtype == np.float32 and f.xyz_m.shape == (160, 160, 3)
    assert f.segmentation.dtype == np.int32
    wall = np.isin(f.segmentation, cell.world.parcels)
    assert wall.mean() > 0.5  # the crop frames the wall
    assert C.DEPTH_NEAR_M < f.depth_m[wall].min() and f.depth_m[wall].max() < C.DEPTH_FAR_M


def test_observation_size_is_a_parameter(cell):
    frame = Camera(cell.world.client_id, 64).capture()
    assert frame.rgb.shape == (64, 64, 3)
