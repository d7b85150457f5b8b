"""The parcel wall: 7 rows x 6 columns of 0.25 m cubes, face to face, seeded per episode."""

from __future__ import annotations

import numpy as np

from pickcell_core.sim import constants as C
from pickcell_core.sim.world import World

SETTLE_MAX_STEPS = 480


def wall_layout(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Centres (42, 3) and RGBA colours (42, 4) of a randomised wall, row 0 on the floor."""
    half = C.PARCEL_EDGE_M / 2
    offset = rng.uniform(-C.WALL_OFFSET_MAX_M, C.WALL_OFFSET_MAX_M, size=2)
    rows, cols = np.divmod(np.arange(C.N_PARCELS), C.WALL_COLS)
    centres = np.stack(
        [
            C.WALL_FRONT_X_M + half + offset[0] + rng.uniform(-C.PARCEL_DEPTH_JITTER_M, C.PARCEL_DEPTH_JITTER_M, C.N_PARCELS),
            C.WALL_FIRST_COL_Y_M - C.PARCEL_EDGE_M * cols + offset[1],
            half + C.PARCEL_EDGE_M * rows,
        ],
        axis=1,
    )
    shade = rng.uniform(*C.PARCEL_SHADE_RANGE, size=(C.N_PARCELS, 1))
    rgb = np.clip(shade * np.array(C.PARCEL_BASE_RGB) / 255.0, 0.0, 1.0)
    return centres, np.hstack([rgb, np.ones((C.N_PARCELS, 1))])


def spawn_wall(world: World, rng: np.random.Generator) -> list[int]:
    """Replace the world's parcels by a fresh wall, let it settle, return the body ids."""
    world.clear_parcels()
    centres, colours = wall_layout(rng)
    bodies = [world.add_parcel(c, tuple(rgba)) for c, rgba in zip(centres, colours, strict=True)]
    world.settle(SETTLE_MAX_STEPS)
    return bodies
