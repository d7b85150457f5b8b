"""Checkpoints: safetensors tensors + a JSON sidecar of metadata, written atomically.

``<name>.safetensors`` holds the tensors (network weights, optimiser state, under
prefixes such as ``qnet.`` and ``optim.qnet.``); ``<name>.json`` holds what they are:
algorithm, step, config, network shape and anything the trainer needs to resume. Both
are written to a temporary file and renamed, the tensors first, so a reader never sees
a half-written pair: tensors through safetensors, the rest as JSON; no Python objects are deserialised.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import load_file, save_file

SUFFIX = ".safetensors"


class CheckpointMismatchError(ValueError):
    """A checkpoint does not fit what it is loaded into."""


class CheckpointReadError(ValueError):
    """A checkpoint that cannot be read: truncated, not safetensors, metadata not a JSON object."""


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save(path: Path, tensors: dict[str, torch.Tensor], meta: dict) -> Path:
    """Write ``path`` (.safetensors) and its .json sidecar; the .safetensors path."""
    path = Path(path).with_suffix(SUFFIX)
    path.parent.mkdir(parents=True, exist_ok=True)
    flat = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    _atomic_write(path, lambda tmp: save_file(flat, tmp, metadata={"algorithm": str(meta.get("algorithm", ""))}))
    text = json.dumps(meta, indent=2, sort_keys=True)
    _atomic_write(path.with_suffix(".json"), lambda tmp: Path(tmp).write_text(text))
    return path


def load(path: Path, device: str | torch.device = "cpu") -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, metadata) of a checkpoint; FileNotFoundError naming what is missing,
    CheckpointReadError (a ValueError) for a file that cannot be read."""
    path = Path(path)
    if path.suffix != SUFFIX:
        path = path.with_suffix(SUFFIX)
    meta_path = path.with_suffix(".json")
    try:
        for p in (path, meta_path):
            if not p.is_file():
                raise FileNotFoundError(f"checkpoint file {p} does not exist")
        tensors, meta = load_file(str(path), device=str(device)), json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise
    except (SafetensorError, OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointReadError(f"checkpoint {str(path)[:200]} cannot be read: {err}") from err
    if not isinstance(meta, dict):
        raise CheckpointReadError(f"checkpoint {path}: its metadata {meta_path.name} is not a JSON object")
    return tensors, meta


def load_bytes(data: bytes, meta_json: str, source: str, device: str | torch.device = "cpu") -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, metadata) of a checkpoint's content received whole (``source`` names it in
    errors): .safetensors bytes and the .json text; CheckpointReadError if it cannot be read."""
    try:
        tensors, meta = load_tensors(bytes(data)), json.loads(meta_json)
    except (SafetensorError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointReadError(f"checkpoint {source} cannot be read: {err}") from err
    if not isinstance(meta, dict):
        raise CheckpointReadError(f"checkpoint {source}: its metadata is not a JSON object")
    return {k: v.to(device) for k, v in tensors.items()}, meta


@contextmanager
def restoring(path: Path) -> Iterator[None]:
    """Around building or restoring from a checkpoint that was read: a missing key, a
    tensor of the wrong shape or a value of the wrong type becomes a CheckpointReadError
    naming the file, not a traceback."""
    try:
        yield
    except (KeyError, TypeError, AttributeError, RuntimeError) as err:
        raise CheckpointReadError(f"checkpoint {str(path)[:200]} is malformed: {type(err).__name__}: {str(err)[:300]}") from err


def check_compatible(meta: dict, algorithm: str | tuple[str, ...] | None, shape: dict) -> None:
    """CheckpointMismatchError saying what differs between a checkpoint and the target."""
    problems = []
    wanted = (algorithm,) if isinstance(algorithm, str) else algorithm
    if wanted is not None and meta.get("algorithm") not in wanted:
        problems.append(f"algorithm is {meta.get('algorithm')!r}, expected {' or '.join(map(repr, wanted))}")
    have = meta.get("network", {})
    for key in sorted(set(shape) | set(have)):
        if have.get(key) != shape.get(key):
            problems.append(f"network {key} is {have.get(key)!r} in the checkpoint, {shape.get(key)!r} here")
    if problems:
        raise CheckpointMismatchError("checkpoint does not fit: " + "; ".join(problems))


def training_checkpoints(folder: Path) -> list[Path]:
    """The training checkpoints (step_<N>.safetensors) in ``folder``, newest (highest N)
    first; actor.safetensors (weights for the nodes, no optimiser) is not one."""
    found = []
    for path in Path(folder).glob(f"step_*{SUFFIX}"):
        digits = path.stem.removeprefix("step_")
        if digits.isdigit():
            found.append((int(digits), path))
    return [path for _, path in sorted(found, reverse=True)]


def newest(folder: Path) -> Path | None:
    """The newest training checkpoint in ``folder`` (highest step), or None."""
    return next(iter(training_checkpoints(folder)), None)


def prune(folder: Path, keep: int) -> list[Path]:
    """Delete all but the ``keep`` newest training checkpoints of ``folder`` (0: keep all);
    the paths deleted."""
    old = training_checkpoints(folder)[keep:] if keep > 0 else []
    for path in old:
        path.with_suffix(".json").unlink(missing_ok=True)
        path.unlink(missing_ok=True)
    return old


def optimizer_tensors(optimizer: torch.optim.Optimizer, prefix: str) -> tuple[dict[str, torch.Tensor], list[dict]]:
    """An optimiser's state as flat tensors under ``prefix`` plus its param groups (JSON)."""
    state = optimizer.state_dict()
    tensors = {f"{prefix}{index}.{key}": value for index, slots in state["state"].items() for key, value in slots.items()}
    groups = [{k: v for k, v in group.items()} for group in state["param_groups"]]
    return tensors, groups


def load_optimizer(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], prefix: str, groups: list[dict]) -> None:
    """Restore what optimizer_tensors saved."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        if name.startswith(prefix):
            index, key = name[len(prefix) :].split(".", 1)
            state.setdefault(int(index), {})[key] = value
    optimizer.load_state_dict({"state": state, "param_groups": groups})
