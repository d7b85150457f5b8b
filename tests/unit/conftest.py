"""Fixtures of the unit tests of both layers."""

from __future__ import annotations

import pytest

from pickcell_core.learning import checkpoint
from pickcell_core.learning.qmap import QMapNet


@pytest.fixture
def saved(tmp_path):
    """An actor checkpoint as the trainer writes it: a width-0.25 Q network (2.4 MB) and its metadata."""
    net = QMapNet(0.25)
    meta = {"algorithm": "dql", "step": 7, "network": net.shape(), "critic": "double_dqn", "obs_size": 64}
    return checkpoint.save(tmp_path / "actor", {f"qnet.{k}": v for k, v in net.state_dict().items()}, meta)
