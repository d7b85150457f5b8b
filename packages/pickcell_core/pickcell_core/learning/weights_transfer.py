"""Weights sent in chunks and put together again, without ROS: a checkpoint's content
(its .safetensors bytes and metadata) as ``Chunk``s, signed with a shared key, and the
receiver that checks them.

A receiver keeps the chunks of a content by its SHA-256 and hands the content over only
once every chunk came and the hash of the whole matches (and, with a shared key, its
HMAC-SHA256); anything else is refused with the reason.

The sender may be anyone, so the receiver trusts nothing it was sent: a content's metadata
is parsed and checked (and the size of the network it describes against the content's) on
its first chunk, before any of its bytes are kept; the safetensors header in chunk 0 must
list that network's tensors; partial contents expire and together stay within a byte
budget, the contents furthest along kept first, so that a flood of fakes cannot hold the
memory nor crowd out a genuine content. ``pickcell.weights`` carries the chunks as
``pickcell_interfaces/msg/Weights`` messages (the same fields).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pickcell_core.learning import checkpoint, policy
from pickcell_core.sim.constants import MAX_OBS_SIZE_PX, MIN_OBS_SIZE_PX

CHUNK_BYTES = 4 * 2**20  # a width-1.0 actor (~39 MB) goes in 10 chunks
MAX_CHUNKS = 256  # 1 GiB of weights at most
BUDGET_BYTES = 256 * 2**20  # partial contents a receiver keeps, all together (a width-1.0 pair of critics is 79 MB)
EXPIRY_S = 30.0  # a partial content with no new chunk for this long is dropped
CONTENTS_KEPT = 64  # partial contents a receiver keeps at most (each costs a look at the others)
META_MAX_CHARS = 64 * 2**10  # metadata texts longer than this are refused unread (an actor's is < 1 kB)
KEY_MIN_BYTES, KEY_MAX_BYTES = 16, 4096  # a shared key file's length, after surrounding whitespace
SHA256 = re.compile(r"[0-9a-f]{64}")


class RefusedError(ValueError):
    """A chunk or content that the receiver does not take; ``kind`` names the check
    (malformed, metadata, unsigned, budget, hash, signature, expired)."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


@dataclass
class Chunk:
    """One piece of a content, as a Weights message carries it (the message has these fields and a header)."""

    step: int  # the training step of the checkpoint
    sha256: str  # of the whole content (digest)
    hmac_sha256: str  # its signature under the shared key ("": unsigned)
    chunk: int  # this piece's index, 0 first
    chunks: int  # how many pieces the content has
    meta_json: str  # the checkpoint's metadata, in every piece
    data: bytes  # this piece's bytes of the .safetensors content


def digest(data: bytes, meta_json: str) -> str:
    """The content hash the chunks carry: SHA-256 of the .safetensors bytes, then the metadata."""
    h = hashlib.sha256(data)
    h.update(meta_json.encode())
    return h.hexdigest()


def signature(key: bytes, sha256: str) -> str:
    """The HMAC-SHA256 under the shared ``key`` of a content's hash (``digest``), which binds
    its bytes and metadata: every chunk carries it, so a receiver checks it on each chunk's
    arrival, before keeping any of a forged content's bytes."""
    return hmac.new(key, sha256.encode(), hashlib.sha256).hexdigest()


def read_key(path: str | Path) -> bytes:
    """The shared key in the file ``path`` (its bytes, surrounding whitespace stripped);
    ValueError for a file that is missing, not a regular file, readable by every user,
    empty or of a length that is no key."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise ValueError(f"weights key {path} is not a file")
        if mode & stat.S_IROTH:
            raise ValueError(f"weights key file {path} is readable by every user: make it private (chmod 600 {path})")
        key = path.read_bytes()[: KEY_MAX_BYTES + 1].strip()
    except FileNotFoundError as err:
        raise ValueError(f"weights key file {path} does not exist") from err
    except OSError as err:
        raise ValueError(f"weights key file {path} cannot be read: {err.strerror}") from err
    if not key:
        raise ValueError(f"weights key file {path} is empty")
    if not KEY_MIN_BYTES <= len(key) <= KEY_MAX_BYTES:
        raise ValueError(f"weights key file {path} holds {len(key)} bytes: a key has {KEY_MIN_BYTES}-{KEY_MAX_BYTES}")
    return key


def checkpoint_chunks(path: str | Path, step: int, key: bytes | None = None) -> list[Chunk]:
    """The chunks of the checkpoint ``path`` (.safetensors and its .json) of ``step``, of
    CHUNK_BYTES each (the last: the rest), signed with ``key`` if given."""
    data, meta_json = Path(path).read_bytes(), Path(path).with_suffix(".json").read_text()
    chunks, sha = max(1, math.ceil(len(data) / CHUNK_BYTES)), digest(data, meta_json)
    mac = signature(key, sha) if key is not None else ""
    return [Chunk(step, sha, mac, i, chunks, meta_json, data[i * CHUNK_BYTES : (i + 1) * CHUNK_BYTES]) for i in range(chunks)]


def check_meta(meta_json: str, step: int) -> dict:
    """The metadata of a content, parsed and checked before any of its bytes are kept: a JSON
    object of a bc/dql/ursfo/bco Q-map policy (policy.check_meta) of the chunk's ``step``,
    trained on frames of the cameras' sizes; RefusedError naming the field."""
    if len(meta_json) > META_MAX_CHARS:
        raise RefusedError("metadata", f"metadata of {len(meta_json)} characters (at most {META_MAX_CHARS})")
    try:
        meta = json.loads(meta_json)
    except (ValueError, RecursionError) as err:  # (a JSONDecodeError is a ValueError)
        raise RefusedError("metadata", f"metadata is not JSON: {str(err)[:200]}") from err
    if not isinstance(meta, dict):
        raise RefusedError("metadata", "metadata is not a JSON object")
    try:
        policy.check_meta(meta)
    except checkpoint.CheckpointReadError as err:
        raise RefusedError("metadata", str(err)) from err
    if "obs_size" in meta and not MIN_OBS_SIZE_PX <= meta["obs_size"] <= MAX_OBS_SIZE_PX:
        raise RefusedError(
            "metadata", f"metadata: obs_size {meta['obs_size']} is outside the cameras' {MIN_OBS_SIZE_PX}..{MAX_OBS_SIZE_PX} px"
        )
    if meta["step"] != step:
        raise RefusedError("metadata", f"metadata: step {meta['step']}, the message's is {step}")
    return meta


@dataclass
class Partial:
    """The chunks of one content received so far, and what its first chunk said of it."""

    width: float  # of the network its metadata describes
    meta_json: str
    step: int
    chunks: int
    mac: str
    last_s: float  # when its newest new chunk came
    parts: dict[int, bytes] = field(default_factory=dict)
    kept_bytes: int = 0  # its chunks' and its metadata's bytes

    def rank(self) -> tuple[int, float]:
        """Which contents stay when room is short: the most chunks, then the newest progress."""
        return len(self.parts), self.last_s


class WeightsAssembler:
    """The chunks (``Chunk``s or Weights messages), by content hash, until one content is
    whole: partial contents within ``budget_bytes`` all together, each dropped after
    ``expiry_s`` without a new chunk; with a ``key``, only contents signed with it.
    ``on_drop(kind, reason)`` hears of each partial content dropped to make room or for its age."""

    def __init__(
        self,
        budget_bytes: int = BUDGET_BYTES,
        expiry_s: float = EXPIRY_S,
        key: bytes | None = None,
        on_drop: Callable[[str, str], None] = lambda kind, reason: None,
    ) -> None:
        self.budget_bytes, self.expiry_s, self.key, self.on_drop = budget_bytes, expiry_s, key, on_drop
        self.parts: dict[str, Partial] = {}

    def kept_bytes(self) -> int:
        """The bytes of every partial content kept."""
        return sum(p.kept_bytes for p in self.parts.values())

    def expire(self, now_s: float) -> None:
        """Drop the partial contents that had no new chunk for ``expiry_s``."""
        for sha, part in list(self.parts.items()):
            if now_s - part.last_s > self.expiry_s:
                self._drop(sha, "expired", f"no new chunk for {now_s - part.last_s:.0f} s ({len(part.parts)} of {part.chunks} came)")

    def add(self, msg: Chunk, now_s: float) -> tuple[bytes, str, int] | None:
        """The whole content (.safetensors bytes, metadata JSON, step) once ``msg`` completes
        it; None while chunks are missing; RefusedError for a chunk that cannot be part of a
        content the receiver takes (with a key: one not signed with it), or a content whose
        hash does not match."""
        self.expire(now_s)
        self._check_chunk(msg)
        part = self.parts.get(msg.sha256)
        if part is None:
            part = self._start(msg, now_s)
        elif (msg.meta_json, msg.step, msg.chunks, msg.hmac_sha256) != (part.meta_json, part.step, part.chunks, part.mac):
            raise RefusedError("malformed", f"chunk {msg.chunk} of {msg.sha256[:12]}… differs from the content's first chunk")
        if msg.chunk in part.parts:
            return None  # a repeat: nothing new
        data = bytes(msg.data)
        if msg.chunk == 0:
            self._check_header(msg.sha256, part, data)
        self._make_room(msg.sha256, part, len(data), now_s)
        part.parts[msg.chunk], part.kept_bytes, part.last_s = data, part.kept_bytes + len(data), now_s
        self.parts[msg.sha256] = part
        if len(part.parts) < part.chunks:
            return None
        del self.parts[msg.sha256]
        whole = b"".join(part.parts[i] for i in range(part.chunks))
        part.parts.clear()  # (the chunks' memory goes before the content is loaded)
        if digest(whole, part.meta_json) != msg.sha256:
            raise RefusedError("hash", f"the content of hash {msg.sha256[:12]}… does not match its hash (truncated or altered): not loaded")
        return whole, part.meta_json, part.step

    def _check_chunk(self, msg: Chunk) -> None:
        if not SHA256.fullmatch(msg.sha256):
            raise RefusedError("malformed", f"sha256 {msg.sha256[:80]!r} is not 64 lowercase hex digits")
        if not 1 <= msg.chunks <= MAX_CHUNKS or msg.chunk >= msg.chunks:
            raise RefusedError("malformed", f"chunk {msg.chunk} of {msg.chunks}: chunks must lie in [1, {MAX_CHUNKS}], the chunk below")
        last = msg.chunk == msg.chunks - 1
        if not (0 < len(msg.data) <= CHUNK_BYTES if last else len(msg.data) == CHUNK_BYTES):
            size = f"1-{CHUNK_BYTES}" if last else str(CHUNK_BYTES)
            raise RefusedError("malformed", f"chunk {msg.chunk} of {msg.chunks} has {len(msg.data)} bytes, not {size}")

    def _start(self, msg: Chunk, now_s: float) -> Partial:
        """A new content's record, once its first chunk says a content that this receiver takes."""
        if self.key is not None and not msg.hmac_sha256:
            raise RefusedError("unsigned", f"the content of hash {msg.sha256[:12]}… is not signed (this node has a weights key)")
        if msg.hmac_sha256 and not SHA256.fullmatch(msg.hmac_sha256):
            raise RefusedError("malformed", f"hmac_sha256 {msg.hmac_sha256[:80]!r} is not 64 lowercase hex digits")
        if self.key is not None and not hmac.compare_digest(signature(self.key, msg.sha256), msg.hmac_sha256):
            raise RefusedError("signature", f"the content of hash {msg.sha256[:12]}… is not signed with this node's key")
        least = (msg.chunks - 1) * CHUNK_BYTES + 1
        if least > self.budget_bytes:
            raise RefusedError(
                "budget",
                f"a content of {msg.chunks} chunks (over {least >> 20} MB) exceeds the weights budget of {self.budget_bytes >> 20} MB",
            )
        meta = check_meta(msg.meta_json, msg.step)
        needed = policy.network_bytes(meta["network"]["width"])
        if needed > msg.chunks * CHUNK_BYTES:
            raise RefusedError(
                "metadata",
                f"metadata says a width-{meta['network']['width']} network ({needed / 2**20:.1f} MB), "
                f"its content is at most {msg.chunks * CHUNK_BYTES / 2**20:.1f} MB",
            )
        width = float(meta["network"]["width"])
        return Partial(width, msg.meta_json, msg.step, msg.chunks, msg.hmac_sha256, now_s, kept_bytes=len(msg.meta_json))

    def _check_header(self, sha: str, part: Partial, data: bytes) -> None:
        """Chunk 0's safetensors header must list the metadata's network and the content's size."""
        try:
            header, length = checkpoint.read_header(data, f"of hash {sha[:12]}…")
            policy.check_header(part.width, header)
        except checkpoint.CheckpointReadError as err:
            self.parts.pop(sha, None)
            raise RefusedError("metadata", str(err)) from err
        if not (part.chunks - 1) * CHUNK_BYTES < length <= part.chunks * CHUNK_BYTES:
            self.parts.pop(sha, None)
            raise RefusedError("metadata", f"its header says {length} bytes, not a content of {part.chunks} chunks")

    def _make_room(self, sha: str, part: Partial, size: int, now_s: float) -> None:
        """Drop partial contents that rank below ``part`` with this chunk of ``size`` bytes
        added until it fits the budget (and, for a new content, the number kept); RefusedError
        (the chunk is not kept) if they cannot make the room."""
        over_bytes = self.kept_bytes() + size + (0 if sha in self.parts else part.kept_bytes) - self.budget_bytes
        over_count = len(self.parts) + 1 - CONTENTS_KEPT if sha not in self.parts else 0
        if over_bytes <= 0 and over_count <= 0:
            return
        mine = (len(part.parts) + 1, now_s)
        below = sorted((p.rank(), s) for s, p in self.parts.items() if s != sha and p.rank() < mine)
        if sum(self.parts[s].kept_bytes for _, s in below) < over_bytes or len(below) < over_count:
            raise RefusedError(
                "budget", f"no room for chunk {len(part.parts) + 1} of {sha[:12]}…: contents further along fill the weights budget"
            )
        for _, s in below:
            if over_bytes <= 0 and over_count <= 0:
                break
            over_bytes, over_count = over_bytes - self.parts[s].kept_bytes, over_count - 1
            self._drop(s, "budget", f"dropped to make room for {sha[:12]}… (further along)")

    def _drop(self, sha: str, kind: str, why: str) -> None:
        part = self.parts.pop(sha)
        self.on_drop(kind, f"partial content {sha[:12]}… (step {part.step}, {len(part.parts)} of {part.chunks} chunks): {why}")
