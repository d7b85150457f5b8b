"""Weights over DDS without a graph: a checkpoint as chunked Weights messages and back, and
what the receiver refuses (pickcell.weights)."""

from __future__ import annotations

import pytest
import torch
from builtin_interfaces.msg import Time

from pickcell import weights
from pickcell_core.learning import checkpoint


@pytest.fixture
def saved(tmp_path):
    """A small checkpoint (.safetensors + .json) of about 40 kB."""
    return checkpoint.save(tmp_path / "actor", {"qnet.w": torch.arange(10_000, dtype=torch.float32)}, {"algorithm": "dql", "step": 7})


def test_chunks_in_any_order_give_back_the_checkpoint(saved, monkeypatch):
    monkeypatch.setattr(weights, "CHUNK_BYTES", 16_384)
    messages = weights.weights_messages(saved, 7, Time())
    assert len(messages) == 3 and {m.chunks for m in messages} == {3} and len({m.sha256 for m in messages}) == 1
    receiver = weights.WeightsAssembler()
    assert receiver.add(messages[2]) is None and receiver.add(messages[0]) is None
    data, meta_json, step = receiver.add(messages[1])
    tensors, meta = checkpoint.load_bytes(data, meta_json, "test")
    assert step == 7 and meta["step"] == 7 and torch.equal(tensors["qnet.w"], torch.arange(10_000, dtype=torch.float32))
    assert not receiver.parts  # nothing left over


def test_a_truncated_altered_or_malformed_content_is_refused(saved, monkeypatch):
    monkeypatch.setattr(weights, "CHUNK_BYTES", 16_384)
    receiver = weights.WeightsAssembler()
    cut = weights.weights_messages(saved, 7, Time())
    cut[-1].data = bytes(cut[-1].data)[:-100]  # truncated on the way
    for m in cut[:-1]:
        assert receiver.add(m) is None
    with pytest.raises(ValueError, match="does not match its hash"):
        receiver.add(cut[-1])
    altered = weights.weights_messages(saved, 7, Time())
    for m in altered:
        m.sha256 = "0" * 64  # a hash that is not the content's
    with pytest.raises(ValueError, match="does not match its hash"):
        for m in altered:
            receiver.add(m)
    for field, value, reason in (("sha256", "xyz", "64 lowercase hex"), ("chunks", 0, "chunks must lie"), ("chunk", 5, "chunks must lie")):
        msg = weights.weights_messages(saved, 7, Time())[0]
        setattr(msg, field, value)
        with pytest.raises(ValueError, match=reason):
            receiver.add(msg)
    monkeypatch.setattr(weights, "CHUNK_BYTES", 2**20)
    (bad,) = weights.weights_messages(saved, 7, Time())
    bad.meta_json = "[]"  # whole and matching its hash, but its metadata is not an object
    bad.sha256 = weights.digest(bytes(bad.data), "[]")
    data, meta_json, _ = receiver.add(bad)
    with pytest.raises(checkpoint.CheckpointReadError, match="not a JSON object"):
        checkpoint.load_bytes(data, meta_json, "test")
