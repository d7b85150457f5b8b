"""The cell's RGB-D camera: intrinsics, two render paths, vectorised deprojection.

Pixel convention is OpenCV's: pixel (row, col) has its centre at (v, u) = (row, col),
the optical frame has x right, y down, z forward (REP 103 ``*_optical_frame``).

Two render paths give the same observation:

- ``full``: the paper's way. Render the whole 720x1280 frame, crop rows 75:599 and
  cols 350:845, resize to the observation size (bilinear for colour, nearest for
  labels, label-aware bilinear in inverse depth for depth).
- ``fast``: render only the crop window, directly at the observation size, through an
  off-centre projection whose intrinsics are those of the cropped-and-resized image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as pb

from pickcell_core.sim import constants as C

RENDER_PATHS = ("fast", "full")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``height_px`` x ``width_px`` pixels."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    height_px: int
    width_px: int

    def crop_resize(self, rows_px: tuple[int, int], cols_px: tuple[int, int], size_px: int) -> Intrinsics:
        """Intrinsics of the window ``rows x cols`` of this image resized to ``size x size``."""
        sx = size_px / (cols_px[1] - cols_px[0])
        sy = size_px / (rows_px[1] - rows_px[0])
        # Pixel centres sit at integer coordinates; the resize maps edges onto edges.
        return Intrinsics(
            fx_px=self.fx_px * sx,
            fy_px=self.fy_px * sy,
            cx_px=(self.cx_px + 0.5 - cols_px[0]) * sx - 0.5,
            cy_px=(self.cy_px + 0.5 - rows_px[0]) * sy - 0.5,
            height_px=size_px,
            width_px=size_px,
        )

    def gl_projection(self, near_m: float, far_m: float) -> list[float]:
        """OpenGL projection matrix (column-major, as PyBullet takes it) for these intrinsics."""
        w, h = self.width_px, self.height_px
        # PyBullet's TinyRenderer samples output pixel (row, col) at GL window coordinates
        # x = col, y (from the top) = row + 1 (measured: a 3x render matches at (3r+2, 3c)).
        # Placing the principal point there makes each sample fall on the pixel's centre
        # in the OpenCV convention the intrinsics use.
        cx, cy = self.cx_px, self.cy_px + 1.0
        proj = np.array(
            [
                [2 * self.fx_px / w, 0.0, 1.0 - 2 * cx / w, 0.0],
                [0.0, 2 * self.fy_px / h, 2 * cy / h - 1.0, 0.0],
                [0.0, 0.0, -(far_m + near_m) / (far_m - near_m), -2 * far_m * near_m / (far_m - near_m)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return proj.T.reshape(-1).tolist()


FULL_INTRINSICS = Intrinsics(C.FX_PX, C.FY_PX, C.CX_PX, C.CY_PX, C.FULL_HEIGHT_PX, C.FULL_WIDTH_PX)


def observation_intrinsics(obs_size_px: int) -> Intrinsics:
    """Intrinsics of the observation: the paper's crop of the full frame, resized."""
    return FULL_INTRINSICS.crop_resize(C.CROP_ROWS_PX, C.CROP_COLS_PX, obs_size_px)


def camera_pose() -> tuple[np.ndarray, np.ndarray]:
    """(position_m, R) of the optical frame in the robot frame; R maps optical to world."""
    quat = pb.getQuaternionFromEuler(C.CAMERA_EULER)
    rot = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
    return np.array(C.CAMERA_POSITION_M), rot


@dataclass
class Frame:
    """One capture: colour, metric depth, robot-frame points and labels, all H x W."""

    rgb: np.ndarray  # uint8 (H, W, 3)
    depth_m: np.ndarray  # float32 (H, W), distance along the optical axis
    xyz_m: np.ndarray  # float32 (H, W, 3), robot frame
    segmentation: np.ndarray  # int32 (H, W), PyBullet body id, -1 for background


class Deprojector:
    """Turns a depth image into robot-frame points with one matrix product (no pixel loop).
    The camera's pose in the robot frame (position_m, R mapping optical to robot) is the
    simulator's unless given (e.g. read from tf_static)."""

    def __init__(self, intrinsics: Intrinsics, pose: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.intrinsics = intrinsics
        self.position_m, self.rotation = camera_pose() if pose is None else (np.asarray(pose[0], float), np.asarray(pose[1], float))
        rows, cols = np.mgrid[0 : intrinsics.height_px, 0 : intrinsics.width_px]
        rays = np.stack(
            [(cols - intrinsics.cx_px) / intrinsics.fx_px, (rows - intrinsics.cy_px) / intrinsics.fy_px, np.ones_like(rows, float)],
            axis=-1,
        )
        # World-frame ray per pixel, scaled so that depth (optical z) multiplies it.
        self._rays_world = (rays @ self.rotation.T).astype(np.float32)

    def xyz(self, depth_m: np.ndarray) -> np.ndarray:
        """Robot-frame xyz (H, W, 3) of every pixel of ``depth_m``."""
        return self._rays_world * depth_m[..., None] + self.position_m.astype(np.float32)

    def pixel_xyz(self, row: int, col: int, depth_m: float) -> np.ndarray:
        """Robot-frame xyz of one pixel at the given depth."""
        return self._rays_world[row, col].astype(float) * depth_m + self.position_m

    def project(self, xyz_m: np.ndarray) -> np.ndarray:
        """Continuous (row, col) of robot-frame points (..., 3); the inverse of deprojection."""
        cam = (np.asarray(xyz_m, float) - self.position_m) @ self.rotation
        k = self.intrinsics
        col = k.fx_px * cam[..., 0] / cam[..., 2] + k.cx_px
        row = k.fy_px * cam[..., 1] / cam[..., 2] + k.cy_px
        return np.stack([row, col], axis=-1)


def view_matrix() -> list[float]:
    """OpenGL view matrix (column-major) of the camera: GL looks down -z with +y up."""
    position, rot = camera_pose()
    gl_from_optical = np.diag([1.0, -1.0, -1.0])
    world_to_gl = gl_from_optical @ rot.T
    view = np.eye(4)
    view[:3, :3] = world_to_gl
    view[:3, 3] = -world_to_gl @ position
    return view.T.reshape(-1).tolist()


def zbuffer_to_depth_m(zbuffer: np.ndarray) -> np.ndarray:
    """Metric depth along the optical axis from OpenGL's nonlinear depth buffer."""
    near, far = C.DEPTH_NEAR_M, C.DEPTH_FAR_M
    return (far * near / (far - (far - near) * zbuffer)).astype(np.float32)


def resample_depth(depth_m: np.ndarray, labels: np.ndarray, rows: np.ndarray, cols: np.ndarray, src_labels: np.ndarray) -> np.ndarray:
    """Depth at fractional source pixels (rows x cols grid), interpolated bilinearly in
    inverse depth (exact on planes) over the neighbours that carry the same label as
    the sample, so that no depth is blended across an object's outline."""
    r0 = np.clip(np.floor(rows).astype(int), 0, depth_m.shape[0] - 2)
    c0 = np.clip(np.floor(cols).astype(int), 0, depth_m.shape[1] - 2)
    fr, fc = (rows - r0)[:, None], (cols - c0)[None, :]
    inv = 1.0 / depth_m
    num = np.zeros(labels.shape)
    den = np.zeros(labels.shape)
    for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):
        rr, cc = np.ix_(r0 + dr, c0 + dc)
        w = (fr if dr else 1.0 - fr) * (fc if dc else 1.0 - fc) * (src_labels[rr, cc] == labels)
        num += w * inv[rr, cc]
        den += w
    return (den / np.maximum(num, 1e-12)).astype(np.float32)


class Camera:
    """Renders the world of one PyBullet client into observation-sized frames."""

    def __init__(self, client_id: int, obs_size_px: int = C.DEFAULT_OBS_SIZE_PX, render_path: str = "fast") -> None:
        if not isinstance(obs_size_px, int) or isinstance(obs_size_px, bool) or not C.MIN_OBS_SIZE_PX <= obs_size_px <= C.MAX_OBS_SIZE_PX:
            raise ValueError(f"obs_size_px must be an integer in [{C.MIN_OBS_SIZE_PX}, {C.MAX_OBS_SIZE_PX}], got {obs_size_px!r}")
        if render_path not in RENDER_PATHS:
            raise ValueError(f"render_path must be one of {RENDER_PATHS}, got {render_path!r}")
        self.client_id = client_id
        self.obs_size_px = obs_size_px
        self.render_path = render_path
        self.intrinsics = observation_intrinsics(obs_size_px)
        self.deprojector = Deprojector(self.intrinsics)
        self._view = view_matrix()
        self._proj_obs = self.intrinsics.gl_projection(C.DEPTH_NEAR_M, C.DEPTH_FAR_M)
        self._proj_full = FULL_INTRINSICS.gl_projection(C.DEPTH_NEAR_M, C.DEPTH_FAR_M)

    @property
    def gl_projection_full(self) -> list[float]:
        """GL projection of the full 720x1280 frame."""
        return self._proj_full

    def _render(self, width_px: int, height_px: int, projection: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        _, _, rgba, zbuf, seg = pb.getCameraImage(
            width_px,
            height_px,
            viewMatrix=self._view,
            projectionMatrix=projection,
            lightDirection=[1.0, 1.0, 3.0],
            shadow=0,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client_id,
        )
        rgba = np.asarray(rgba, np.uint8).reshape(height_px, width_px, 4)
        zbuf = np.asarray(zbuf, np.float32).reshape(height_px, width_px)
        seg = np.asarray(seg, np.int32).reshape(height_px, width_px)
        return rgba[..., :3].copy(), zbuffer_to_depth_m(zbuf), seg

    def capture(self) -> Frame:
        """Render one observation-sized frame on this camera's path."""
        n = self.obs_size_px
        if self.render_path == "fast":
            rgb, depth, seg = self._render(n, n, self._proj_obs)
        else:
            rgb, depth_full, seg_full = self._render(C.FULL_WIDTH_PX, C.FULL_HEIGHT_PX, self._proj_full)
            (r0, r1), (c0, c1) = C.CROP_ROWS_PX, C.CROP_COLS_PX
            rgb = cv2.resize(rgb[r0:r1, c0:c1], (n, n), interpolation=cv2.INTER_LINEAR)
            # Source coordinates of the observation's pixel centres (edges map onto edges).
            rows = r0 + (np.arange(n) + 0.5) * (r1 - r0) / n - 0.5
            cols = c0 + (np.arange(n) + 0.5) * (c1 - c0) / n - 0.5
            seg = seg_full[np.ix_(np.rint(rows).astype(int), np.rint(cols).astype(int))]
            depth = resample_depth(depth_full, seg, rows, cols, seg_full)
        return Frame(rgb=rgb, depth_m=depth, xyz_m=self.deprojector.xyz(depth), segmentation=seg)
