"""Paper Fig. 3/4 at CPU scale: DQL vs DQL + URSfO v1 vs v2, same seeds.

Each variant trains in-process (`train_rl`, the same loop as `pickcell train --in-process`)
from the same seed on the same training episodes, and every --eval-every environment
steps (paper: 126, i.e. 3 episodes) picks greedily through one fixed unseen scene; the
parcels picked there are the curve. The reduced configuration (the defaults here) is
64x64 observations, the ResNet43-8s at width 0.25, 6000 steps, replay 2x10^4, epsilon
1 -> 0.05 over the first half, lambda2 over 90 % of the run; everything else is Table 3.
The paper's configuration is the same command with --obs-size 160 --width 1 --steps
200000 --replay 200000 --epsilon-decay 20000 --lambda2-horizon 180000 (a GPU's work).
For reference the table has a uniformly random pixel policy on the same scene, and, per
run, the newest checkpoint's greedy episode there (outcomes, and how often a miss is
followed by the same pixel). URSfO's expert observations are recorded at the run's
--obs-size when missing. Writes experiments/results/rl_curves.{json,md,png}.

    .venv/bin/python experiments/rl_curves.py [--steps 6000] [--variants dql ursfo_v1 ursfo_v2] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from pickcell_core.episode import run_episode
from pickcell_core.learning import checkpoint
from pickcell_core.learning.device import resolve_device, seed_everything
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED
from pickcell_core.learning.policy import QMapPolicy, random_pixel
from pickcell_core.learning.train import make_rl_learner, train_rl
from pickcell_core.sim.cell import PickingCell

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
VARIANTS = {"dql": ("dql", None), "ursfo_v1": ("ursfo", "v1"), "ursfo_v2": ("ursfo", "v2")}


def ensure_expert_obs(folder: Path, obs_size: int, episodes: int) -> None:
    """Record expert episodes at ``obs_size`` through the node graph unless present."""
    if not any(folder.rglob("metadata.yaml")):
        cmd = [str(Path(sys.executable).with_name("pickcell")), "record-expert", "--episodes", str(episodes), "--obs-size", str(obs_size)]
        subprocess.run([*cmd, "--out", str(folder), "--log-dir", str(ROOT / "runs" / "record-rl")], check=True)


def scene_episode(act: Callable[[np.ndarray], tuple[int, int]], mode: str, obs_size: int) -> dict:
    """One episode of ``act`` on the evaluation scene, as ``run_episode`` summarises it."""
    cell = PickingCell(obs_size)
    try:
        return run_episode(cell, act, EVAL_FIRST_SEED, mode)
    finally:
        cell.close()


def random_baseline(mode: str, obs_size: int, runs: int = 10) -> list[int]:
    """Parcels a uniformly random pixel policy picks on the evaluation scene, one episode per
    random stream 0 .. runs - 1: the level a learned greedy policy has to beat."""
    rngs = [np.random.default_rng(stream) for stream in range(runs)]
    return [scene_episode(lambda obs, rng=rng: random_pixel(obs.shape[:2], rng), mode, obs_size)["picked"] for rng in rngs]


def record_final(results: dict, seed: str, name: str, run_dir: Path) -> None:
    """Store the newest checkpoint's greedy episode on the evaluation scene: its outcomes, and
    how often a miss is followed by the same pixel (a miss leaves the image, hence the
    arg-max, as it was)."""
    policy = QMapPolicy.from_checkpoint(checkpoint.newest(run_dir), torch.device("cpu"))
    attempts = scene_episode(policy.act, results["config"]["mode"], results["config"]["obs_size"])["per_attempt"]
    pairs = list(itertools.pairwise(attempts))
    results.setdefault("final", {}).setdefault(seed, {})[name] = {
        "step": policy.meta["step"],
        "picked": sum(a["outcome"] == "success" for a in attempts),
        "outcomes": {o: sum(a["outcome"] == o for a in attempts) for o in sorted({a["outcome"] for a in attempts})},
        "misses_followed": sum(a["outcome"] != "success" for a, _ in pairs),
        "same_pixel_after_miss": sum(a["outcome"] != "success" and a["pixel"] == b["pixel"] for a, b in pairs),
        "distinct_pixels": len({tuple(a["pixel"]) for a in attempts}),
    }


def mean_se(values: list[float]) -> str:
    """'mean ± standard error' of two or more values, else '—'."""
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values) / len(values) ** 0.5:.1f}" if len(values) > 1 else "—"


def plot(runs: dict[str, dict[str, list[list[int]]]], random_picked: list[int], path: Path, title: str) -> None:
    """Each variant's curve per seed (thin) and, with several seeds, their mean (thick); the
    random policy's mean as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for colour, name in zip(("tab:blue", "tab:orange", "tab:green"), VARIANTS, strict=True):
        curves = [run[name] for run in runs.values() if run.get(name)]
        for points in curves:
            ax.plot([s for s, _ in points], [p for _, p in points], color=colour, linewidth=0.6, alpha=0.5 if len(curves) > 1 else 1)
        common = min(len(c) for c in curves) if curves else 0
        if len(curves) > 1 and common:
            mean = [statistics.mean(c[i][1] for c in curves) for i in range(common)]
            ax.plot([s for s, _ in curves[0][:common]], mean, color=colour, linewidth=2, label=f"{name} (mean of {len(curves)} seeds)")
        elif curves:
            ax.lines[-1].set_label(name)
    ax.axhline(statistics.mean(random_picked), color="grey", linestyle="--", label=f"random pixels (mean of {len(random_picked)})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("parcels picked on the evaluation scene (of 42)")
    ax.set_ylim(0, 42)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def late_mean(points: list[list[int]], half: int) -> float | None:
    """Mean parcels over the evaluations after step ``half`` (None before the run gets there)."""
    late = [p for s, p in points if s > half]
    return statistics.mean(late) if late else None


def report(results: dict) -> None:
    """Write the table (per seed: mean over the evaluations in the run's second half; across
    seeds: their mean ± standard error) and the plot."""
    c = results["config"]
    half = c["steps"] // 2
    seeds = sorted(results["runs"], key=int)
    rows = [
        f"| variant | {' | '.join(f'seed {s}' for s in seeds)} | mean ± s.e. over seeds | best evaluation |",
        "|---|" + "---|" * (len(seeds) + 2),
    ]
    for name in VARIANTS:
        means = [late_mean(results["runs"][s].get(name, []), half) for s in seeds]
        spread = mean_se([m for m in means if m is not None])
        best = max((p for s in seeds for _, p in results["runs"][s].get(name, [])), default="—")
        cells = " | ".join("—" if m is None else f"{m:.1f}" for m in means)
        rows.append(f"| {name} | {cells} | {spread} | {best} |")
    rand = results["random_baseline"]
    rows.append(f"| random pixels ({len(rand)} episodes) | {' | '.join('' for _ in seeds)} | {mean_se(rand)} | {max(rand)} |")
    note = f"Parcels of 42 on the evaluation scene, mean over the evaluations after step {half} of {c['steps']}."
    final = ["| seed | variant | step | picked | outcomes | misses followed by the same pixel | distinct pixels |", "|---" * 7 + "|"]
    for seed in seeds:
        for name, f in results.get("final", {}).get(seed, {}).items():
            outcomes = ", ".join(f"{k} {v}" for k, v in f["outcomes"].items())
            same = f"{f['same_pixel_after_miss']} of {f['misses_followed']}"
            final.append(f"| {seed} | {name} | {f['step']} | {f['picked']} | {outcomes} | {same} | {f['distinct_pixels']} |")
    last = "The newest checkpoint of each run, one greedy episode on the evaluation scene:"
    (RESULTS / "rl_curves.md").write_text("\n".join([note, "", *rows, "", last, "", *final]) + "\n")
    title = f"{c['mode']}, {c['obs_size']} px, width {c['width']}, {c['steps']} steps"
    plot(results["runs"], rand, RESULTS / "rl_curves.png", title)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--obs-size", type=int, default=64)
    parser.add_argument("--width", type=float, default=0.25)
    parser.add_argument("--replay", type=int, default=20_000)
    parser.add_argument("--epsilon-decay", type=int, default=None, help="default: half the steps")
    parser.add_argument("--lambda2-horizon", type=int, default=None, help="default: 90 %% of the steps")
    parser.add_argument("--eval-every", type=int, default=126)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="one run per seed and variant (training scenes 10000·seed + i)")
    parser.add_argument("--mode", default="side")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "rl_curves")
    parser.add_argument("--expert-obs", type=Path, default=None, help="default: bags/expert_<obs-size>px (10 episodes)")
    parser.add_argument("--report", action="store_true", help="only rewrite the .md and .png (measures a missing random baseline)")
    args = parser.parse_args()
    if any(not 0 <= seed < 100 for seed in args.seeds):
        parser.error(f"--seeds must lie in [0, 100) (training scenes 10000·seed + i stay below the evaluation scenes): {args.seeds}")
    expert = args.expert_obs or ROOT / "bags" / f"expert_{args.obs_size}px"
    RESULTS.mkdir(parents=True, exist_ok=True)
    out_json = RESULTS / "rl_curves.json"
    results = json.loads(out_json.read_text()) if out_json.exists() else {"runs": {}}
    if args.report:
        c = results["config"]
        results.setdefault("random_baseline", random_baseline(c["mode"], c["obs_size"]))
        for seed, run in results["runs"].items():
            for name in run:
                run_dir = args.runs / f"seed{seed}" / name
                if checkpoint.newest(run_dir) and name not in results.get("final", {}).get(seed, {}):
                    record_final(results, seed, name, run_dir)
        out_json.write_text(json.dumps(results, indent=1))
        report(results)
        return
    config = {
        "lr": 1e-4, "gamma": 0.99, "tau": 0.02, "batch_size": 16, "replay_size": args.replay, "seed_steps": 100, "update_every": 2,
        "epsilon_start": 1.0, "epsilon_end": 0.05, "epsilon_decay_steps": args.epsilon_decay or args.steps // 2,
        "width": args.width, "augment": False, "lambda2_horizon_steps": args.lambda2_horizon or int(0.9 * args.steps),
    }  # fmt: skip
    shared = config | {"steps": args.steps, "obs_size": args.obs_size, "eval_every": args.eval_every, "mode": args.mode}
    differs = sorted(k for k in shared if results.get("config", shared).get(k) != shared[k])
    if differs:
        sys.exit(f"{out_json} holds runs of another configuration (differs in {', '.join(differs)}); move it away to start afresh")
    results["config"] = shared
    results.setdefault("random_baseline", random_baseline(args.mode, args.obs_size))
    for seed in args.seeds:
        for name in args.variants:
            algorithm, schedule = VARIANTS[name]
            if algorithm == "ursfo":
                ensure_expert_obs(expert, args.obs_size, 10)
            seed_everything(seed)
            options = config | {"seed": seed} | ({"lambda2_schedule": schedule} if schedule else {})
            learner = make_rl_learner(algorithm, options, args.obs_size, resolve_device(args.device), expert if schedule else None)
            curve = results["runs"].setdefault(str(seed), {}).setdefault(name, [])

            def on_eval(step: int, result: dict, curve=curve) -> None:
                curve[:] = [p for p in curve if p[0] < step] + [[step, result["picked"]]]
                out_json.write_text(json.dumps(results, indent=1))

            run_dir = args.runs / f"seed{seed}" / name
            train_rl(learner, args.steps, run_dir, 1000, args.mode, args.obs_size, 10_000 * seed, args.eval_every, 1, on_eval)
            record_final(results, str(seed), name, run_dir)
            out_json.write_text(json.dumps(results, indent=1))
    report(results)


if __name__ == "__main__":
    main()
