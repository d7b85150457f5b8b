"""Weights in chunks without ROS (pickcell_core.learning.weights_transfer): a checkpoint as
chunks and back, and what the receiver refuses: malformed chunks and metadata before any
byte is kept, partial contents past their age or the budget, floods of fakes, unsigned or
forged contents under a key; shared key files."""

from __future__ import annotations

import hashlib
import json
import os

import pytest
import torch

from pickcell_core.learning import checkpoint, policy
from pickcell_core.learning import weights_transfer as transfer
from pickcell_core.learning.qmap import QMapNet, tensor_shapes

KEY = b"0123456789abcdef-shared"


@pytest.fixture
def other(tmp_path):
    """Another actor checkpoint (other initial weights): another content, another hash."""
    net = QMapNet(0.25)
    meta = {"algorithm": "dql", "step": 7, "network": net.shape(), "critic": "double_dqn", "obs_size": 64}
    return checkpoint.save(tmp_path / "other", {f"qnet.{k}": v for k, v in net.state_dict().items()}, meta)


@pytest.fixture
def chunked(monkeypatch):
    """Chunks of 256 kB: the checkpoint goes in 10."""
    monkeypatch.setattr(transfer, "CHUNK_BYTES", 2**18)


FAKE_META = json.dumps({"algorithm": "dql", "step": 7, "network": {"network": "resnet43_8s", "width": 0.25, "in_channels": 3}})


def _fake(i: int, chunk: int = 5, chunks: int = 10) -> transfer.Chunk:
    """One chunk of a content that never completes: a flood's."""
    sha = hashlib.sha256(f"fake {i}".encode()).hexdigest()
    return transfer.Chunk(
        step=7, sha256=sha, hmac_sha256="", chunk=chunk, chunks=chunks, meta_json=FAKE_META, data=bytes(transfer.CHUNK_BYTES)
    )


def test_chunks_in_any_order_give_back_the_checkpoint(saved, chunked):
    chunks = transfer.checkpoint_chunks(saved, 7)
    assert len(chunks) == 10 and {m.chunks for m in chunks} == {10} and len({m.sha256 for m in chunks}) == 1
    receiver = transfer.WeightsAssembler()
    for m in reversed(chunks[1:]):
        assert receiver.add(m, 0.0) is None
    data, meta_json, step = receiver.add(chunks[0], 0.0)
    tensors, meta = checkpoint.load_bytes(data, meta_json, "test")
    original, _ = checkpoint.load(saved)
    assert step == 7 and meta["step"] == 7 and set(tensors) == set(original) == {f"qnet.{k}" for k in tensor_shapes(0.25)}
    assert all(torch.equal(tensors[k], original[k]) for k in original)
    assert not receiver.parts  # nothing left over


def test_a_truncated_altered_or_malformed_content_is_refused(saved, chunked):
    receiver = transfer.WeightsAssembler()
    cut = transfer.checkpoint_chunks(saved, 7)
    cut[-1].data = bytes(cut[-1].data)[:-100]  # truncated on the way
    for m in cut[:-1]:
        assert receiver.add(m, 0.0) is None
    with pytest.raises(transfer.RefusedError, match="does not match its hash"):
        receiver.add(cut[-1], 0.0)
    altered = transfer.checkpoint_chunks(saved, 7)
    for m in altered:
        m.sha256 = "0" * 64  # a hash that is not the content's
    with pytest.raises(transfer.RefusedError, match="does not match its hash"):
        for m in altered:
            receiver.add(m, 0.0)
    for field, value, reason in (
        ("sha256", "xyz", "64 lowercase hex"),
        ("chunks", 0, "chunks must lie"),
        ("chunk", 10, "chunks must lie"),
        ("data", b"short", "not 262144"),
        ("hmac_sha256", "zz", "64 lowercase hex"),
    ):
        msg = transfer.checkpoint_chunks(saved, 7)[0]
        setattr(msg, field, value)
        with pytest.raises(transfer.RefusedError, match=reason):
            receiver.add(msg, 0.0)
    first, second = transfer.checkpoint_chunks(saved, 7)[:2]
    receiver.add(first, 0.0)
    second.meta_json = second.meta_json.replace('"step": 7', '"step": 8')
    with pytest.raises(transfer.RefusedError, match="differs from the content's first chunk"):
        receiver.add(second, 0.0)


def _meta(**changes) -> str:
    meta = {"algorithm": "dql", "step": 7, "network": QMapNet(0.25).shape(), "critic": "double_dqn", "obs_size": 64}
    for key, value in changes.items():
        if key.startswith("network_"):
            meta["network"][key.removeprefix("network_")] = value
        elif value is ...:
            del meta[key]
        else:
            meta[key] = value
    return json.dumps(meta)


@pytest.mark.parametrize(
    ("meta_json", "reason"),
    [
        (_meta(obs_size=None), "obs_size None is not an integer"),
        (_meta(obs_size="160"), "obs_size 160 is not an integer"),
        (_meta(obs_size=10**9), "outside the cameras' 16..1024 px"),
        (_meta(step=None), "step None is not an integer"),
        (_meta(step=-1), "step -1"),
        (_meta(step=8), "step 8, the message's is 7"),
        (_meta(algorithm=None), "algorithm 'None' is none of"),
        (_meta(network=...), "network is not a resnet43_8s"),
        (_meta(network_width=None), "width None is not a number"),
        (_meta(network_width=True), "width True is not a number"),
        (_meta(network_width=1e308), "outside the trainers' 0.15..4.0"),
        (_meta(network_width=float("nan")), "outside the trainers'"),
        (_meta(network_width=4.0), r"a width-4.0 network \(599.5 MB\), its content is at most 2.5 MB"),
        (_meta(network_in_channels=10**6), "in_channels 1000000 is not 3"),
        ("[]", "not a JSON object"),
        ("{", "not JSON"),
        ("[" * 50_000, "not JSON"),
        ("9" * 5000, "not JSON"),
        (" " * (transfer.META_MAX_CHARS + 1), "characters"),
    ],
)
def test_metadata_is_checked_on_the_first_chunk_before_any_byte_is_kept(saved, chunked, meta_json, reason):
    receiver = transfer.WeightsAssembler()
    for m in transfer.checkpoint_chunks(saved, 7)[3:5]:  # whichever chunk comes first
        m.meta_json = meta_json
        with pytest.raises(transfer.RefusedError, match=reason) as refused:
            receiver.add(m, 0.0)
        assert refused.value.kind == "metadata"
        assert not receiver.parts and receiver.kept_bytes() == 0


def test_chunk_0_header_must_list_the_metadata_network_and_size(saved, chunked):
    receiver = transfer.WeightsAssembler()
    chunks = transfer.checkpoint_chunks(saved, 7)
    for m in chunks:
        m.meta_json = _meta(network_width=0.24)  # about the same bytes, other shapes
        m.sha256 = transfer.digest(b"".join(bytes(x.data) for x in chunks), m.meta_json)
    assert receiver.add(chunks[1], 0.0) is None
    with pytest.raises(transfer.RefusedError, match=r"tensor qnet\.\S+ is F32 \[\d+.*the network's is F32") as refused:
        receiver.add(chunks[0], 0.0)
    assert refused.value.kind == "metadata" and not receiver.parts  # the content's kept chunk goes too
    garbage = transfer.checkpoint_chunks(saved, 7)[0]
    garbage.data = os.urandom(transfer.CHUNK_BYTES)
    with pytest.raises(transfer.RefusedError, match="no safetensors header"):
        receiver.add(garbage, 0.0)


def test_partial_contents_expire(saved, chunked):
    dropped: list[tuple[str, str]] = []
    receiver = transfer.WeightsAssembler(expiry_s=30.0, on_drop=lambda kind, reason: dropped.append((kind, reason)))
    chunks = transfer.checkpoint_chunks(saved, 7)
    receiver.add(chunks[0], 100.0)
    receiver.add(chunks[1], 120.0)
    receiver.expire(149.0)
    assert len(receiver.parts) == 1  # its last chunk is 29 s old
    receiver.add(chunks[1], 149.5)  # a repeat is no progress
    receiver.expire(150.5)
    assert not receiver.parts and receiver.kept_bytes() == 0
    assert dropped == [("expired", dropped[0][1])] and "2 of 10 chunks" in dropped[0][1] and "no new chunk for 30 s" in dropped[0][1]


def test_a_content_over_the_budget_is_refused_on_its_first_chunk(saved, chunked):
    receiver = transfer.WeightsAssembler(budget_bytes=8 * transfer.CHUNK_BYTES)
    with pytest.raises(transfer.RefusedError, match="exceeds the weights budget") as refused:
        receiver.add(transfer.checkpoint_chunks(saved, 7)[4], 0.0)
    assert refused.value.kind == "budget" and not receiver.parts


def test_a_flood_of_partial_fakes_stays_within_the_budget_and_a_genuine_content_completes(saved, chunked):
    budget = 16 * transfer.CHUNK_BYTES
    dropped: list[str] = []
    receiver = transfer.WeightsAssembler(budget_bytes=budget, on_drop=lambda kind, reason: dropped.append(kind))
    fakes = iter(range(10**6))
    for i in range(100):  # the budget full of fakes before the genuine content starts
        receiver.add(_fake(next(fakes)), i / 1000)
        assert receiver.kept_bytes() <= budget and len(receiver.parts) <= transfer.CONTENTS_KEPT
    whole = None
    for t, genuine in enumerate(transfer.checkpoint_chunks(saved, 7)):
        for f in range(8):  # 8 fakes between two chunks of the genuine content (half the budget)
            try:
                receiver.add(_fake(next(fakes), chunk=1 + t % 8), t + 0.1 + f / 1000)
            except transfer.RefusedError as err:
                assert err.kind == "budget"  # a fake with fewer chunks than the genuine content
            assert receiver.kept_bytes() <= budget
        whole = receiver.add(genuine, t + 1.0)
    assert whole is not None and whole[2] == 7
    assert dropped and set(dropped) == {"budget"}


def test_with_a_key_a_flood_of_forged_chunks_is_refused_on_arrival(saved, chunked):
    receiver = transfer.WeightsAssembler(budget_bytes=16 * transfer.CHUNK_BYTES, key=KEY)
    fakes, whole = iter(range(10**6)), None
    for t, genuine in enumerate(transfer.checkpoint_chunks(saved, 7, KEY)):
        for f in range(100):
            fake = _fake(next(fakes), chunk=1 + t % 8)
            fake.hmac_sha256 = transfer.signature(b"a guessed key, 16 bytes", fake.sha256)
            with pytest.raises(transfer.RefusedError, match="not signed with this node's key"):
                receiver.add(fake, t + f / 1000)
        whole = receiver.add(genuine, t + 0.5)
        assert receiver.kept_bytes() <= (t + 1) * transfer.CHUNK_BYTES + 2**10  # the genuine content's chunks only
    assert whole is not None and whole[2] == 7


def test_many_tiny_fakes_are_bounded_in_number(saved, chunked):
    receiver = transfer.WeightsAssembler()
    for i in range(1000):
        fake = _fake(i, chunk=9)
        fake.data = b"x"
        receiver.add(fake, i / 1000)
    assert len(receiver.parts) == transfer.CONTENTS_KEPT and receiver.kept_bytes() < transfer.CONTENTS_KEPT * 2**10
    assert receiver.add(transfer.checkpoint_chunks(saved, 7)[0], 1.0) is None  # a new content still starts


def test_with_a_key_only_contents_signed_with_it_load(saved, other, chunked):
    receiver = transfer.WeightsAssembler(key=KEY)
    signed = transfer.checkpoint_chunks(saved, 7, KEY)
    assert {len(m.hmac_sha256) for m in signed} == {64}
    for m in signed[:-1]:
        assert receiver.add(m, 0.0) is None
    assert receiver.add(signed[-1], 0.0)[2] == 7
    with pytest.raises(transfer.RefusedError, match="not signed") as refused:
        receiver.add(transfer.checkpoint_chunks(saved, 7)[0], 0.0)
    assert refused.value.kind == "unsigned" and not receiver.parts  # refused before its bytes are kept
    for forged in (transfer.checkpoint_chunks(other, 7, b"another key, 16+ bytes"), transfer.checkpoint_chunks(other, 7)):
        for m in forged:  # a valid SHA-256, signed with another key or with a signature copied from a genuine content
            m.hmac_sha256 = m.hmac_sha256 or signed[0].hmac_sha256
            with pytest.raises(transfer.RefusedError, match="not signed with this node's key") as refused:
                receiver.add(m, 0.0)
            assert refused.value.kind == "signature" and not receiver.parts
    assert transfer.WeightsAssembler().add(transfer.checkpoint_chunks(saved, 7, KEY)[0], 0.0) is None  # no key: signed is fine


def test_key_files(tmp_path):
    key = tmp_path / "key"
    with pytest.raises(ValueError, match="does not exist"):
        transfer.read_key(key)
    key.write_text("\n")
    key.chmod(0o600)
    with pytest.raises(ValueError, match="is empty"):
        transfer.read_key(key)
    key.write_text("short\n")
    with pytest.raises(ValueError, match="holds 5 bytes"):
        transfer.read_key(key)
    key.write_bytes(KEY + b"\n")
    assert transfer.read_key(key) == KEY
    key.chmod(0o644)
    with pytest.raises(ValueError, match="readable by every user"):
        transfer.read_key(key)
    with pytest.raises(ValueError, match="is not a file"):
        transfer.read_key(tmp_path)


@pytest.mark.parametrize("width", [0.15, 0.25, 0.33, 1.0, 1.37])
def test_tensor_shapes_are_the_networks(width):
    net = QMapNet(width)
    assert tensor_shapes(width) == {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert policy.network_bytes(width) == 4 * sum(p.numel() for p in net.parameters())
