"""What the command line's graph commands share: the --domain-id, --discovery, --restarts and
--weights-key options, the domain's default, one way to report a failed graph."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from pickcell_core.sim.constants import MAX_OBS_SIZE_PX, MIN_OBS_SIZE_PX

OBS_SIZES = {"min": MIN_OBS_SIZE_PX, "max": MAX_OBS_SIZE_PX}  # typer.Option(**OBS_SIZES): the sides a camera renders

DomainId = Annotated[
    int | None,
    typer.Option(
        min=0, max=232, help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID if set, else one with no other node on it, checked)."
    ),
]

DISCOVERY_HELP = (
    "How nodes find each other: localhost (this host only, the default), subnet (multicast on the local networks), "
    "peers:HOST,HOST (static peers and this host), server:HOST:PORT (a Fast DDS discovery server: pickcell discovery-server). "
    "The same on every host of a graph, with the same --domain-id."
)


def _discovery(spec: str) -> str:
    from pickcell.graph import processes

    try:
        processes.discovery_variables(spec)
    except ValueError as err:
        raise typer.BadParameter(str(err)) from err
    return spec


Discovery = Annotated[str, typer.Option(callback=_discovery, help=DISCOVERY_HELP)]

Restarts = Annotated[
    int,
    typer.Option(
        min=0,
        help="A cell node that dies is started again this many times (after 1, 2, 4 ... s; its episode starts over); 0: it ends the run.",
    ),
]


def _weights_key(path: Path | None) -> Path | None:
    from pickcell.weights import read_key

    if path is None:
        return None
    try:
        read_key(path)
    except ValueError as err:
        raise typer.BadParameter(str(err)) from err
    return path.resolve()


WeightsKey = Annotated[
    Path | None,
    typer.Option(
        callback=_weights_key,
        help="Weights over DDS: a file (private, 16+ bytes) of a key shared by the trainer and the cells, which sign weights "
        "with it (HMAC-SHA256) and load only weights signed with it; the same file on every host.",
    ),
]


def graph_domain(requested: int | None, discovery: str = "localhost") -> int:
    """The domain a command's graph runs on, printed (stderr) with how it was chosen. A graph
    that reaches beyond this host needs it given (every host must use the same): exit 2."""
    import os

    from pickcell.graph import processes

    if discovery != "localhost" and requested is None and not os.environ.get("ROS_DOMAIN_ID", "").isdigit():
        typer.echo(f"error: --discovery {discovery} needs --domain-id (or ROS_DOMAIN_ID): the same on every host", err=True)
        raise typer.Exit(2)
    with graph_errors():
        domain, how = processes.choose_domain(requested)
    typer.echo(f"ROS domain {domain} ({how})", err=True)
    return domain


@contextmanager
def graph_errors(interrupted: str = "interrupted: the graph was shut down") -> Iterator[None]:
    """A dead node or a graph that did not come up: exit 1 with the reason; Ctrl-C: exit 130."""
    from pickcell.graph import processes

    try:
        yield
    except processes.GraphError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(1) from err
    except KeyboardInterrupt:
        typer.echo(interrupted, err=True)
        raise typer.Exit(130) from None


def _refuse(message: str, err: Exception | None = None) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2) from err


def writable_folder(path: Path, option: str = "--out") -> Path:
    """``path``, made if missing, once a file could be written (and removed) in it: a command
    checks its output folder so before any work starts. Else exit 2 with one line why (a file
    in its place, a read-only file system, no permission ...)."""
    import os
    import tempfile

    if path.exists() and not path.is_dir():
        _refuse(f"{option} {path} is a file, not a folder: give a folder (it is made if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".pickcell-write-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        _refuse(f"{option} {path} cannot be written: {err.strerror or err}", err)
    return path


def usable_checkpoint(path: Path, obs_size: int, option: str = "--checkpoint") -> dict:
    """The checked metadata of the policy checkpoint ``path`` (its sidecar, no tensor read),
    once it is a bc/dql/ursfo/bco one trained on ``obs_size`` px frames; else exit 2 with one
    line why, before any node is started."""
    from pickcell_core.learning import checkpoint
    from pickcell_core.learning.policy import ALGORITHMS

    try:
        meta = checkpoint.read_meta(path)
    except (FileNotFoundError, ValueError) as err:
        _refuse(f"{option}: {err}", err)
    if meta["algorithm"] not in ALGORITHMS:
        _refuse(f"{option} {path}: its algorithm is {meta['algorithm']!r}, not one of {', '.join(ALGORITHMS)}")
    if meta.get("obs_size", obs_size) != obs_size:
        _refuse(f"{option} {path} was trained on {meta['obs_size']} px frames, the cameras here give {obs_size} px")
    return meta
