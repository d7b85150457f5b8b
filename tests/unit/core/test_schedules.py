"""learning.schedules: the lambda2 schedules."""

from __future__ import annotations

import pytest

from pickcell_core.learning.schedules import lambda2


def test_lambda2_schedules():
    assert [lambda2(t, "v1", 100) for t in (0, 50, 100, 500)] == [0.0, 1.0, 2.0, 2.0]
    assert [lambda2(t, "v2", 100) for t in (0, 50, 100, 500)] == [2.0, 1.0, 0.0, 0.0]
    assert lambda2(10, "none", 100) == 0.0
    with pytest.raises(ValueError, match="v1"):
        lambda2(0, "v3", 100)
