"""learning.policy: picking a pixel from a Q map (Boltzmann)."""

from __future__ import annotations

import numpy as np

from pickcell_core.learning.policy import choose_pixel


def test_boltzmann_sampling_follows_the_softmax_of_q():
    q = np.log(np.array([[1.0, 2.0, 4.0, 1.0]]))  # softmax: 1/8, 2/8, 4/8, 1/8
    rng = np.random.default_rng(1)
    draws = [choose_pixel(q, 0.0, 1.0, rng)[1] for _ in range(40_000)]  # frequencies within 6 standard errors
    freq = np.bincount(draws, minlength=4) / len(draws)
    assert np.allclose(freq, [1 / 8, 2 / 8, 4 / 8, 1 / 8], atol=0.015)
    hot = [choose_pixel(q, 0.0, 2.0, rng)[1] for _ in range(40_000)]  # T = 2: softmax(q / 2) ~ sqrt(1, 2, 4, 1)
    weights = np.sqrt([1.0, 2.0, 4.0, 1.0])
    assert np.allclose(np.bincount(hot, minlength=4) / len(hot), weights / weights.sum(), atol=0.015)
    assert choose_pixel(q, 0.0, 0.0, rng) == (0, 2)  # T = 0: the arg-max
    uniform = [choose_pixel(q, 1.0, 0.0, rng)[1] for _ in range(8000)]  # epsilon = 1: uniformly random
    assert np.allclose(np.bincount(uniform, minlength=4) / len(uniform), 0.25, atol=0.03)
