"""`pickcell train bc|dql|ursfo` and `pickcell eval`: learning and evaluating pick policies.

Training runs through the node graph by default: the trainer node, and for dql/ursfo
``--cells`` cells (executor, camera, reward, policy) plus the discriminator (ursfo), as
separate processes; ``--in-process`` runs the same algorithm on an in-process PickingCell
without ROS. Defaults are the paper's values (Table 3), as in params/. Checkpoints go to
``--out`` as ``step_<N>.safetensors`` + ``.json``; a run started again on the same folder
resumes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from pickcell.choices import Mode

train_app = typer.Typer(no_args_is_help=True, help="Train a pick policy: bc, dql or ursfo.")

Device = Annotated[str, typer.Option(help="auto (CUDA when present), cpu or cuda.")]
Steps = Annotated[int, typer.Option(min=1, help="Training steps: updates (bc) or environment steps (dql, ursfo).")]
Out = Annotated[Path, typer.Option(help="Folder for checkpoints, metrics.jsonl and TensorBoard events (resumes if it has any).")]
Width = Annotated[
    float,
    typer.Option(
        min=0.15, max=4.0, help="Q-map network width multiplier (1.0 = the paper's ResNet43-8s; narrower crashes oneDNN's CPU backward)."
    ),
]
CheckpointEvery = Annotated[int, typer.Option(min=1, help="Steps between checkpoints.")]
InProcess = Annotated[bool, typer.Option("--in-process", help="Train on an in-process PickingCell, without ROS (default: the node graph).")]
LogDir = Annotated[Path, typer.Option(help="Graph runs: where each node's output goes.")]


def _through_graph(algorithm: str, params: dict, out: Path, cells: int, obs_size: int, log_dir: Path) -> None:
    """Run the trainer node with ``params`` over ``cells`` cells; exit with its code."""
    import os

    from pickcell import bringup
    from pickcell.cli_support import graph_errors
    from pickcell_core.learning import checkpoint

    def value(v) -> str:
        return ("true" if v else "false") if isinstance(v, bool) else str(v)

    args = [a for k, v in params.items() for a in ("-p", f"{k}:={value(v)}")]
    size = ["-p", f"obs_size:={obs_size}"]
    domain = int(os.environ.get("ROS_DOMAIN_ID", 0)) or 1 + os.getpid() % 100
    graph = bringup.Graph(cells=cells, actor="policy", domain_id=domain, log_dir=log_dir)
    graph.node_args = {"camera": size, "executor": size, "policy": list(size)}
    if algorithm == "ursfo":
        graph.node_args["reward"] = ["-p", "use_discriminator:=true"]
    with graph_errors("interrupted: the graph was shut down (the run resumes from its newest checkpoint)"):
        code = bringup.train(graph, args, out, discriminator=algorithm == "ursfo")
    if code != 0:
        typer.echo(f"error: the trainer exited with code {code} (its log: {log_dir / 'trainer.log'})", err=True)
        raise typer.Exit(code)
    typer.echo(f"trained {algorithm} through the node graph: {checkpoint.newest(out)}")


def _fail(err: Exception) -> None:
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(2) from err


@train_app.command("bc")
def train_bc(
    demos: Annotated[Path, typer.Option(help="Folder of expert episode bags (pickcell record-expert --out).")],
    steps: Steps = 1000,
    out: Out = Path("runs/bc"),
    batch: Annotated[int, typer.Option(min=1, help="Demonstrations per update (paper: 1).")] = 1,
    lr: Annotated[float, typer.Option(min=0.0, help="Adam learning rate.")] = 1e-4,
    width: Width = 1.0,
    augment: Annotated[bool, typer.Option(help="Random rigid rotation + shift of image and pixel.")] = False,
    max_demos: Annotated[int | None, typer.Option(min=1, help="Use only the first N episode bags.")] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seeds sampling and the initial weights.")] = 0,
    checkpoint_every: CheckpointEvery = 1000,
    device: Device = "auto",
    in_process: InProcess = False,
    log_dir: LogDir = Path("runs/train-logs"),
) -> None:
    """Behavioural cloning from demonstration bags."""
    if not in_process:
        params = {"algorithm": "bc", "demos": demos.resolve(), "steps": steps, "out_dir": out.resolve(), "batch_size": batch, "lr": lr}
        params |= {"width": width, "augment": augment, "max_demos": max_demos or 0, "seed": seed}
        _through_graph("bc", params | {"checkpoint_every": checkpoint_every, "device": device}, out, 0, 160, log_dir)
        return
    from pickcell_core.data.demos import demonstrations, episode_seeds
    from pickcell_core.learning.bc import BC, BCConfig
    from pickcell_core.learning.device import resolve_device, seed_everything

    try:
        data = demonstrations(demos, max_demos)
        seed_everything(seed)
        learner = BC(BCConfig(lr=lr, batch_size=batch, width=width, augment=augment, seed=seed), resolve_device(device))
        from pickcell_core.learning.train import train_bc as run

        path = run(learner, data, steps, out, checkpoint_every, episode_seeds(demos, max_demos))
    except (FileNotFoundError, ValueError) as err:
        _fail(err)
    typer.echo(f"trained bc on {len(data)} picks of {data.episodes} episodes for {steps} steps: {path}")


def _train_rl(algorithm: str, options: dict, expert_obs: Path | None, rl: dict) -> None:
    from pickcell_core.learning.device import resolve_device, seed_everything
    from pickcell_core.learning.train import make_rl_learner, train_rl

    try:
        seed_everything(options["seed"])
        learner = make_rl_learner(algorithm, options, rl["obs_size"], resolve_device(rl.pop("device")), expert_obs)
        path = train_rl(learner, **rl)
    except (FileNotFoundError, ValueError) as err:
        _fail(err)
    typer.echo(f"trained {algorithm} for {learner.step} environment steps: {path}")


def _rl_command(algorithm: str):
    def command(
        steps: Steps = 200_000,
        out: Out = Path(f"runs/{algorithm}"),
        mode: Annotated[Mode, typer.Option(help="Pick mode.")] = Mode.side,
        obs_size: Annotated[int, typer.Option(min=16, max=512, help="Observation side, px (a multiple of 8).")] = 160,
        width: Width = 1.0,
        batch: Annotated[int, typer.Option(min=1, help="Transitions per update.")] = 16,
        lr: Annotated[float, typer.Option(min=0.0, help="Adam learning rate of the Q-network.")] = 1e-4,
        gamma: Annotated[float, typer.Option(min=0.0, max=1.0, help="Discount.")] = 0.99,
        tau: Annotated[float, typer.Option(min=0.0, max=1.0, help="Soft update of the target network.")] = 0.02,
        replay_size: Annotated[int, typer.Option(min=1, help="Transitions kept in replay.")] = 200_000,
        seed_steps: Annotated[int, typer.Option(min=0, help="Random picks before the first update.")] = 100,
        update_every: Annotated[int, typer.Option(min=1, help="Environment steps per update.")] = 2,
        epsilon_start: Annotated[float, typer.Option(min=0.0, max=1.0, help="Epsilon-greedy after the seed steps.")] = 1.0,
        epsilon_end: Annotated[float, typer.Option(min=0.0, max=1.0, help="Final epsilon.")] = 0.05,
        epsilon_decay_steps: Annotated[int, typer.Option(min=0, help="Steps over which epsilon falls linearly.")] = 20_000,
        augment: Annotated[bool, typer.Option(help="Random rigid rotation + shift of s, a, s'.")] = False,
        expert_obs: Annotated[Path | None, typer.Option(help="ursfo: folder of expert episode bags (only frames are read).")] = None,
        lambda2: Annotated[str, typer.Option(help="ursfo: lambda2 schedule v1 (0 -> 2) or v2 (2 -> 0).")] = "v1",
        lambda2_horizon: Annotated[int, typer.Option(min=0, help="ursfo: steps over which lambda2 changes.")] = 180_000,
        eval_every: Annotated[int, typer.Option(min=0, help="--in-process: steps between greedy evaluations (0: none).")] = 126,
        eval_scenes: Annotated[int, typer.Option(min=1, help="--in-process: unseen scenes per evaluation.")] = 1,
        first_seed: Annotated[int, typer.Option(min=0, help="Seed of the first training episode.")] = 0,
        seed: Annotated[int, typer.Option(min=0, help="Seeds exploration, sampling and the initial weights.")] = 0,
        checkpoint_every: CheckpointEvery = 10_000,
        device: Device = "auto",
        in_process: InProcess = False,
        cells: Annotated[int, typer.Option(min=1, max=16, help="Graph runs: cells to learn from.")] = 1,
        log_dir: LogDir = Path("runs/train-logs"),
    ) -> None:
        options = {
            "lr": lr,
            "gamma": gamma,
            "tau": tau,
            "batch_size": batch,
            "replay_size": replay_size,
            "seed_steps": seed_steps,
            "update_every": update_every,
            "epsilon_start": epsilon_start,
            "epsilon_end": epsilon_end,
            "epsilon_decay_steps": epsilon_decay_steps,
            "width": width,
            "augment": augment,
            "seed": seed,
        }
        if algorithm == "ursfo":
            options |= {"lambda2_schedule": lambda2, "lambda2_horizon_steps": lambda2_horizon}
        if not in_process:
            params = options | {"algorithm": algorithm, "steps": steps, "out_dir": out.resolve(), "checkpoint_every": checkpoint_every}
            params |= {"mode": mode.value, "obs_size": obs_size, "first_seed": first_seed, "device": device, "cells": cells}
            if expert_obs is not None:
                params["expert_obs"] = expert_obs.resolve()
            _through_graph(algorithm, params, out, cells, obs_size, log_dir)
            return
        rl = {
            "steps": steps,
            "out_dir": out,
            "checkpoint_every": checkpoint_every,
            "mode": mode.value,
            "obs_size": obs_size,
            "first_seed": first_seed,
            "eval_every": eval_every,
            "eval_scenes": eval_scenes,
            "device": device,
        }
        _train_rl(algorithm, options, expert_obs, rl)

    command.__doc__ = {
        "dql": "Double DQN on the task reward.",
        "ursfo": "Double DQN on the task reward plus URSfO's style reward from expert observations.",
    }[algorithm]
    return command


train_app.command("dql")(_rl_command("dql"))
train_app.command("ursfo")(_rl_command("ursfo"))


def evaluate(
    checkpoint: Annotated[Path, typer.Option(help="A .safetensors checkpoint of bc, dql or ursfo.")],
    scenes: Annotated[int, typer.Option(min=1, help="Unseen scenes (episodes) to run.")] = 10,
    first_seed: Annotated[int | None, typer.Option(min=0, help="Seed of the first scene (default: the evaluation range).")] = None,
    mode: Annotated[Mode, typer.Option(help="Pick mode.")] = Mode.side,
    device: Device = "auto",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Greedy evaluation on unseen scenes: % of parcels picked, per scene and in total."""
    from tqdm import tqdm

    from pickcell_core.learning.device import resolve_device
    from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, check_unseen
    from pickcell_core.learning.evaluate import evaluate as run
    from pickcell_core.learning.policy import QMapPolicy

    try:
        policy = QMapPolicy.from_checkpoint(checkpoint, resolve_device(device))
        first = EVAL_FIRST_SEED if first_seed is None else first_seed
        check_unseen(range(first, first + scenes), policy.meta.get("seeds_used", []))
        obs_size = int(policy.meta.get("obs_size", 160))
        with tqdm(total=scenes, unit="scene", desc="eval") as bar:
            result = run(policy.act, scenes, first, mode.value, obs_size, on_scene=lambda row: bar.update())
    except (FileNotFoundError, ValueError) as err:
        _fail(err)
    result |= {"checkpoint": str(checkpoint), "algorithm": policy.meta.get("algorithm"), "step": policy.meta.get("step")}
    if as_json:
        typer.echo(json.dumps(result))
        return
    per = " ".join(str(s["picked"]) for s in result["per_scene"])
    typer.echo(f"{result['percent_picked']:.1f} % picked ({result['picked']} of {result['parcels']}); per scene: {per}")
