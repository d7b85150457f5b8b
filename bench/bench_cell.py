"""Benchmark of the simulated cell on one CPU core; prints one JSON object.

Measures, in one run: wall seconds per 42-attempt scripted-expert episode (fast render
path), simulation steps per pick, render ms per frame on both paths, deprojection ms
per frame, and next to them the paper simulator's way of turning a frame into points
(a per-pixel Python loop over the full 720x1280 frame) as the baseline.

    .venv/bin/python bench/bench_cell.py [--episodes 5] [--mode side]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import statistics
import time

import numpy as np

from pickcell_core.episode import run_episode
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import FULL_INTRINSICS, Camera, Deprojector, camera_pose
from pickcell_core.sim.cell import PickingCell

TARGET_EPISODE_S = 5.0


def median_ms(fn, repeats: int) -> float:
    """Median wall milliseconds of ``fn()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return round(statistics.median(times), 3)


def per_pixel_deprojection(depth_m: np.ndarray) -> np.ndarray:
    """The paper simulator's baseline: one Python iteration per pixel of the full frame."""
    position, rot = camera_pose()
    out = np.empty((*depth_m.shape, 3))
    for v in range(depth_m.shape[0]):
        for u in range(depth_m.shape[1]):
            d = depth_m[v, u]
            cam = np.array([(u - C.CX_PX) / C.FX_PX * d, (v - C.CY_PX) / C.FY_PX * d, d])
            out[v, u] = rot @ cam + position
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--mode", default="side", choices=C.MODES)
    parser.add_argument("--baseline-rows", type=int, default=720, help="rows of the full frame the per-pixel baseline loops over")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core

    cell = PickingCell(render_path="fast")
    episodes = [run_episode(cell, "expert", seed, args.mode) for seed in range(args.episodes)]
    walls = [e["wall_s"] for e in episodes]
    steps_per_pick = [e["sim_steps"] / e["attempts"] for e in episodes]

    cell.reset(0, args.mode)  # render and deproject the full wall
    full_cam = Camera(cell.world.client_id, C.DEFAULT_OBS_SIZE_PX, "full")
    depth_full = full_cam._render(C.FULL_WIDTH_PX, C.FULL_HEIGHT_PX, full_cam.gl_projection_full)[1]
    obs_depth = cell.camera.capture().depth_m
    full_deprojector = Deprojector(FULL_INTRINSICS)
    rows = args.baseline_rows
    start = time.perf_counter()
    per_pixel_deprojection(depth_full[:rows])
    baseline_ms = (time.perf_counter() - start) * 1e3 * C.FULL_HEIGHT_PX / rows
    result = {
        "bench": "cell",
        "cores": 1,
        "mode": args.mode,
        "episodes": args.episodes,
        "episode_wall_s_median": round(statistics.median(walls), 3),
        "episode_wall_s": walls,
        "picked": [e["picked"] for e in episodes],
        "sim_steps_per_pick": round(statistics.mean(steps_per_pick), 1),
        "render_ms_per_frame": {
            "fast_160": median_ms(cell.camera.capture, 50),
            "full_720x1280_to_160": median_ms(full_cam.capture, 10),
        },
        "deprojection_ms_per_frame": {
            "vectorised_160x160": median_ms(lambda: cell.camera.deprojector.xyz(obs_depth), 200),
            "vectorised_720x1280": median_ms(lambda: full_deprojector.xyz(depth_full), 20),
            "baseline_per_pixel_python_720x1280": round(baseline_ms, 1),
        },
        "target_episode_wall_s": TARGET_EPISODE_S,
        "target_met": statistics.median(walls) <= TARGET_EPISODE_S,
    }
    result["baseline_ms_per_step_full_render_plus_per_pixel"] = round(
        result["render_ms_per_frame"]["full_720x1280_to_160"] + baseline_ms, 1
    )
    cell.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
