"""The newest few frames of a stamped stream, as a receiver keeps them: a dict keyed by stamp
that holds at most ``kept`` entries, the oldest dropped first.

Oldest by stamp (the default: the actors' frames, the trainer's colour frames) or by arrival
(the executor's depth frames: a dict keeps the order its keys came in). Pure Python.
"""

from __future__ import annotations

from typing import TypeVar

Stamp = tuple[int, int]  # (sec, nanosec): ordered
V = TypeVar("V")


def keep_newest(frames: dict[Stamp, V], kept: int, by_arrival: bool = False) -> None:
    """Drop all but the newest ``kept`` entries of ``frames``: by stamp, or by arrival."""
    if len(frames) <= kept:
        return
    order = list(frames) if by_arrival else sorted(frames)
    for old in order[: len(order) - kept]:
        del frames[old]
