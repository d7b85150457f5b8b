"""The pickcell command line: runs the cell in-process (and, later, the node graph)."""

from __future__ import annotations

import enum
import json
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help="pickcell: learning sequential picking from pixels.")


class Policy(enum.StrEnum):
    """Pick policies that run without a checkpoint."""

    expert = "expert"
    random = "random"


class Mode(enum.StrEnum):
    """Pick modes of the paper."""

    side = "side"
    side_top = "side_top"


class RenderPath(enum.StrEnum):
    """Camera render paths (they agree; fast renders only the crop)."""

    fast = "fast"
    full = "full"


@app.callback()
def _root() -> None:
    """pickcell: learning sequential picking from pixels."""


@app.command()
def episode(
    policy: Annotated[Policy, typer.Option(help="Who chooses the picks.")] = Policy.expert,
    seed: Annotated[int, typer.Option(min=0, help="Episode seed: fixes the wall (colours, offsets) and so the episode.")] = 0,
    mode: Annotated[Mode, typer.Option(help="side: side picks only; side_top: top picks below z = 0.5 m.")] = Mode.side,
    obs_size: Annotated[int, typer.Option("--obs-size", min=16, max=1024, help="Observation side in pixels.")] = 160,
    render_path: Annotated[RenderPath, typer.Option(help="Camera render path.")] = RenderPath.fast,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a summary line.")] = False,
    save_frames: Annotated[Path | None, typer.Option(help="Write the first and last camera frame as PNG files here.")] = None,
) -> None:
    """Run one 42-attempt episode in-process and print its summary."""
    import cv2

    from pickcell_core.episode import run_episode
    from pickcell_core.sim.cell import PickingCell

    frames = {}  # first and last

    def keep(frame) -> None:
        frames.setdefault("first", frame)
        frames["last"] = frame

    cell = PickingCell(obs_size, render_path.value)
    try:
        summary = run_episode(cell, policy.value, seed, mode.value, on_frame=keep if save_frames else None)
    finally:
        cell.close()
    if save_frames:
        save_frames.mkdir(parents=True, exist_ok=True)
        for name, frame in frames.items():
            path = save_frames / f"{name}.png"
            cv2.imwrite(str(path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
            summary.setdefault("frames", []).append(str(path))
    if as_json:
        typer.echo(json.dumps(summary))
        return
    outcomes = ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v)
    typer.echo(
        f"{policy.value} policy, seed {seed}, mode {mode.value}: picked {summary['picked']} of 42 parcels "
        f"in {summary['attempts']} attempts ({outcomes}); return {summary['return']:.3f}; "
        f"{summary['wall_s']:.2f} s wall, {summary['sim_steps_per_pick']:.0f} sim steps per pick"
    )
    for path in summary.get("frames", []):
        typer.echo(f"wrote {path}")


def main() -> None:
    """Console-script entry point."""
    app()
