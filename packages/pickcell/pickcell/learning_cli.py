"""`pickcell train bc|dql|ursfo` and `pickcell eval`: learning and evaluating pick policies.

Training runs in-process here (`--in-process`, on the same PickingCell the env wraps);
defaults are the paper's values (Table 3), as in params/. Checkpoints go to ``--out`` as
``step_<N>.safetensors`` + ``.json``; a run started again on the same folder resumes.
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
Width = Annotated[float, typer.Option(min=0.05, max=4.0, help="Q-map network width multiplier (1.0 = the paper's ResNet43-8s).")]
CheckpointEvery = Annotated[int, typer.Option(min=1, help="Steps between checkpoints.")]
InProcess = Annotated[bool, typer.Option("--in-process", help="Train on the in-process PickingCell, without ROS.")]


def _require_in_process(in_process: bool) -> None:
    if not in_process:
        typer.echo("error: training through the node graph (the trainer node) is not available yet; pass --in-process", err=True)
        raise typer.Exit(2)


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
) -> None:
    """Behavioural cloning from demonstration bags."""
    _require_in_process(in_process)
    from pickcell_core.data.demos import demonstrations
    from pickcell_core.learning.bc import BC, BCConfig
    from pickcell_core.learning.device import resolve_device, seed_everything

    try:
        data = demonstrations(demos, max_demos)
        seed_everything(seed)
        learner = BC(BCConfig(lr=lr, batch_size=batch, width=width, augment=augment, seed=seed), resolve_device(device))
        from pickcell_core.learning.train import train_bc as run

        path = run(learner, data, steps, out, checkpoint_every, _demo_seeds(demos, max_demos))
    except (FileNotFoundError, ValueError) as err:
        _fail(err)
    typer.echo(f"trained bc on {len(data)} picks of {data.episodes} episodes for {steps} steps: {path}")


def _demo_seeds(demos: Path, max_demos: int | None) -> list[int]:
    """Seeds of the recorded episodes (from the bag names episode_NNNN_seed_S)."""
    from pickcell_core.data.demos import episode_bags

    return [int(b.name.rsplit("_seed_", 1)[1]) for b in episode_bags(demos)[:max_demos] if "_seed_" in b.name]


def _train_rl(algorithm: str, options: dict, expert_obs: Path | None, rl: dict) -> None:
    from pickcell_core.learning.device import resolve_device, seed_everything
    from pickcell_core.learning.train import train_rl

    try:
        seed_everything(options["seed"])
        dev = resolve_device(rl.pop("device"))
        if algorithm == "dql":
            from pickcell_core.learning.double_dqn import DoubleDQN, DQLConfig

            learner = DoubleDQN(DQLConfig(**options), dev)
        else:
            from pickcell_core.data.demos import expert_observations, expert_pairs
            from pickcell_core.learning.ursfo import URSfO, URSfOConfig

            if expert_obs is None:
                raise ValueError("ursfo needs --expert-obs: a folder of expert episode bags")
            learner = URSfO(URSfOConfig(**options), rl["obs_size"], dev)
            obs, nxt = expert_pairs(expert_observations(expert_obs))
            if obs.shape[1] != rl["obs_size"]:
                raise ValueError(f"expert frames are {obs.shape[1]} px, training runs at --obs-size {rl['obs_size']}")
            learner.set_expert(obs, nxt)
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
        eval_every: Annotated[int, typer.Option(min=0, help="Steps between greedy evaluations (0: none).")] = 126,
        eval_scenes: Annotated[int, typer.Option(min=1, help="Unseen scenes per evaluation.")] = 1,
        first_seed: Annotated[int, typer.Option(min=0, help="Seed of the first training episode.")] = 0,
        seed: Annotated[int, typer.Option(min=0, help="Seeds exploration, sampling and the initial weights.")] = 0,
        checkpoint_every: CheckpointEvery = 10_000,
        device: Device = "auto",
        in_process: InProcess = False,
    ) -> None:
        _require_in_process(in_process)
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
        elif expert_obs is not None:
            _fail(ValueError("--expert-obs is for ursfo; dql learns from the task reward only"))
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
