"""Shared fixtures: real PyBullet worlds (no mocks)."""

from __future__ import annotations

import numpy as np
import pytest

from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell


@pytest.fixture
def cell():
    """A fresh cell with the seed-0 wall in side mode."""
    c = PickingCell()
    c.reset(0, "side")
    yield c
    c.close()


@pytest.fixture
def lone_parcel_cell():
    """A cell whose only parcel stands on the floor where the wall's column 2 would be."""
    c = PickingCell()
    c.reset(0, "side")
    c.world.clear_parcels()
    half = C.PARCEL_EDGE_M / 2
    body = c.world.add_parcel(np.array([C.WALL_FRONT_X_M + half, 0.08, half]), (0.6, 0.45, 0.37, 1.0))
    c.world.settle(480)
    c.frame = c.camera.capture()
    yield c, body
    c.close()
