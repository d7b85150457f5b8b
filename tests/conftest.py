"""Shared fixtures: real PyBullet worlds (no mocks)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

if "PYTEST_XDIST_WORKER" in os.environ:  # two workers on two cores: one OpenMP thread each (and in their nodes)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

from pickcell_core.data.bags import BagWriter, pickcell_typestore
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell

ROOT = Path(__file__).resolve().parents[1]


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


def _pick_bag(path: Path, pixel: tuple[int, int], killed: bool = False) -> Path:
    """An episode bag of one 8 x 8 px colour frame and one pick at ``pixel`` (its writer killed, if asked)."""
    image_type, result_type = "sensor_msgs/msg/Image", "pickcell_interfaces/msg/PickResult"
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="cell_0/camera")
    image = types[image_type](header=header, height=8, width=8, encoding="rgb8", is_bigendian=0, step=24, data=np.zeros(192, np.uint8))
    point = types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0)
    fields = {"episode": 1, "step": 0, "seed": 1, "frame_stamp": stamp, "point": point, "outcome": 0, "pick_type": 0}
    fields |= {"accuracy_error_m": 0.0, "parcel_id": 0, "picked": 1, "parcels_left": 41, "task_reward": 1.0, "sim_steps": 1, "done": False}
    writer = BagWriter(path, store)
    writer.write("/cell_0/camera/color/image_raw", image_type, 1_000_000_000, store.serialize_cdr(image, image_type))
    result = types[result_type](header=header, row=pixel[0], col=pixel[1], **fields)
    writer.write("/cell_0/pick_result", result_type, 1_000_000_001, store.serialize_cdr(result, result_type))
    bag = writer.close(True)
    if killed:
        (bag / "metadata.yaml").unlink()
    return bag


@pytest.fixture
def pick_bag():
    """Writes an episode bag of one 8 x 8 px colour frame and one pick at a pixel: (path, pixel, killed=False) -> the bag."""
    return _pick_bag


def _digest(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (relative path) and the SHA-256 of its bytes."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def digest():
    """folder -> {relative path: SHA-256} of every file under it: what must not change."""
    return _digest


@pytest.fixture
def not_a_bag(tmp_path) -> Path:
    """tmp_path/hostile: random bytes named data.mcap beside keep_me.txt and notes.md."""
    hostile = tmp_path / "hostile"
    hostile.mkdir()
    (hostile / "data.mcap").write_bytes(os.urandom(4096))
    (hostile / "keep_me.txt").write_text("keep me")
    (hostile / "notes.md").write_text("# notes")
    return hostile
