"""`pickcell train bc|dql|ursfo|bco` and `pickcell eval`: learning and evaluating pick policies.

Training runs through the node graph by default: the trainer node, and for dql/ursfo/bco
``--cells`` cells (executor, camera, reward, policy) plus the discriminator (ursfo), as
separate processes; ``--in-process`` runs the same algorithm on an in-process PickingCell
without ROS. Defaults are the paper's values (Table 3), as in params/. Checkpoints go to
``--out`` as ``step_<N>.safetensors`` + ``.json``; a run started again on the same folder
resumes.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from pickcell.cli import rl_settings
from pickcell.cli.choices import Failure, Mask, Mode
from pickcell.cli.support import DomainId
from pickcell.cli.train_options import CheckpointEvery, Device, InProcess, KeepCheckpoints, LogDir, Out, Steps, Width, rl_parameters
from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX

train_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None, help="Train a pick policy: bc, dql, ursfo or bco.")
RL_DOCS = {
    "dql": "Deep Q-learning on the task reward (clipped double-Q or Double DQN).",
    "ursfo": "Deep Q-learning on the task reward plus URSfO's style reward from expert observations.",
    "bco": "Behavioural cloning from expert observations: an inverse model learnt from the cell's own picks labels them.",
}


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
    from pickcell_core.learning.bc import BCConfig
    from pickcell_core.learning.device import resolve_device, seed_everything
    from pickcell_core.learning.train import train_bc_on_bags

    try:
        seed_everything(seed)
        config = BCConfig(lr=lr, batch_size=batch, width=width, augment=augment, seed=seed)
        path, data = train_bc_on_bags(demos, max_demos, config, resolve_device(device), steps, out, checkpoint_every, keep_checkpoints)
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


def _rl_command(algorithm: str) -> Callable[..., None]:
    """`pickcell train ALGORITHM` for dql, ursfo or bco: the options of train_options.RL_OPTIONS,
    checked before any work, then a run through the node graph or --in-process."""

    def command(**given: Any) -> None:
        _check_out(given["out"], algorithm)
        try:
            rl_settings.check_learner(algorithm, given)
            options, size = rl_settings.learner_options(algorithm, given)
            transport = None if given["in_process"] else rl_settings.check_graph_run(given)
        except ValueError as err:
            _fail(err)
        if given["in_process"]:
            _train_rl(algorithm, options, given["expert_obs"], rl_settings.in_process_args(given, size))
            return
        params = rl_settings.graph_params(algorithm, given, options, size, transport)
        _through_graph(
            algorithm,
            params,
            given["out"],
            given["cells"],
            size,
            given["log_dir"],
            given["domain_id"],
            given["failure"].value,
            given["restarts"],
            given["discovery"],
        )

    command.__signature__ = inspect.Signature(rl_parameters(algorithm), return_annotation=None)
    command.__doc__ = RL_DOCS[algorithm]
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
