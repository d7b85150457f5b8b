"""Transporter-style augmentation: one random rigid transform of an image and its pixel.

A rotation about the image centre and a shift, applied to the image (bilinear, edges
replicated) and to the pick pixel together, so the pair stays consistent. A transform
that would move the pixel out of the image is drawn again (the identity after a few tries).
"""

from __future__ import annotations

import cv2
import numpy as np

MAX_ROTATION_RAD = np.deg2rad(15.0)
MAX_SHIFT_FRACTION = 0.1  # of the image side
TRIES = 10


def random_transform(size_px: int, rng: np.random.Generator) -> np.ndarray:
    """A 2x3 affine matrix (x = col, y = row): rotation about the centre, then a shift."""
    angle = rng.uniform(-MAX_ROTATION_RAD, MAX_ROTATION_RAD)
    shift = rng.uniform(-MAX_SHIFT_FRACTION, MAX_SHIFT_FRACTION, 2) * size_px
    centre = (size_px - 1) / 2.0
    matrix = cv2.getRotationMatrix2D((centre, centre), np.rad2deg(angle), 1.0)
    matrix[:, 2] += shift
    return matrix


def _warp(image: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    return cv2.warpAffine(image, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def augment(
    image: np.ndarray, pixel: tuple[int, int], rng: np.random.Generator, *others: np.ndarray
) -> tuple[np.ndarray, tuple[int, int], list[np.ndarray]]:
    """(image, pixel, others) moved by one random rigid transform (``others``, e.g. s',
    move with the image); the pixel stays inside."""
    h, w = image.shape[:2]
    for _ in range(TRIES):
        matrix = random_transform(h, rng)
        col, row = matrix @ np.array([pixel[1], pixel[0], 1.0])
        r, c = round(row), round(col)
        if 0 <= r < h and 0 <= c < w:
            return _warp(image, matrix), (r, c), [_warp(o, matrix) for o in others]
    return image, (int(pixel[0]), int(pixel[1])), list(others)


def augment_batch(
    images: np.ndarray, pixels: np.ndarray, rng: np.random.Generator, others: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``augment`` applied to each (image, pixel[, other]) of a batch."""
    out_images, out_pixels, out_others = [], [], []
    for i, (img, p) in enumerate(zip(images, pixels, strict=True)):
        moved, pixel, extra = augment(img, (int(p[0]), int(p[1])), rng, *([] if others is None else [others[i]]))
        out_images.append(moved)
        out_pixels.append(pixel)
        out_others += extra
    return np.stack(out_images), np.array(out_pixels, dtype=np.int64), None if others is None else np.stack(out_others)
