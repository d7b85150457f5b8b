"""learning.bc: BC learns to point at a marked pixel. Small networks and images: seconds."""

from __future__ import annotations

import numpy as np
import torch

from pickcell_core.learning.bc import BC, BCConfig

CPU = torch.device("cpu")


def test_bc_learns_to_point_at_a_marked_pixel():
    rng = np.random.default_rng(0)
    obs = np.zeros((8, 32, 32, 3), np.uint8)
    pixels = rng.integers(4, 28, (8, 2))
    for img, (r, c) in zip(obs, pixels, strict=True):
        img[r - 1 : r + 2, c - 1 : c + 2] = (255, 40, 40)
    learner = BC(BCConfig(width=0.25, lr=1e-3, batch_size=8), CPU)
    first = learner.update(obs, pixels)
    assert first["loss"] > 6.0  # ln(1024) = 6.9: no idea yet
    # Measured: 80-90 updates to loss < 1 with every pixel right (AVX-512 and AVX2, 1 and 2
    # threads), up to 150 on another CPU; the budget is 3x that, and the first such update ends it.
    for _ in range(450):
        last = learner.update(obs, pixels)
        if last["loss"] < 1.0 and last["pixel_accuracy"] == 1.0:
            break
    assert last["loss"] < 1.0 and last["pixel_accuracy"] == 1.0
