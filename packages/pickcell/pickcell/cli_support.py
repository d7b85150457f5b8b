"""What the command line's graph commands share: one way to report a failed graph."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import typer

from pickcell import bringup


@contextmanager
def graph_errors(interrupted: str = "interrupted: the graph was shut down") -> Iterator[None]:
    """A dead node or a graph that did not come up: exit 1 with the reason; Ctrl-C: exit 130."""
    try:
        yield
    except bringup.GraphError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(1) from err
    except KeyboardInterrupt:
        typer.echo(interrupted, err=True)
        raise typer.Exit(130) from None
