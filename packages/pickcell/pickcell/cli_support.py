"""What the command line's graph commands share: the --domain-id, --discovery and --restarts
options, the domain's default, one way to report a failed graph."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import typer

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
    from pickcell import processes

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


def graph_domain(requested: int | None, discovery: str = "localhost") -> int:
    """The domain a command's graph runs on, printed (stderr) with how it was chosen. A graph
    that reaches beyond this host needs it given (every host must use the same): exit 2."""
    import os

    from pickcell import processes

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
    from pickcell import processes

    try:
        yield
    except processes.GraphError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(1) from err
    except KeyboardInterrupt:
        typer.echo(interrupted, err=True)
        raise typer.Exit(130) from None
