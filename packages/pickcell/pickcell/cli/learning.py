"""`pickcell train bc|dql|ursfo|bco` and `pickcell eval`: learning and evaluating pick policies.

Training runs through the node graph by default: the trainer node, and for dql/ursfo/bco
``--cells`` cells (executor, camera, reward, policy) plus the discriminator (ursfo), as
separate processes; ``--in-process`` runs the same algorithm on an in-process PickingCell
without ROS. Defaults are the paper's values (Table 3), as in params/. Checkpoints go to
``--out`` as ``step_<N>.safetensors`` + ``.json``; a run started again on the same folder
resumes.
"""

from __future__ import annotations

import enum
import json
from dataclasses import fields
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
    WeightsTransport,
)
from pickcell.cli.support import OBS_SIZES, Discovery, DomainId, Restarts, WeightsKey
from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX

train_app = typer.Typer(no_args_is_help=True, help="Train a pick policy: bc, dql, ursfo or bco.")
# the options only one kind of learner takes: any other refuses them
BCO_ONLY = ("inverse_from", "relabel_every", "policy_batch_size")
DQL_ONLY = ("gamma", "tau", "critic", "exploration", "temperature", "loss", "cut_unchanged", "augment")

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
MaskOpt = Annotated[
    Mask, typer.Option(help="Pixels the policy may pick: none (every pixel) or workspace (those whose depth point lies in the workspace).")
]
FailureOpt = Annotated[
    Failure, typer.Option(help="What a failed attempt does: discard (takes the last-generated parcel away: the paper's code) or keep.")
]


def _through_graph(
    algorithm: str,
    params: dict,
    out: Path,
    cells: int,
    obs_size: int,
    log_dir: Path,
    domain_id: int | None,
    failure: str = "discard",
    restarts: int = 0,
    discovery: str = "localhost",
) -> None:
    """Run the trainer node with ``params`` over ``cells`` cells of its own (a cell node that
    dies is started again up to ``restarts`` times) and those of other commands that join
    (params' remote_cells), discovering as ``discovery`` says; exit with the trainer's code."""
    from pickcell.cli.support import graph_domain, graph_errors
    from pickcell.graph import bringup, processes
    from pickcell_core.learning import checkpoint

    def value(v) -> str:
        return ("true" if v else "false") if isinstance(v, bool) else str(v)

    args = [a for k, v in params.items() for a in ("-p", f"{k}:={value(v)}")]
    domain = graph_domain(domain_id, discovery)
    graph = processes.Graph(cells=cells, actor="policy", domain_id=domain, log_dir=log_dir, restarts=restarts, discovery=discovery)
    compressed = params.get("image_transport") == "compressed"
    mask = params.get("mask", "none")
    graph.node_args = bringup.training_cell_args(obs_size, failure, algorithm == "ursfo", compressed, mask)
    if params.get("weights_key"):  # this command's cells check the weights it signs
        graph.node_args["policy"] += ["-p", f"weights_key:={params['weights_key']}"]
    if params.get("remote_cells"):
        typer.echo(f"waiting for {params['remote_cells']} cells of other commands on ROS domain {domain} (pickcell cells)", err=True)
    with graph_errors("interrupted: the graph was shut down (the run resumes from its newest checkpoint)"):
        code = bringup.train(graph, args, out, discriminator=algorithm == "ursfo")
    if code != 0:
        typer.echo(f"error: the trainer exited with code {code} (its log: {log_dir / 'trainer.log'})", err=True)
        raise typer.Exit(code)
    typer.echo(f"trained {algorithm} through the node graph: {checkpoint.newest(out)}")


def _fail(err: Exception) -> None:
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(2) from err


def _check_out(out: Path, algorithm: str) -> None:
    """Before any work: exit 2 with one line unless ``out`` is a folder this command can write
    (made if missing) whose training checkpoints, if any, are ``algorithm``'s (those that
    cannot be read are left to the resume, which skips them naming them)."""
    from pickcell.cli.support import writable_folder
    from pickcell_core.learning import checkpoint

    writable_folder(out, "--out")
    for path in checkpoint.training_checkpoints(out):
        try:
            found = checkpoint.read_meta(path)["algorithm"]
        except (FileNotFoundError, ValueError):
            continue
        if found != algorithm:
            _fail(ValueError(f"--out {out} holds {found!r} checkpoints ({path.name}): a {algorithm} run resumes only its own"))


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
    keep_checkpoints: KeepCheckpoints = 0,
    device: Device = "auto",
    in_process: InProcess = False,
    domain_id: DomainId = None,
    log_dir: LogDir = Path("runs/train-logs"),
) -> None:
    """Behavioural cloning from demonstration bags."""
    _check_out(out, "bc")
    if not in_process:
        params = {"algorithm": "bc", "demos": demos.resolve(), "steps": steps, "out_dir": out.resolve(), "batch_size": batch, "lr": lr}
        params |= {"width": width, "augment": augment, "max_demos": max_demos or 0, "seed": seed}
        params |= {"checkpoint_every": checkpoint_every, "keep_checkpoints": keep_checkpoints, "device": device}
        _through_graph("bc", params, out, 0, DEFAULT_OBS_SIZE_PX, log_dir, domain_id)
        return
    from pickcell_core.data.demos import demonstrations, episode_seeds
    from pickcell_core.learning.bc import BC, BCConfig
    from pickcell_core.learning.device import resolve_device, seed_everything

    try:
        data = demonstrations(demos, max_demos)
        seed_everything(seed)
        learner = BC(BCConfig(lr=lr, batch_size=batch, width=width, augment=augment, seed=seed), resolve_device(device))
        from pickcell_core.learning.train import train_bc as run

        path = run(learner, data, steps, out, checkpoint_every, episode_seeds(demos, max_demos), keep_checkpoints=keep_checkpoints)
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
        preset: Annotated[
            Preset, typer.Option(help="Learner configuration: paper (Table 3 + public code) or cpu (learns in 10^3 steps on 2 cores).")
        ] = Preset.paper,
        steps: Steps = 200_000,
        out: Out = Path(f"runs/{algorithm}"),
        mode: Annotated[Mode, typer.Option(help="Pick mode.")] = Mode.side,
        failure: FailureOpt = Failure.discard,
        mask: MaskOpt = Mask.none,
        obs_size: Annotated[int | None, typer.Option(**OBS_SIZES, help="Observation side, px (a multiple of 8) [preset].")] = None,
        width: Annotated[float | None, typer.Option(min=0.15, max=4.0, help="Q-map network width multiplier [preset].")] = None,
        batch: Annotated[int | None, typer.Option(min=1, help="Transitions per update [16; bco: 8].")] = None,
        lr: Annotated[float | None, typer.Option(min=0.0, help="Adam learning rate of the Q-network [preset].")] = None,
        gamma: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="Discount [preset].")] = None,
        tau: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="Soft update of the target networks [0.02].")] = None,
        replay_size: Annotated[int | None, typer.Option(min=1, help="Transitions kept in replay [preset].")] = None,
        seed_steps: Annotated[int | None, typer.Option(min=0, help="Random picks before the first update [100].")] = None,
        update_every: Annotated[int | None, typer.Option(min=1, help="Environment steps per update [preset].")] = None,
        critic: Annotated[Critic | None, typer.Option(help="clipped_double_q (public code) or double_dqn (van Hasselt) [preset].")] = None,
        exploration: Annotated[Exploration | None, typer.Option(help="boltzmann (softmax of Q) or epsilon (-greedy) [preset].")] = None,
        temperature: Annotated[float | None, typer.Option(min=1e-6, help="boltzmann: softmax(Q / temperature) [1.0].")] = None,
        epsilon_start: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="epsilon: after the seed steps [1.0].")] = None,
        epsilon_end: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="epsilon: final value [0.05].")] = None,
        epsilon_decay_steps: Annotated[int | None, typer.Option(min=0, help="epsilon: steps over which it falls [preset].")] = None,
        loss: Annotated[Loss | None, typer.Option(help="TD loss: mse or huber [mse].")] = None,
        cut_unchanged: Annotated[bool | None, typer.Option(help="No bootstrap through a step that left the image unchanged [no].")] = None,
        augment: Annotated[bool | None, typer.Option(help="Random rigid rotation + shift of s, a, s' [no].")] = None,
        expert_obs: Annotated[Path | None, typer.Option(help="ursfo, bco: folder of expert episode bags (only frames are read).")] = None,
        expert_episodes: Annotated[int | None, typer.Option(min=1, help="ursfo, bco: use only the first N expert bags [all].")] = None,
        inverse_from: Annotated[
            InverseFrom | None, typer.Option(help="bco: own transitions the inverse model learns from: success (f > 0) or all [success].")
        ] = None,
        relabel_every: Annotated[int | None, typer.Option(min=1, help="bco: updates between labellings of the expert pairs [50].")] = None,
        policy_batch_size: Annotated[int | None, typer.Option(min=1, help="bco: expert pairs per policy update [4].")] = None,
        lambda1: Annotated[float, typer.Option(min=0.0, max=100.0, help="ursfo: weight of the task reward f in r_tot.")] = 1.0,
        lambda2: Annotated[
            Lambda2Schedule, typer.Option(help="ursfo: lambda2 schedule: v1 (0 -> peak), v2 (peak -> 0) or none.")
        ] = Lambda2Schedule.v1,
        lambda2_peak: Annotated[float, typer.Option(min=0.0, max=100.0, help="ursfo: the schedule's largest lambda2.")] = 2.0,
        lambda2_horizon: Annotated[int, typer.Option(min=0, help="ursfo: steps over which lambda2 changes.")] = 180_000,
        eval_every: Annotated[int, typer.Option(min=0, help="--in-process: steps between greedy evaluations (0: none).")] = 126,
        eval_scenes: Annotated[int, typer.Option(min=1, help="--in-process: unseen scenes per evaluation.")] = 1,
        first_seed: Annotated[int, typer.Option(min=0, help="Seed of the first training episode.")] = 0,
        seed: Annotated[int, typer.Option(min=0, help="Seeds exploration, sampling and the initial weights.")] = 0,
        checkpoint_every: CheckpointEvery = 10_000,
        keep_checkpoints: KeepCheckpoints = 0,
        device: Device = "auto",
        in_process: InProcess = False,
        cells: Annotated[int, typer.Option(min=0, max=16, help="Graph runs: cells of this command to learn from (/cell_0 ...).")] = 1,
        remote_cells: Annotated[
            int, typer.Option(min=0, max=256, help="Graph runs: cells of `pickcell cells` (other hosts) to wait for; more may join.")
        ] = 0,
        cells_wait: Annotated[
            float,
            typer.Option(
                min=1.0, max=86400.0, help="Graph runs: how long to wait for the cells asked for (later: any cell) before exiting, s."
            ),
        ] = 600.0,
        domain_id: DomainId = None,
        discovery: Discovery = "localhost",
        restarts: Restarts = 3,
        weights_transport: Annotated[
            WeightsTransport | None,
            typer.Option(
                help="Graph runs: how policy nodes get the weights: path (a file here) or data (over DDS) [path; data if --remote-cells]."
            ),
        ] = None,
        weights_key: WeightsKey = None,
        image_transport: Annotated[
            ImageTransport,
            typer.Option(help="Graph runs: frames from the cells raw, or PNG (lossless; their cameras' --compressed): for slow links."),
        ] = ImageTransport.raw,
        log_dir: LogDir = Path("runs/train-logs"),
    ) -> None:
        from pickcell_core.learning.bco import BCOConfig
        from pickcell_core.learning.dql import DQLConfig
        from pickcell_core.learning.presets import preset as preset_options

        _check_out(out, algorithm)
        given = {
            "obs_size": obs_size,
            "width": width,
            "batch_size": batch,
            "lr": lr,
            "gamma": gamma,
            "tau": tau,
            "replay_size": replay_size,
            "seed_steps": seed_steps,
            "update_every": update_every,
            "critic": critic,
            "exploration": exploration,
            "temperature": temperature,
            "epsilon_start": epsilon_start,
            "epsilon_end": epsilon_end,
            "epsilon_decay_steps": epsilon_decay_steps,
            "loss": loss,
            "cut_unchanged": cut_unchanged,
            "augment": augment,
            "inverse_from": inverse_from,
            "relabel_every": relabel_every,
            "policy_batch_size": policy_batch_size,
        }
        refused = [k for k in (DQL_ONLY if algorithm == "bco" else BCO_ONLY) if given[k] is not None]
        if refused:
            _fail(ValueError(f"--{refused[0].replace('_', '-')} is not an option of {algorithm}"))
        if expert_obs is None and algorithm in ("ursfo", "bco"):
            _fail(ValueError(f"{algorithm} needs expert observations: --expert-obs, a folder of expert episode bags"))
        if expert_obs is not None and algorithm == "dql":
            _fail(ValueError("expert observations are for ursfo and bco; dql learns from the task reward only (drop --expert-obs)"))
        if expert_episodes is not None and expert_obs is None:
            _fail(ValueError("--expert-episodes goes with --expert-obs"))
        config = BCOConfig if algorithm == "bco" else DQLConfig
        defaults = {"obs_size": DEFAULT_OBS_SIZE_PX} | {f.name: f.default for f in fields(config)}
        chosen = (
            defaults
            | preset_options(preset.value)
            | {k: v.value if isinstance(v, enum.Enum) else v for k, v in given.items() if v is not None}
        )
        size = chosen.pop("obs_size")
        options = {k: v for k, v in chosen.items() if k in defaults} | {"seed": seed, "max_expert_episodes": expert_episodes or 0}
        if algorithm == "ursfo":
            options |= {
                "lambda1": lambda1,
                "lambda2_schedule": str(lambda2),
                "lambda2_peak": lambda2_peak,
                "lambda2_horizon_steps": lambda2_horizon,
            }
        elif lambda1 != 1.0:
            _fail(ValueError(f"--lambda1 weighs the task reward against URSfO's style reward: it is not an option of {algorithm}"))
        if not in_process:
            if mask is not Mask.none and remote_cells:
                _fail(ValueError("--mask workspace goes with --cells only: the trainer cannot set the mask of `pickcell cells`' policies"))
            transport = weights_transport or (WeightsTransport.data if remote_cells else WeightsTransport.path)
            if cells + remote_cells == 0:
                _fail(ValueError("no cell to learn from: --cells 0 goes with --remote-cells N"))
            if remote_cells and transport is not WeightsTransport.data:
                _fail(ValueError("--remote-cells needs --weights-transport data: cells on other hosts cannot read this host's files"))
            if weights_key is not None and transport is not WeightsTransport.data:
                _fail(ValueError("--weights-key signs weights sent over DDS: it goes with --weights-transport data (or --remote-cells)"))
            params = options | {"algorithm": algorithm, "steps": steps, "out_dir": out.resolve(), "checkpoint_every": checkpoint_every}
            params["keep_checkpoints"] = keep_checkpoints
            params |= {"mode": mode.value, "failure": failure.value, "mask": mask.value, "obs_size": size, "first_seed": first_seed}
            params["device"] = device
            params |= {"cells": cells, "remote_cells": remote_cells, "cells_wait_s": cells_wait, "weights_transport": transport.value}
            params["image_transport"] = image_transport.value
            if weights_key is not None:
                params["weights_key"] = weights_key
            if expert_obs is not None:
                params["expert_obs"] = expert_obs.resolve()
            _through_graph(algorithm, params, out, cells, size, log_dir, domain_id, failure.value, restarts, discovery)
            return
        rl = {
            "steps": steps,
            "out_dir": out,
            "checkpoint_every": checkpoint_every,
            "keep_checkpoints": keep_checkpoints,
            "mode": mode.value,
            "failure": failure.value,
            "obs_size": size,
            "first_seed": first_seed,
            "eval_every": eval_every,
            "eval_scenes": eval_scenes,
            "device": device,
            "mask": mask.value,
        }
        _train_rl(algorithm, options, expert_obs, rl)

    command.__doc__ = {
        "dql": "Deep Q-learning on the task reward (clipped double-Q or Double DQN).",
        "ursfo": "Deep Q-learning on the task reward plus URSfO's style reward from expert observations.",
        "bco": "Behavioural cloning from expert observations: an inverse model learnt from the cell's own picks labels them.",
    }[algorithm]
    return command


train_app.command("dql")(_rl_command("dql"))
train_app.command("ursfo")(_rl_command("ursfo"))
train_app.command("bco")(_rl_command("bco"))


def evaluate(
    checkpoint: Annotated[Path, typer.Option(help="A .safetensors checkpoint of bc, dql, ursfo or bco.")],
    scenes: Annotated[int, typer.Option(min=1, help="Unseen scenes (episodes) to run.")] = 10,
    first_seed: Annotated[int | None, typer.Option(min=0, help="Seed of the first scene (default: the evaluation range).")] = None,
    mode: Annotated[Mode, typer.Option(help="Pick mode.")] = Mode.side,
    failure: Annotated[
        Failure | None, typer.Option(help="What a failed attempt does (default: the checkpoint's rule; discard if it has none).")
    ] = None,
    mask: Annotated[Mask | None, typer.Option(help="Pixels it may pick (default: the checkpoint's mask; none if it has none).")] = None,
    device: Device = "auto",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Greedy evaluation on unseen scenes: parcels picked and return (sum of f), per scene and in total."""
    from tqdm import tqdm

    from pickcell_core.learning.device import resolve_device
    from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, check_unseen
    from pickcell_core.learning.evaluate import evaluate as run
    from pickcell_core.learning.mask import checkpoint_mask
    from pickcell_core.learning.policy import QMapPolicy
    from pickcell_core.task import DEFAULT_FAILURE, validate_failure

    try:
        policy = QMapPolicy.from_checkpoint(checkpoint, resolve_device(device))
        first = EVAL_FIRST_SEED if first_seed is None else first_seed
        check_unseen(range(first, first + scenes), policy.meta.get("seeds_used", []))
        obs_size = int(policy.meta.get("obs_size", DEFAULT_OBS_SIZE_PX))
        rule = validate_failure(failure.value if failure is not None else policy.meta.get("failure", DEFAULT_FAILURE))
        kind = checkpoint_mask(mask.value if mask is not None else "", policy.meta)
        with tqdm(total=scenes, unit="scene", desc="eval") as bar:
            result = run(policy.act, scenes, first, mode.value, obs_size, on_scene=lambda row: bar.update(), failure=rule, mask=kind)
    except (FileNotFoundError, ValueError) as err:
        _fail(err)
    result |= {"checkpoint": str(checkpoint), "algorithm": policy.meta.get("algorithm"), "step": policy.meta.get("step"), "mask": kind}
    if as_json:
        typer.echo(json.dumps(result))
        return
    per = " ".join(str(s["picked"]) for s in result["per_scene"])
    typer.echo(
        f"{result['percent_picked']:.1f} % picked ({result['picked']} of {result['parcels']}, {result['picked_per_scene']:.1f} per scene, "
        f"return {result['return_per_scene']:.2f} per scene, failure rule {rule}, mask {kind}); per scene: {per}"
    )
