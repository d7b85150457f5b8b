"""Weights over DDS: a checkpoint's content as ``pickcell_interfaces/msg/Weights`` messages,
chunked, and put together again on the receiving side.

An actor on another host has no share of the trainer's disk, so the trainer can send the
weights themselves (``policy/weights_data``, transient-local, one message per chunk) beside
their path (``policy/weights``). Anyone on the domain can publish there: the chunking, the
signing with a shared key and every check the receiver makes are the core's
(``pickcell_core.learning.weights_transfer``, tested without ROS); this module carries the
chunks as messages and reads the ``weights_key`` parameter.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from pickcell.params import Param, ParameterError
from pickcell_core.learning.weights_transfer import (
    CHUNK_BYTES,
    MAX_CHUNKS,
    RefusedError,
    WeightsAssembler,
    checkpoint_chunks,
    digest,
    read_key,
    signature,
)
from pickcell_interfaces.msg import Weights

__all__ = [  # with the core's names that the nodes, the command line and the tests take from here
    "CHUNK_BYTES",
    "MAX_CHUNKS",
    "TRANSPORTS",
    "WEIGHTS_KEY",
    "RefusedError",
    "WeightsAssembler",
    "digest",
    "key_param",
    "read_key",
    "signature",
    "weights_messages",
]

TRANSPORTS = ("path", "data")  # how the trainer sends weights to the policy nodes: a file's path (one host) or the bytes
WEIGHTS_KEY = Param(
    "weights_key",
    "",
    "File of the key shared by trainer and policy nodes: weights over DDS are signed / only signed ones load (HMAC-SHA256)",
)


def key_param(path: str) -> bytes | None:
    """The key of parameter ``weights_key`` (none if it is empty); ParameterError naming it."""
    if not path:
        return None
    try:
        return read_key(path)
    except ValueError as err:
        raise ParameterError(f"parameter '{WEIGHTS_KEY.name}': {err}") from err


def weights_messages(path: Path, step: int, stamp: Time, key: bytes | None = None) -> list[Weights]:
    """The Weights messages of the checkpoint ``path`` (.safetensors and its .json), signed
    with ``key`` if given: one per chunk (weights_transfer.checkpoint_chunks)."""
    return [Weights(header=Header(stamp=stamp), **asdict(chunk)) for chunk in checkpoint_chunks(path, step, key)]
