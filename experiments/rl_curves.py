"""Paper Fig. 3/4 at CPU scale: DQL and DQL + URSfO (v1, v2) as the paper trains them, the
`--preset cpu` learners, and a random policy, under the failure rule ``discard``.

Every run trains in-process (`train_rl`, the loop of `pickcell train --in-process`) on
training scenes 10000·seed + i; every --eval-every environment steps (paper: 126, i.e. 3
episodes) it picks greedily through one fixed unseen scene (seed 1 000 000): the curve. At
the end its newest checkpoint picks greedily through --scenes unseen scenes (seeds
1 000 000 ...): the number reported, parcels and return Σf (what the paper's Fig. 3 plots).

Variants (VARIANTS below): ``*_paper`` are the paper's learner (clipped double-Q critics,
Boltzmann exploration, gamma 0.99, lr 1e-4, an update every 2 steps: Table 3 and its public
code) at CPU scale (64 px, width 0.25, replay 2x10^4, 6000 steps, lambda2 over 90 % of the
run); ``*_cpu`` are `--preset cpu`; ``dql_cpu_keep`` is the preset under the ``keep`` rule;
the others are the ablations that chose the preset. A random pixel policy runs on the same
scenes. Each (variant, seed) is its own process and folder (runs/rl_curves/<variant>/
seed<k>/: checkpoints, metrics.jsonl, TensorBoard, result.json), so runs go on in parallel
(--jobs), resume from their checkpoints when started again and carry over across sessions.
URSfO's expert observations are recorded at 64 px when missing. Writes
experiments/results/rl_curves.{json,md,png}.

    .venv/bin/python experiments/rl_curves.py [--variants dql_cpu ...] [--seeds 0 1 2] [--jobs 2]
    .venv/bin/python experiments/rl_curves.py --report
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import statistics
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from pickcell_core.learning.presets import preset

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
RUNS = ROOT / "runs" / "rl_curves"
CPU = preset("cpu")  # the scale: its observation size, width and replay
STEPS, EVAL_EVERY, SCENES, MODE = 6000, 126, 10, "side"
OBS_SIZE_PX, WIDTH, REPLAY = CPU["obs_size"], CPU["width"], CPU["replay_size"]
SCALE = {"obs_size": OBS_SIZE_PX, "width": WIDTH, "replay_size": REPLAY, "lambda2_horizon_steps": int(0.9 * STEPS)}
PAPER = {"gamma": 0.99, "lr": 1e-4, "update_every": 2, "critic": "clipped_double_q", "exploration": "boltzmann"}
# variant -> (algorithm, failure rule, preset or None, options over the preset / the paper's learner)
VARIANTS: dict[str, tuple[str, str, str | None, dict]] = {
    "dql_paper": ("dql", "discard", None, PAPER),
    "ursfo_v1_paper": ("ursfo", "discard", None, PAPER | {"lambda2_schedule": "v1"}),
    "ursfo_v2_paper": ("ursfo", "discard", None, PAPER | {"lambda2_schedule": "v2"}),
    "dql_cpu": ("dql", "discard", "cpu", {}),
    "ursfo_cpu": ("ursfo", "discard", "cpu", {"lambda2_schedule": "v1"}),
    "dql_cpu_keep": ("dql", "keep", "cpu", {}),
    # ablations of the preset, one change each
    "dql_cpu_cdq_boltzmann": ("dql", "discard", "cpu", {"critic": "clipped_double_q", "exploration": "boltzmann"}),
    "dql_cpu_gamma099": ("dql", "discard", "cpu", {"gamma": 0.99}),
}


def run_dir(variant: str, seed: int) -> Path:
    return RUNS / variant / f"seed{seed}"


def options(variant: str, seed: int) -> dict:
    """The learner's options of a variant (preset, then the variant's own), the CPU scale."""
    _, _, name, own = VARIANTS[variant]
    base = SCALE | (preset(name) if name else {})
    return base | own | {"seed": seed}


def train_one(variant: str, seed: int) -> None:
    """Train (or resume) one run, evaluate its newest checkpoint on the scenes, write result.json."""
    import torch

    from pickcell_core.learning import checkpoint
    from pickcell_core.learning.device import seed_everything
    from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, evaluate
    from pickcell_core.learning.policy import QMapPolicy
    from pickcell_core.learning.train import make_rl_learner, train_rl

    algorithm, failure, _, _ = VARIANTS[variant]
    opts = options(variant, seed)
    obs_size = opts.pop("obs_size")
    folder = run_dir(variant, seed)
    result_path = folder / "result.json"
    result = json.loads(result_path.read_text()) if result_path.exists() else {"curve": []}
    result |= {"variant": variant, "seed": seed, "algorithm": algorithm, "failure": failure, "options": opts, "steps": STEPS}
    expert = ROOT / "bags" / f"expert_{obs_size}px"
    if algorithm == "ursfo":
        ensure_expert_obs(expert, obs_size, 10)
    seed_everything(seed)
    learner = make_rl_learner(algorithm, opts, obs_size, torch.device("cpu"), expert if algorithm == "ursfo" else None)

    def on_eval(step: int, ev: dict) -> None:
        result["curve"] = [p for p in result["curve"] if p[0] < step] + [[step, ev["picked"], round(ev["return_per_scene"], 4)]]
        result_path.write_text(json.dumps(result))

    folder.mkdir(parents=True, exist_ok=True)
    train_rl(learner, STEPS, folder, 1000, MODE, obs_size, 10_000 * seed, EVAL_EVERY, 1, on_eval, progress=False, failure=failure)
    newest = checkpoint.newest(folder)
    if result.get("final", {}).get("checkpoint") != str(newest):
        policy = QMapPolicy.from_checkpoint(newest, torch.device("cpu"))
        ev = evaluate(policy.act, SCENES, EVAL_FIRST_SEED, MODE, obs_size, failure=failure)
        result["final"] = {"checkpoint": str(newest), "step": policy.meta["step"]} | ev
    result_path.write_text(json.dumps(result))


def ensure_expert_obs(folder: Path, obs_size: int, episodes: int, mode: str = MODE) -> None:
    """Record expert episodes at ``obs_size`` in ``mode`` through the node graph unless
    present (one run records them, the others wait for it: the lock)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with (folder.parent / f"{folder.name}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not any(folder.rglob("metadata.yaml")):
            cmd = [str(Path(sys.executable).with_name("pickcell")), "record-expert", "--episodes", str(episodes)]
            cmd += ["--obs-size", str(obs_size), "--mode", mode, "--out", str(folder), "--log-dir", str(ROOT / "runs" / "record-rl")]
            subprocess.run(cmd, check=True)


def random_baseline(failure: str, seeds: list[int]) -> dict:
    """A uniformly random pixel policy on the evaluation scenes, one random stream per seed."""
    from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, evaluate
    from pickcell_core.learning.policy import random_pixel

    out = {}
    for seed in seeds:
        cached = RUNS / "random" / f"{failure}_seed{seed}.json"  # kept, as a run's result is
        if not cached.exists():
            rng = np.random.default_rng(seed)
            act = lambda obs, rng=rng: random_pixel(obs.shape[:2], rng)  # noqa: E731
            cached.parent.mkdir(parents=True, exist_ok=True)
            cached.write_text(json.dumps(evaluate(act, SCENES, EVAL_FIRST_SEED, MODE, OBS_SIZE_PX, failure=failure)))
        out[str(seed)] = json.loads(cached.read_text())
    return out


def mean_se(values: list[float]) -> str:
    """'mean ± standard error' of two or more values, the value of one, else '—'."""
    if len(values) > 1:
        return f"{statistics.mean(values):.1f} ± {statistics.stdev(values) / len(values) ** 0.5:.1f}"
    return f"{values[0]:.1f} (1 seed)" if values else "—"


def collect() -> dict:
    """Every run's result.json, by variant and seed; runs no longer on this machine (runs/ is
    not kept) come from the committed results/rl_curves.json."""
    committed = RESULTS / "rl_curves.json"
    results: dict[str, dict[str, dict]] = json.loads(committed.read_text()).get("runs", {}) if committed.exists() else {}
    for path in sorted(RUNS.glob("*/seed*/result.json")):
        r = json.loads(path.read_text())
        results.setdefault(r["variant"], {})[str(r["seed"])] = r
    return results


def report(seeds: list[int]) -> None:
    """Write results/rl_curves.{json,md,png}: per variant the final greedy evaluation on the
    scenes (mean over scenes per seed, then mean ± s.e. over seeds), against random."""
    runs = collect()
    baselines = {rule: random_baseline(rule, seeds) for rule in ("discard", "keep")}
    rows = [
        "| variant | rule | seeds done | parcels of 42 (mean ± s.e. over seeds) | per seed | return Σf | along the way: mean after step "
        + str(STEPS // 2)
        + " |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (_, failure, _, _) in VARIANTS.items():
        done = {s: r for s, r in runs.get(name, {}).items() if "final" in r}
        picked = [done[s]["final"]["picked_per_scene"] for s in sorted(done, key=int)]
        ret = [done[s]["final"]["return_per_scene"] for s in sorted(done, key=int)]
        late = [
            statistics.mean(p[1] for p in r["curve"] if p[0] > STEPS // 2)
            for r in done.values()
            if any(p[0] > STEPS // 2 for p in r["curve"])
        ]
        per = ", ".join(f"{v:.1f}" for v in picked) or "—"
        rows.append(f"| {name} | {failure} | {len(done)} | {mean_se(picked)} | {per} | {mean_se(ret)} | {mean_se(late)} |")
    for rule, base in baselines.items():
        picked = [b["picked_per_scene"] for b in base.values()]
        ret = [b["return_per_scene"] for b in base.values()]
        rows.append(
            f"| random pixels | {rule} | {len(picked)} | {mean_se(picked)} | {', '.join(f'{v:.1f}' for v in picked)} | {mean_se(ret)} | |"
        )
    note = (
        f"Greedy evaluation of each run's final checkpoint ({STEPS} steps, side, {OBS_SIZE_PX} px, width {WIDTH}) on {SCENES} unseen "
        f"scenes (seeds 1 000 000 ...): parcels picked per scene (of 42), mean over the scenes per seed, "
        "then mean ± standard error over seeds."
    )
    (RESULTS / "rl_curves.md").write_text("\n".join([note, "", *rows]) + "\n")
    (RESULTS / "rl_curves.json").write_text(json.dumps({"runs": runs, "random": baselines}, indent=1))
    level = statistics.mean(r["picked_per_scene"] for r in baselines["discard"].values())
    plot(runs, list(VARIANTS), RESULTS / "rl_curves.png", f"side, discard, {OBS_SIZE_PX} px, width {WIDTH}", lambda r: "final" in r, level)


def plot(
    runs: dict, variants: list[str], path: Path, title: str, finished: Callable[[dict], bool], random_level: float | None = None
) -> None:
    """Each variant's curve on the fixed scene: per seed (thin) and the mean of its
    ``finished`` runs (thick); random pixels' level, if given (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for colour, name in zip(colours, [v for v in variants if v in runs], strict=False):
        for r in runs[name].values():  # every run, finished or not (thin)
            ax.plot([p[0] for p in r["curve"]], [p[1] for p in r["curve"]], color=colour, linewidth=0.5, alpha=0.4)
        curves = [r["curve"] for r in runs[name].values() if finished(r)]  # the mean: finished runs only
        common = min(len(c) for c in curves) if curves else 0
        if common:
            mean = [statistics.mean(c[i][1] for c in curves) for i in range(common)]
            ax.plot([p[0] for p in curves[0][:common]], mean, color=colour, linewidth=2, label=f"{name} ({len(curves)} seeds)")
    if random_level is not None:
        ax.axhline(random_level, color="grey", linestyle="--", label="random pixels (discard)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("parcels picked on the fixed unseen scene (of 42)")
    ax.set_ylim(0, 42)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def run_jobs(
    script: Path,
    jobs: list[tuple[str, int]],
    folder: Callable[[str, int], Path],
    workers: int,
    extra: tuple[str, ...] = (),
    threads: int = 1,
) -> bool:
    """Run ``script --one VARIANT SEED [extra]`` for every job, ``workers`` side by side with
    ``threads`` torch threads each, each appending to <its run folder's parent>/seed<k>.log;
    True if all ended well."""
    env = os.environ | {"OMP_NUM_THREADS": str(threads)}

    def launch(job: tuple[str, int]) -> int:
        log = folder(*job).parent / f"seed{job[1]}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        with log.open("a") as out:
            beside = str(min(workers, len(jobs)))  # at most this many runs at once
            cmd = [sys.executable, str(script), "--one", job[0], str(job[1]), "--threads", str(threads), "--jobs", beside, *extra]
            code = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, check=False).returncode
        print(f"{job[0]} seed {job[1]}: {'done' if code == 0 else f'exit {code}, see {log}'}", flush=True)
        return code

    with ThreadPoolExecutor(workers) as pool:
        return not any(pool.map(launch, jobs))


def jobs_parser(description: str, variants: list[str], default: list[str], report_help: str) -> argparse.ArgumentParser:
    """The options every experiment script of runs by (variant, seed) takes."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--variants", nargs="+", default=default, choices=variants)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=2, help="runs side by side")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of each run (1 with --jobs 2 on 2 cores; 2 alone)")
    parser.add_argument("--report", action="store_true", help=report_help)
    parser.add_argument("--one", nargs=2, metavar=("VARIANT", "SEED"), help=argparse.SUPPRESS)  # a worker process
    return parser


def parse_jobs(parser: argparse.ArgumentParser, results: Path) -> argparse.Namespace:
    """The options, the seeds checked, ``results`` made; a worker (``--one``) gets its ``--threads``."""
    args = parser.parse_args()
    if args.jobs < 1 or args.threads < 1:
        parser.error(f"--jobs and --threads must be at least 1: {args.jobs}, {args.threads}")
    if any(not 0 <= seed < 100 for seed in args.seeds):
        parser.error(f"--seeds must lie in [0, 100) (training scenes 10000·seed + i stay below the evaluation scenes): {args.seeds}")
    results.mkdir(parents=True, exist_ok=True)
    if args.one:
        import torch

        torch.set_num_threads(args.threads)
    return args


def main() -> None:
    default = ["dql_paper", "ursfo_v1_paper", "ursfo_v2_paper", "dql_cpu", "ursfo_cpu"]
    parser = jobs_parser(__doc__.splitlines()[0], list(VARIANTS), default, "only write the table and plot from the runs so far")
    args = parse_jobs(parser, RESULTS)
    if args.one:
        train_one(args.one[0], int(args.one[1]))
        return
    jobs = [(v, s) for s in args.seeds for v in args.variants]
    if not args.report and not run_jobs(Path(__file__), jobs, run_dir, args.jobs, threads=args.threads):
        sys.exit(1)
    report(args.seeds)


if __name__ == "__main__":
    main()
