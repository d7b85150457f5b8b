"""Paper Fig. 3/4 at CPU scale: DQL vs DQL + URSfO v1 vs v2, same seeds.

Each variant trains in-process (`train_rl`, the same loop as `pickcell train --in-process`)
from the same seed on the same training episodes, and every --eval-every environment
steps (paper: 126, i.e. 3 episodes) picks greedily through one fixed unseen scene; the
parcels picked there are the curve. The reduced configuration (the defaults here) is
64x64 observations, the ResNet43-8s at width 0.25, 6000 steps, replay 2x10^4, epsilon
1 -> 0.05 over the first half, lambda2 over 90 % of the run; everything else is Table 3.
The paper's configuration is the same command with --obs-size 160 --width 1 --steps
200000 --replay 200000 --epsilon-decay 20000 --lambda2-horizon 180000 (a GPU's work).
URSfO's expert observations are recorded at the run's --obs-size when missing.
Writes experiments/results/rl_curves.{json,md,png}.

    .venv/bin/python experiments/rl_curves.py [--steps 6000] [--variants dql ursfo_v1 ursfo_v2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from pickcell_core.learning.device import resolve_device, seed_everything
from pickcell_core.learning.train import make_rl_learner, train_rl

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
VARIANTS = {"dql": ("dql", None), "ursfo_v1": ("ursfo", "v1"), "ursfo_v2": ("ursfo", "v2")}


def ensure_expert_obs(folder: Path, obs_size: int, episodes: int) -> None:
    """Record expert episodes at ``obs_size`` through the node graph unless present."""
    if not any(folder.rglob("metadata.yaml")):
        cmd = [str(Path(sys.executable).with_name("pickcell")), "record-expert", "--episodes", str(episodes), "--obs-size", str(obs_size)]
        subprocess.run([*cmd, "--out", str(folder), "--log-dir", str(ROOT / "runs" / "record-rl")], check=True)


def plot(curves: dict[str, list[tuple[int, int]]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, points in curves.items():
        ax.plot([s for s, _ in points], [p for _, p in points], label=name, marker=".", linewidth=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("parcels picked on the evaluation scene (of 42)")
    ax.set_ylim(0, 42)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def report(results: dict) -> None:
    """Write the table (mean ± standard error over the evaluations in the run's second half, best, last) and the plot."""
    rows = ["| variant | last evaluation at step | mean over the evaluations after step {half} | best | last |", "|---|---|---|---|---|"]
    half = results["config"]["steps"] // 2
    for name, points in results["curves"].items():
        late = [p for s, p in points if s > half]
        if points:
            mean = f"{statistics.mean(late):.1f} ± {statistics.stdev(late) / len(late) ** 0.5:.1f}" if len(late) > 1 else "—"
            rows.append(f"| {name} | {points[-1][0]} | {mean} | {max(p for _, p in points)} | {points[-1][1]} |")
    rows[0] = rows[0].format(half=half)
    (RESULTS / "rl_curves.md").write_text("\n".join(rows) + "\n")
    c = results["config"]
    plot(results["curves"], RESULTS / "rl_curves.png", f"{c['mode']}, {c['obs_size']} px, width {c['width']}, {c['steps']} steps")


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
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", default="side")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "rl_curves")
    parser.add_argument("--expert-obs", type=Path, default=None, help="default: bags/expert_<obs-size>px (10 episodes)")
    parser.add_argument("--report", action="store_true", help="only rewrite the .md and .png from rl_curves.json")
    args = parser.parse_args()
    expert = args.expert_obs or ROOT / "bags" / f"expert_{args.obs_size}px"
    RESULTS.mkdir(parents=True, exist_ok=True)
    out_json = RESULTS / "rl_curves.json"
    results = json.loads(out_json.read_text()) if out_json.exists() else {"curves": {}}
    if args.report:
        report(results)
        return
    config = {
        "lr": 1e-4, "gamma": 0.99, "tau": 0.02, "batch_size": 16, "replay_size": args.replay, "seed_steps": 100, "update_every": 2,
        "epsilon_start": 1.0, "epsilon_end": 0.05, "epsilon_decay_steps": args.epsilon_decay or args.steps // 2,
        "width": args.width, "augment": False, "seed": args.seed, "lambda2_horizon_steps": args.lambda2_horizon or int(0.9 * args.steps),
    }  # fmt: skip
    results["config"] = config | {"steps": args.steps, "obs_size": args.obs_size, "eval_every": args.eval_every, "mode": args.mode}
    for name in args.variants:
        algorithm, schedule = VARIANTS[name]
        if algorithm == "ursfo":
            ensure_expert_obs(expert, args.obs_size, 10)
        seed_everything(args.seed)
        options = config | ({"lambda2_schedule": schedule} if schedule else {})
        learner = make_rl_learner(algorithm, options, args.obs_size, resolve_device(args.device), expert if schedule else None)
        curve = results["curves"].setdefault(name, [])

        def on_eval(step: int, result: dict, curve=curve) -> None:
            curve[:] = [p for p in curve if p[0] < step] + [(step, result["picked"])]
            out_json.write_text(json.dumps(results, indent=1))

        train_rl(learner, args.steps, args.runs / name, 1000, args.mode, args.obs_size, 0, args.eval_every, 1, on_eval)
    report(results)


if __name__ == "__main__":
    main()
