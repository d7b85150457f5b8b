"""The options of `pickcell train`: those every learner shares, and the table of
`pickcell train dql|ursfo|bco`'s options from which their commands' signatures are made.

A default in brackets at the end of a help text is the learner config's or, [preset], one a
preset sets (tests/project/test_settings_sources.py checks both against their sources).
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated

import typer

from pickcell.cli.choices import (
    Critic,
    Exploration,
    Failure,
    ImageTransport,
    InverseFrom,
    Lambda2Schedule,
    Loss,
    Mask,
    Mode,
    Preset,
    StyleOn,
    WeightsTransport,
)
from pickcell.cli.support import OBS_SIZES, Discovery, DomainId, Restarts, WeightsKey

Device = Annotated[str, typer.Option(help="auto (CUDA when present), cpu or cuda.")]
Steps = Annotated[int, typer.Option(min=1, help="Training steps: updates (bc) or environment steps (dql, ursfo, bco).")]
Out = Annotated[Path, typer.Option(help="Folder for checkpoints, metrics.jsonl and TensorBoard events (resumes if it has any).")]
Width = Annotated[
    float,
    typer.Option(
        min=0.15, max=4.0, help="Q-map network width multiplier (1.0 = the paper's ResNet43-8s; narrower crashes oneDNN's CPU backward)."
    ),
]
CheckpointEvery = Annotated[int, typer.Option(min=1, help="Steps between checkpoints.")]
KeepCheckpoints = Annotated[int, typer.Option(min=0, help="Checkpoints kept in --out, the newest (0: every one).")]
InProcess = Annotated[bool, typer.Option("--in-process", help="Train on an in-process PickingCell, without ROS (default: the node graph).")]
LogDir = Annotated[Path, typer.Option(help="Graph runs: where each node's output goes.")]


def _opt(name: str, default: object, annotation: object) -> inspect.Parameter:
    """One option of a command, as typer reads it from a signature: ``annotation`` is
    ``Annotated[type, typer.Option(...)]``."""
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)


# `pickcell train dql|ursfo|bco`, in --help's order; None: the preset's or the config's value
RL_OPTIONS = (
    _opt(
        "preset",
        Preset.paper,
        Annotated[
            Preset, typer.Option(help="Learner configuration: paper (Table 3 + public code) or cpu (learns in 10^3 steps on 2 cores).")
        ],
    ),
    _opt("steps", 200_000, Steps),
    _opt("out", None, Out),  # runs/ALGORITHM: rl_parameters sets it
    _opt("mode", Mode.side, Annotated[Mode, typer.Option(help="Pick mode.")]),
    _opt(
        "failure",
        Failure.discard,
        Annotated[
            Failure,
            typer.Option(help="What a failed attempt does: discard (takes the last-generated parcel away: the paper's code) or keep."),
        ],
    ),
    _opt(
        "mask",
        Mask.none,
        Annotated[
            Mask,
            typer.Option(
                help="Pixels the policy may pick: none (every pixel) or workspace (those whose depth point lies in the workspace)."
            ),
        ],
    ),
    _opt("obs_size", None, Annotated[int | None, typer.Option(help="Observation side, px (a multiple of 8) [preset].", **OBS_SIZES)]),
    _opt("width", None, Annotated[float | None, typer.Option(help="Q-map network width multiplier [preset].", min=0.15, max=4.0)]),
    _opt("batch", None, Annotated[int | None, typer.Option(help="Transitions per update [16; bco: 8].", min=1)]),
    _opt("lr", None, Annotated[float | None, typer.Option(help="Adam learning rate of the Q-network [preset].", min=0.0)]),
    _opt("gamma", None, Annotated[float | None, typer.Option(help="Discount [preset].", min=0.0, max=1.0)]),
    _opt("tau", None, Annotated[float | None, typer.Option(help="Soft update of the target networks [0.02].", min=0.0, max=1.0)]),
    _opt("replay_size", None, Annotated[int | None, typer.Option(help="Transitions kept in replay [preset].", min=1)]),
    _opt("seed_steps", None, Annotated[int | None, typer.Option(help="Random picks before the first update [100].", min=0)]),
    _opt("update_every", None, Annotated[int | None, typer.Option(help="Environment steps per update [preset].", min=1)]),
    _opt(
        "critic", None, Annotated[Critic | None, typer.Option(help="clipped_double_q (public code) or double_dqn (van Hasselt) [preset].")]
    ),
    _opt("exploration", None, Annotated[Exploration | None, typer.Option(help="boltzmann (softmax of Q) or epsilon (-greedy) [preset].")]),
    _opt("temperature", None, Annotated[float | None, typer.Option(help="boltzmann: softmax(Q / temperature) [1.0].", min=1e-6)]),
    _opt("epsilon_start", None, Annotated[float | None, typer.Option(help="epsilon: after the seed steps [1.0].", min=0.0, max=1.0)]),
    _opt("epsilon_end", None, Annotated[float | None, typer.Option(help="epsilon: final value [0.05].", min=0.0, max=1.0)]),
    _opt("epsilon_decay_steps", None, Annotated[int | None, typer.Option(help="epsilon: steps over which it falls [preset].", min=0)]),
    _opt("loss", None, Annotated[Loss | None, typer.Option(help="TD loss: mse or huber [mse].")]),
    _opt(
        "cut_unchanged", None, Annotated[bool | None, typer.Option(help="No bootstrap through a step that left the image unchanged [no].")]
    ),
    _opt("augment", None, Annotated[bool | None, typer.Option(help="Random rigid rotation + shift of s, a, s' [no].")]),
    _opt(
        "expert_obs", None, Annotated[Path | None, typer.Option(help="ursfo, bco: folder of expert episode bags (only frames are read).")]
    ),
    _opt("expert_episodes", None, Annotated[int | None, typer.Option(help="ursfo, bco: use only the first N expert bags [all].", min=1)]),
    _opt(
        "inverse_from",
        None,
        Annotated[
            InverseFrom | None, typer.Option(help="bco: own transitions the inverse model learns from: success (f > 0) or all [success].")
        ],
    ),
    _opt(
        "relabel_every", None, Annotated[int | None, typer.Option(help="bco: updates between labellings of the expert pairs [50].", min=1)]
    ),
    _opt("policy_batch_size", None, Annotated[int | None, typer.Option(help="bco: expert pairs per policy update [4].", min=1)]),
    _opt("lambda1", 1.0, Annotated[float, typer.Option(help="ursfo: weight of the task reward f in r_tot.", min=0.0, max=100.0)]),
    _opt(
        "lambda2",
        Lambda2Schedule.v1,
        Annotated[Lambda2Schedule, typer.Option(help="ursfo: lambda2 schedule: v1 (0 -> peak), v2 (peak -> 0) or none.")],
    ),
    _opt("lambda2_peak", 2.0, Annotated[float, typer.Option(help="ursfo: the schedule's largest lambda2.", min=0.0, max=100.0)]),
    _opt(
        "style_on",
        StyleOn.all,
        Annotated[StyleOn, typer.Option(help="ursfo: transitions that earn the style term: all (the paper) or success (f > 0).")],
    ),
    _opt("lambda2_horizon", 180_000, Annotated[int, typer.Option(help="ursfo: steps over which lambda2 changes.", min=0)]),
    _opt("eval_every", 126, Annotated[int, typer.Option(help="--in-process: steps between greedy evaluations (0: none).", min=0)]),
    _opt("eval_scenes", 1, Annotated[int, typer.Option(help="--in-process: unseen scenes per evaluation.", min=1)]),
    _opt("first_seed", 0, Annotated[int, typer.Option(help="Seed of the first training episode.", min=0)]),
    _opt("seed", 0, Annotated[int, typer.Option(help="Seeds exploration, sampling and the initial weights.", min=0)]),
    _opt("checkpoint_every", 10_000, CheckpointEvery),
    _opt("keep_checkpoints", 0, KeepCheckpoints),
    _opt("device", "auto", Device),
    _opt("in_process", False, InProcess),
    _opt("cells", 1, Annotated[int, typer.Option(help="Graph runs: cells of this command to learn from (/cell_0 ...).", min=0, max=16)]),
    _opt(
        "remote_cells",
        0,
        Annotated[
            int, typer.Option(help="Graph runs: cells of `pickcell cells` (other hosts) to wait for; more may join.", min=0, max=256)
        ],
    ),
    _opt(
        "cells_wait",
        600.0,
        Annotated[
            float,
            typer.Option(
                help="Graph runs: how long to wait for the cells asked for (later: any cell) before exiting, s.", min=1.0, max=86400.0
            ),
        ],
    ),
    _opt("domain_id", None, DomainId),
    _opt("discovery", "localhost", Discovery),
    _opt("restarts", 3, Restarts),
    _opt(
        "weights_transport",
        None,
        Annotated[
            WeightsTransport | None,
            typer.Option(
                help="Graph runs: how policy nodes get the weights: path (a file here) or data (over DDS) [path; data if --remote-cells]."
            ),
        ],
    ),
    _opt("weights_key", None, WeightsKey),
    _opt(
        "image_transport",
        ImageTransport.raw,
        Annotated[
            ImageTransport,
            typer.Option(help="Graph runs: frames from the cells raw, or PNG (lossless; their cameras' --compressed): for slow links."),
        ],
    ),
    _opt("log_dir", Path("runs/train-logs"), LogDir),
)


def rl_parameters(algorithm: str) -> list[inspect.Parameter]:
    """The parameters of `pickcell train ALGORITHM` (dql, ursfo or bco): RL_OPTIONS, with
    --out's default runs/ALGORITHM."""
    return [p.replace(default=Path(f"runs/{algorithm}")) if p.name == "out" else p for p in RL_OPTIONS]
