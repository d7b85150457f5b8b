"""The workspace mask (learning/mask.py) on frames of known depth, the shared bounds test
(primitives.inside_workspace), and masked pixel choice (learning/policy.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pickcell_core.learning.mask import checkpoint_mask, deprojector_for, observation_mask, workspace_mask
from pickcell_core.learning.policy import QMapPolicy, choose_pixel, greedy_pixel, random_pixel
from pickcell_core.learning.qmap import QMapNet
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector, observation_intrinsics
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.primitives import in_workspace, inside_workspace

SIZE_PX = 64
WALL_PLANE_X_M = 1.8  # a plane through the wall's front faces
MARGIN_M = 0.01  # points this close to a bound are not checked on the synthetic frame


def test_mask_of_a_rendered_frame_is_the_executors_check_at_every_pixel():
    cell = PickingCell(SIZE_PX)
    try:
        frame = cell.reset(0, "side")
        parcels = np.isin(frame.segmentation, list(cell.world.parcels))
        floor_or_background = np.isin(frame.segmentation, [cell.world.floor_id, -1])
        mask = workspace_mask(frame.depth_m, cell.camera.deprojector)
    finally:
        cell.close()
    # The executor picks at xyz_m[row, col].astype(float) and the primitive refuses what in_workspace refuses.
    expected = np.array([[in_workspace(frame.xyz_m[r, c].astype(float)) for c in range(SIZE_PX)] for r in range(SIZE_PX)])
    assert mask.dtype == np.bool_ and mask.shape == (SIZE_PX, SIZE_PX)
    assert np.array_equal(mask, expected)
    assert np.array_equal(observation_mask(frame.depth_m), mask)  # the cached camera model, with the simulator closed
    low = frame.xyz_m[..., 2] < C.WORKSPACE_MIN_M[2]  # the bottom row's lowest 14 cm
    assert (parcels & ~low).sum() > 1000 and mask[parcels & ~low].all()
    assert (parcels & low).sum() > 0 and not mask[parcels & low].any()
    assert floor_or_background.sum() > 500 and not mask[floor_or_background].any()


def _wall_plane_depth_m(deprojector: Deprojector) -> np.ndarray:
    """Depth of every pixel whose ray meets the plane x = WALL_PLANE_X_M."""
    k = deprojector.intrinsics
    ray_x = np.array([[deprojector.pixel_xyz(r, c, 1.0)[0] for c in range(k.width_px)] for r in range(k.height_px)])
    return ((WALL_PLANE_X_M - C.CAMERA_POSITION_M[0]) / (ray_x - C.CAMERA_POSITION_M[0])).astype(np.float32)


def test_mask_of_a_synthetic_depth_keeps_the_plane_inside_the_workspace_and_drops_missing_readings():
    deprojector = deprojector_for(SIZE_PX)
    depth = _wall_plane_depth_m(deprojector)
    half = SIZE_PX // 2
    rows = np.arange(SIZE_PX)[:, None]
    missing = np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, 50.0], np.float32)  # no reading, at the camera, behind it, far
    depth[:, half:] = missing[rows % missing.size]
    mask = workspace_mask(depth, deprojector)
    points = np.array([[deprojector.pixel_xyz(r, c, float(depth[r, c])) for c in range(half)] for r in range(SIZE_PX)])
    lo, hi = np.array(C.WORKSPACE_MIN_M), np.array(C.WORKSPACE_MAX_M)
    well_inside = np.all((points >= lo + MARGIN_M) & (points <= hi - MARGIN_M), axis=-1)
    well_outside = np.any((points < lo - MARGIN_M) | (points > hi + MARGIN_M), axis=-1)
    assert well_inside.sum() > 500 and well_outside.sum() > 50  # the plane crosses the floor-level bound z = 0.14
    assert mask[:, :half][well_inside].all() and not mask[:, :half][well_outside].any()
    assert not mask[:, half:].any()


def test_mask_refuses_bad_input():
    deprojector = deprojector_for(SIZE_PX)
    depth = np.full((SIZE_PX, SIZE_PX), 2.0, np.float32)
    with pytest.raises(ValueError, match="float array of metres"):
        workspace_mask(depth.astype(np.uint16), deprojector)  # a real camera's millimetres, unconverted
    with pytest.raises(ValueError, match="float array of metres"):
        workspace_mask(depth.tolist(), deprojector)
    with pytest.raises(ValueError, match="the deprojector's camera gives"):
        workspace_mask(depth[:-1], deprojector)
    with pytest.raises(ValueError, match="the deprojector's camera gives"):
        workspace_mask(depth[..., None], deprojector)
    with pytest.raises(ValueError, match="the deprojector's camera gives"):
        workspace_mask(np.full((32, 32), 2.0, np.float32), deprojector)
    with pytest.raises(ValueError, match="Deprojector"):
        workspace_mask(depth, observation_intrinsics(SIZE_PX))
    with pytest.raises(ValueError, match="square"):
        observation_mask(np.full((64, 48), 2.0, np.float32))
    with pytest.raises(ValueError, match="obs_size_px"):
        deprojector_for(8)
    assert deprojector_for(SIZE_PX) is deprojector and deprojector_for(32) is not deprojector


def test_inside_workspace_is_in_workspace_point_by_point_bounds_included():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.0, 3.0, (5000, 3))
    points[rng.random((5000, 3)) < 0.03] = np.nan
    points[rng.random((5000, 3)) < 0.03] = np.inf
    corners = np.array([C.WORKSPACE_MIN_M, C.WORKSPACE_MAX_M, np.nextafter(C.WORKSPACE_MAX_M, 3.0), np.nextafter(C.WORKSPACE_MIN_M, -3.0)])
    points = np.concatenate([corners, points])
    inside = inside_workspace(points)
    assert inside.shape == (len(points),) and inside[:2].all() and not inside[2:4].any()
    assert 100 < inside.sum() < len(points) - 100
    assert inside.tolist() == [in_workspace(p) for p in points]
    assert np.array_equal(inside_workspace(points[4:].reshape(50, 100, 3)), inside[4:].reshape(50, 100))


def test_a_policy_masks_as_its_checkpoint_learned_unless_told_otherwise():
    """The policy node's ``mask`` parameter: empty takes the checkpoint's meta (none if it has
    none, or with no checkpoint, as a cell awaiting weights); a value given wins."""
    learned = {"algorithm": "dql", "mask": "workspace"}
    assert checkpoint_mask("", learned) == "workspace"
    assert checkpoint_mask("", {"algorithm": "dql"}) == "none"  # trained before masks existed
    assert checkpoint_mask("", None) == "none"
    assert checkpoint_mask("none", learned) == "none"
    assert checkpoint_mask("workspace", None) == "workspace"
    with pytest.raises(ValueError, match=r"got 'walls' \(the checkpoint's\)"):
        checkpoint_mask("", {"mask": "walls"})
    with pytest.raises(ValueError, match="got None"):
        checkpoint_mask("", {"mask": None})
    with pytest.raises(ValueError, match="mask must be one of"):
        checkpoint_mask("walls", learned)


def _mask_with(shape: tuple[int, int], pixels: list[tuple[int, int]]) -> np.ndarray:
    mask = np.zeros(shape, bool)
    for pixel in pixels:
        mask[pixel] = True
    return mask


def test_greedy_ignores_a_larger_value_outside_the_mask():
    q = np.zeros((4, 5))
    q[0, 0], q[2, 3], q[3, 4] = 9.0, 2.0, 1.0
    mask = _mask_with(q.shape, [(2, 3), (3, 4), (1, 1)])
    assert greedy_pixel(q) == (0, 0)
    assert greedy_pixel(q, mask) == (2, 3)
    assert choose_pixel(q, 0.0, 0.0, None, mask) == (2, 3)
    q[1, 1] = -np.inf  # a masked-in pixel below every other value is still a candidate, never a winner here
    assert greedy_pixel(q, mask) == (2, 3)


def test_random_pixels_are_uniform_over_the_mask_only():
    q = np.arange(48.0).reshape(6, 8)
    inside = [(0, 0), (1, 5), (3, 2), (5, 7)]
    mask = _mask_with(q.shape, inside)
    rng = np.random.default_rng(2)
    draws = [choose_pixel(q, 1.0, 0.0, rng, mask) for _ in range(8000)]
    assert set(draws) <= set(inside)
    counts = np.array([draws.count(p) for p in inside]) / len(draws)
    assert np.allclose(counts, 0.25, atol=0.03)  # 6 standard errors
    direct = [random_pixel(q.shape, rng, mask) for _ in range(2000)]
    assert set(direct) == set(inside)
    unmasked = {choose_pixel(q, 1.0, 0.0, rng) for _ in range(2000)}
    assert len(unmasked - set(inside)) > 30  # without the mask the draws leave it


def test_boltzmann_never_picks_outside_the_mask_and_follows_the_softmax_inside_it():
    q = np.full((3, 4), 10.0)  # outside the mask: e^10 times the weight of any pixel inside
    inside = [(0, 1), (1, 2), (2, 3)]
    q[0, 1], q[1, 2], q[2, 3] = np.log([1.0, 2.0, 4.0])
    mask = _mask_with(q.shape, inside)
    rng = np.random.default_rng(3)
    draws = [choose_pixel(q, 0.0, 1.0, rng, mask) for _ in range(10_000)]
    assert set(draws) <= set(inside)
    counts = np.array([draws.count(p) for p in inside]) / len(draws)
    assert np.allclose(counts, np.array([1.0, 2.0, 4.0]) / 7.0, atol=0.03)  # 6 standard errors
    assert not {choose_pixel(q, 0.0, 1.0, rng) for _ in range(200)} & set(inside)  # unmasked: always outside


def test_a_mask_true_everywhere_chooses_as_no_mask_and_an_empty_mask_is_ignored():
    q = np.random.default_rng(4).normal(size=(8, 8))
    everywhere, empty = np.ones(q.shape, bool), np.zeros(q.shape, bool)

    def draws(mask: np.ndarray | None, epsilon: float, temperature: float) -> list[tuple[int, int]]:
        rng = np.random.default_rng(5)
        return [choose_pixel(q, epsilon, temperature, rng, mask) for _ in range(300)]

    for epsilon, temperature in ((0.0, 0.5), (0.0, 0.0), (0.3, 0.5), (1.0, 0.0)):
        assert draws(empty, epsilon, temperature) == draws(None, epsilon, temperature)  # a camera that sees nothing valid
    for epsilon, temperature in ((0.0, 0.5), (0.0, 0.0)):
        assert draws(everywhere, epsilon, temperature) == draws(None, epsilon, temperature)
    assert len(set(draws(empty, 1.0, 0.0))) > 50
    assert greedy_pixel(q, empty) == greedy_pixel(q)


def test_choice_refuses_a_mask_of_the_wrong_shape_or_dtype():
    q = np.zeros((4, 4))
    rng = np.random.default_rng(0)
    for bad in (np.ones((4, 5), bool), np.ones((4, 4), np.uint8), np.ones((16,), bool), [[True] * 4] * 4):
        with pytest.raises(ValueError, match="mask must be a bool array"):
            choose_pixel(q, 0.0, 0.0, rng, bad)
        with pytest.raises(ValueError, match="mask must be a bool array"):
            random_pixel(q.shape, rng, bad)


def test_policy_act_picks_only_the_masked_in_pixel():
    torch.manual_seed(0)
    policy = QMapPolicy(QMapNet(width=0.125), torch.device("cpu"))
    obs = np.random.default_rng(6).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    q = policy.q_values(obs)
    best = greedy_pixel(q)
    target = (int(np.argmin(q)) // 16, int(np.argmin(q)) % 16)  # the worst pixel, the only one allowed
    mask = _mask_with((16, 16), [target])
    rng = np.random.default_rng(7)
    assert policy.act(obs) == best != target
    assert policy.act(obs, mask=mask) == target
    assert {policy.act(obs, 1.0, rng, mask=mask) for _ in range(20)} == {target}
    assert {policy.act(obs, 0.0, rng, 1.0, mask=mask) for _ in range(20)} == {target}
    assert policy.act(obs, mask=np.zeros((16, 16), bool)) == best  # nothing valid: unmasked, no crash
    with pytest.raises(ValueError, match="mask must be a bool array"):
        policy.act(obs, 1.0, rng, mask=np.ones((8, 8), bool))


@pytest.mark.parametrize("algorithm", ["dql", "bco"])
def test_an_exploring_learner_with_the_workspace_mask_never_picks_outside_the_workspace(algorithm):
    """Uniformly random exploring picks on a real cell: with the mask none is refused as
    out_of_workspace, without it some are."""
    from pickcell_core.learning.bco import BCO, BCOConfig
    from pickcell_core.learning.dql import DQL, DQLConfig
    from pickcell_core.learning.mask import mask_of

    cell = PickingCell(64)
    try:
        outcomes = {}
        for kind in ("workspace", "none"):
            cfg = DQLConfig(width=0.25, seed_steps=100) if algorithm == "dql" else BCOConfig(width=0.25, seed_steps=100)
            learner = DQL(cfg, torch.device("cpu")) if algorithm == "dql" else BCO(cfg, torch.device("cpu"))
            cell.reset(0, "side")
            for _ in range(12):
                cell.pick(learner.act(cell.frame.rgb, mask=mask_of(kind, cell.frame.depth_m)))
            outcomes[kind] = [a.result.outcome.value for a in cell.episode.attempts]
    finally:
        cell.close()
    assert "out_of_workspace" not in outcomes["workspace"], outcomes
    assert "out_of_workspace" in outcomes["none"], outcomes  # (37 % of this frame is outside: 0.63^12 = 0.4 % to see none)
