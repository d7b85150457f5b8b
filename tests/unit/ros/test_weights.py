"""Weights over DDS without a graph (pickcell.weights): a checkpoint as chunked, stamped and
signed Weights messages that the receiver puts back together, and the ``weights_key``
parameter. What the receiver refuses is the core's: tests/unit/core/test_weights_transfer.py."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest
import torch
from builtin_interfaces.msg import Time

from pickcell import weights
from pickcell.params import ParameterError
from pickcell_core.learning import checkpoint
from pickcell_core.learning import weights_transfer as transfer

KEY = b"0123456789abcdef-shared"


def test_a_message_carries_every_field_of_a_chunk():
    assert {f.name for f in fields(transfer.Chunk)} | {"header"} == set(weights.Weights.get_fields_and_field_types())


def test_signed_messages_in_any_order_give_back_the_checkpoint(saved, monkeypatch):
    monkeypatch.setattr(transfer, "CHUNK_BYTES", 2**18)  # chunks of 256 kB: the checkpoint goes in 10
    messages = weights.weights_messages(saved, 7, Time(sec=12), KEY)
    assert len(messages) == 10 and {m.header.stamp.sec for m in messages} == {12} and {m.chunks for m in messages} == {10}
    assert [m.chunk for m in messages] == list(range(10)) and {m.hmac_sha256 for m in messages} == {
        weights.signature(KEY, messages[0].sha256)
    }
    receiver = weights.WeightsAssembler(key=KEY)
    for m in reversed(messages[1:]):
        assert receiver.add(m, 0.0) is None
    data, meta_json, step = receiver.add(messages[0], 0.0)
    tensors, _ = checkpoint.load_bytes(data, meta_json, "test")
    original, _ = checkpoint.load(saved)
    assert step == 7 and set(tensors) == set(original) and all(torch.equal(tensors[k], original[k]) for k in original)
    with pytest.raises(weights.RefusedError, match="not signed") as refused:
        receiver.add(weights.weights_messages(saved, 7, Time())[0], 0.0)
    assert refused.value.kind == "unsigned"


def test_the_key_parameter(tmp_path):
    key = tmp_path / "key"
    key.write_bytes(KEY + b"\n")
    key.chmod(0o600)
    assert weights.key_param("") is None and weights.key_param(str(key)) == KEY
    key.chmod(0o644)
    with pytest.raises(ParameterError, match=r"parameter .weights_key.: weights key file .* readable by every user"):
        weights.key_param(str(key))


@pytest.mark.parametrize("command", [["train", "dql", "--weights-transport", "data"], ["cells"]])
def test_a_bad_key_file_is_a_one_line_error_before_anything_starts(tmp_path, command):
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "pickcell"), *command, "--weights-key", str(tmp_path / "missing.key")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "weights key file" in proc.stderr and "does not exist" in proc.stderr, proc.stderr
