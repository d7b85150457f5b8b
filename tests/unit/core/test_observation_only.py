"""The observation learners (bco, ursfo) read only the colour frames of the expert bags: a
bag whose pick results and episode events cannot even be deserialised, and the same bag
with every topic but the camera's removed, give the same run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pickcell_core.data.bags import BagWriter, pickcell_typestore
from pickcell_core.data.demos import demonstrations, expert_observations
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.train import make_rl_learner

ROOT = Path(__file__).resolve().parents[3]
SIZE_PX = 32
IMAGE = "sensor_msgs/msg/Image"
NOT_CDR = b"\x07"  # no message deserialises from one byte


def _bags(folder: Path, camera_only: bool) -> Path:
    """Two episode bags of four colour frames each; unless ``camera_only``, their pick
    results and episode events are bytes no reader can deserialise."""
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    types, rng = store.types, np.random.default_rng(0)
    for episode in range(2):
        writer = BagWriter(folder / f"episode_{episode + 1:04d}_seed_{episode}", store)
        for t in range(4):
            stamp = types["builtin_interfaces/msg/Time"](sec=episode * 100 + t, nanosec=0)
            header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="cell_0/camera")
            data = rng.integers(0, 256, SIZE_PX * SIZE_PX * 3).astype(np.uint8)
            image = types[IMAGE](header=header, height=SIZE_PX, width=SIZE_PX, encoding="rgb8", is_bigendian=0, step=SIZE_PX * 3, data=data)
            time_ns = (episode * 100 + t) * 10**9
            writer.write("/cell_0/camera/color/image_raw", IMAGE, time_ns, store.serialize_cdr(image, IMAGE))
            if not camera_only:
                writer.write("/cell_0/pick_result", "pickcell_interfaces/msg/PickResult", time_ns + 1, NOT_CDR)
                writer.write("/cell_0/episode", "pickcell_interfaces/msg/EpisodeEvent", time_ns + 2, NOT_CDR)
        writer.close(True)
    return folder


def _replay() -> ReplayBuffer:
    replay, rng = ReplayBuffer(50, (SIZE_PX, SIZE_PX, 3), seed=0), np.random.default_rng(1)
    replay.start_episode(rng.integers(0, 256, (SIZE_PX, SIZE_PX, 3)).astype(np.uint8))
    for t in range(20):
        replay.add((t % SIZE_PX, 3), 1.0, rng.integers(0, 256, (SIZE_PX, SIZE_PX, 3)).astype(np.uint8), False)
    return replay


@pytest.mark.parametrize("algorithm", ["bco", "ursfo"])
def test_the_run_is_the_same_from_camera_only_bags_and_never_opens_the_pick_topics(tmp_path, algorithm):
    full, camera = _bags(tmp_path / "full", False), _bags(tmp_path / "camera", True)
    with pytest.raises(ValueError, match="cannot be read"):  # what reads the pick results fails on these bags
        demonstrations(full)
    for a, b in zip(expert_observations(full), expert_observations(camera), strict=True):
        np.testing.assert_array_equal(a, b)
    options = {"width": 0.25, "batch_size": 4, "seed_steps": 0, "seed": 3}
    runs = []
    for folder in (full, camera):
        learner = make_rl_learner(algorithm, options, SIZE_PX, torch.device("cpu"), folder)
        replay = _replay()
        metrics = [learner.learn(replay) for _ in range(2)]
        runs.append((metrics, learner.state()[0]))
    assert runs[0][0] == runs[1][0]
    for name, tensor in runs[0][1].items():
        assert torch.equal(tensor, runs[1][1][name]), name
