"""Checkpoints: safetensors tensors + a JSON sidecar of metadata, written atomically.

``<name>.safetensors`` holds the tensors (network weights, optimiser state, under
prefixes such as ``qnet.`` and ``optim.qnet.``); ``<name>.json`` holds what they are:
algorithm, step, config, network shape and anything the trainer needs to resume. Both
are written to a temporary file and renamed, the tensors first, so a reader never sees
a half-written pair: tensors through safetensors, the rest as JSON; no Python objects are deserialised.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import load_file, save_file

from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX
from pickcell_core.task import DEFAULT_FAILURE, FAILURE_RULES

SUFFIX = ".safetensors"
OBS_SIZES = range(16, 1025)  # the observation sides a checkpoint can be trained on (the command line's --obs-size)
HEADER_MAX_BYTES = 100 * 2**20  # safetensors' own limit on its JSON header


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
    return tensors, check_meta(meta, str(meta_path))


def read_meta(path: Path) -> dict:
    """The checked metadata (``check_meta``) of a checkpoint, from its .json sidecar alone (no
    tensor is read): what a command checks before it starts any work. FileNotFoundError naming
    what is missing, CheckpointReadError for a file that cannot be read or a bad field."""
    path = Path(path)
    path = path if path.suffix == SUFFIX else path.with_suffix(SUFFIX)
    meta_path = path.with_suffix(".json")
    for p in (path, meta_path):
        if not p.is_file():
            raise FileNotFoundError(f"checkpoint file {str(p)[:200]} does not exist")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointReadError(f"checkpoint {str(path)[:200]} cannot be read: {err}") from err
    if not isinstance(meta, dict):
        raise CheckpointReadError(f"checkpoint {path}: its metadata {meta_path.name} is not a JSON object")
    return check_meta(meta, str(meta_path))


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_meta(meta: dict, source: str) -> dict:
    """``meta`` if the fields its readers use have the types and ranges a trainer writes: an
    algorithm name, a step >= 0, an obs_size of OBS_SIZES px, a failure rule, the seeds used
    (integers >= 0), a network of a positive finite width and >= 1 input channels (absent
    optional fields are fine). Else CheckpointReadError naming ``source`` and the field: a
    sidecar edited by hand or written by another program is refused on read, not used."""
    network = meta.get("network", {})
    shape = network if isinstance(network, dict) else {}  # (a network that is no object fails first)
    width, channels = shape.get("width", 1.0), shape.get("in_channels", 3)
    seeds, size = meta.get("seeds_used", []), meta.get("obs_size", DEFAULT_OBS_SIZE_PX)
    checks = (
        ("algorithm", isinstance(meta.get("algorithm"), str) and 0 < len(meta["algorithm"]) <= 40, "a name"),
        ("step", _is_int(meta.get("step", 0)) and meta.get("step", 0) >= 0, "an integer >= 0"),
        ("obs_size", _is_int(size) and size in OBS_SIZES, f"an integer {OBS_SIZES[0]}..{OBS_SIZES[-1]}"),
        ("failure", meta.get("failure", DEFAULT_FAILURE) in FAILURE_RULES, " or ".join(FAILURE_RULES)),
        ("seeds_used", isinstance(seeds, list) and all(_is_int(s) and s >= 0 for s in seeds), "a list of integers >= 0"),
        ("network", isinstance(network, dict), "an object"),
        ("network.width", isinstance(width, int | float) and not isinstance(width, bool) and 0 < width < math.inf, "a positive number"),
        ("network.in_channels", _is_int(channels) and channels >= 1, "an integer >= 1"),
    )
    for name, good, wanted in checks:
        if not good:
            value = shape.get(name.removeprefix("network.")) if name.startswith("network.") else meta.get(name)
            raise CheckpointReadError(f"checkpoint metadata {source[:200]}: {name} is {json.dumps(value)[:60]}, not {wanted}")
    return meta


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


def read_header(data: bytes, source: str) -> tuple[dict[str, dict], int]:
    """The tensor entries (dtype, shape, data_offsets) of the header at the start of a
    .safetensors content, read without loading a tensor, and the content's length that the
    header implies; CheckpointReadError if ``data`` does not start with a whole header."""
    size = int.from_bytes(data[:8], "little") if len(data) >= 8 else -1
    if not 0 < size <= min(len(data) - 8, HEADER_MAX_BYTES):
        raise CheckpointReadError(f"checkpoint {source}: no safetensors header in its first {len(data)} bytes")
    try:
        header = json.loads(bytes(data[8 : 8 + size]))
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        raise CheckpointReadError(f"checkpoint {source}: its safetensors header is not JSON: {str(err)[:200]}") from err
    entries = {k: v for k, v in header.items() if k != "__metadata__"} if isinstance(header, dict) else None
    if entries is None or not all(isinstance(v, dict) for v in entries.values()):
        raise CheckpointReadError(f"checkpoint {source}: its safetensors header is not an object of tensor entries")
    ends = [v.get("data_offsets") for v in entries.values()]
    if not all(isinstance(e, list) and len(e) == 2 and all(isinstance(x, int) and x >= 0 for x in e) for e in ends):
        raise CheckpointReadError(f"checkpoint {source}: a tensor of its safetensors header has no data_offsets")
    return entries, 8 + size + max((e[1] for e in ends), default=0)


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
