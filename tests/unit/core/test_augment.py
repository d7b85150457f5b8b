"""learning.augment: the pixel moves with the image."""

from __future__ import annotations

import numpy as np

from pickcell_core.learning.augment import augment


def test_augmentation_moves_the_pixel_with_the_image():
    rng = np.random.default_rng(3)
    for _ in range(20):
        image = np.zeros((64, 64, 3), np.uint8)
        image[30:35, 20:25] = 255  # a 5 x 5 marker; the pick is its centre pixel
        moved, (r, c), _ = augment(image, (32, 22), rng)
        rows, cols = np.nonzero(moved[..., 0] > 127)
        assert abs(rows.mean() - r) <= 1.0 and abs(cols.mean() - c) <= 1.0
