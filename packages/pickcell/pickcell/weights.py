"""Weights over DDS: a checkpoint's content as ``pickcell_interfaces/msg/Weights`` messages,
chunked, and put together again on the receiving side.

An actor on another host has no share of the trainer's disk, so the trainer can send the
weights themselves (``policy/weights_data``, transient-local, one message per chunk) beside
their path (``policy/weights``). A receiver keeps the chunks of a content by its SHA-256
and hands the content over only once every chunk came and the hash of the whole matches;
anything else is refused with the reason.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from pickcell_interfaces.msg import Weights

TRANSPORTS = ("path", "data")  # how the trainer sends weights to the policy nodes: a file's path (one host) or the bytes
CHUNK_BYTES = 4 * 2**20  # a width-1.0 actor (~39 MB) goes in 10 messages
MAX_CHUNKS = 256  # 1 GiB of weights at most
CONTENTS_KEPT = 2  # contents whose chunks are still coming (a newer one replaces the oldest)
SHA256 = re.compile(r"[0-9a-f]{64}")


def digest(data: bytes, meta_json: str) -> str:
    """The content hash the messages carry: SHA-256 of the .safetensors bytes, then the metadata."""
    return hashlib.sha256(data + meta_json.encode()).hexdigest()


def weights_messages(path: Path, step: int, stamp: Time) -> list[Weights]:
    """The Weights messages of the checkpoint ``path`` (.safetensors and its .json)."""
    data, meta_json = Path(path).read_bytes(), Path(path).with_suffix(".json").read_text()
    chunks, sha = max(1, math.ceil(len(data) / CHUNK_BYTES)), digest(data, meta_json)
    return [
        Weights(
            header=Header(stamp=stamp),
            step=step,
            sha256=sha,
            chunk=i,
            chunks=chunks,
            meta_json=meta_json,
            data=data[i * CHUNK_BYTES : (i + 1) * CHUNK_BYTES],
        )
        for i in range(chunks)
    ]


class WeightsAssembler:
    """The chunks of Weights messages, by content hash, until one content is whole."""

    def __init__(self) -> None:
        self.parts: dict[str, dict[int, bytes]] = {}

    def add(self, msg: Weights) -> tuple[bytes, str, int] | None:
        """The whole content (.safetensors bytes, metadata JSON, step) once ``msg`` completes
        it; None while chunks are missing; ValueError for a message that cannot be part of a
        content, or a content whose hash does not match."""
        if not SHA256.fullmatch(msg.sha256):
            raise ValueError(f"sha256 {msg.sha256[:80]!r} is not 64 lowercase hex digits")
        if not 1 <= msg.chunks <= MAX_CHUNKS or msg.chunk >= msg.chunks:
            raise ValueError(f"chunk {msg.chunk} of {msg.chunks}: chunks must lie in [1, {MAX_CHUNKS}], the chunk below them")
        if len(msg.data) > CHUNK_BYTES:
            raise ValueError(f"a chunk of {len(msg.data)} bytes is over {CHUNK_BYTES}")
        if msg.sha256 not in self.parts and len(self.parts) >= CONTENTS_KEPT:
            del self.parts[next(iter(self.parts))]
        parts = self.parts.setdefault(msg.sha256, {})
        parts[msg.chunk] = bytes(msg.data)
        if len(parts) < msg.chunks:
            return None
        del self.parts[msg.sha256]
        data = b"".join(parts[i] for i in range(msg.chunks)) if set(parts) == set(range(msg.chunks)) else None
        if data is None or digest(data, msg.meta_json) != msg.sha256:
            raise ValueError(f"the content of hash {msg.sha256[:12]}… does not match its hash (truncated or altered): not loaded")
        return data, msg.meta_json, msg.step
