"""Paper Table 1 (BC): demos {1, 10, 50} x training steps {100, 1000} x both modes.

BC as the paper trains it (Adam lr 1e-4, minibatch 1, no augmentation) on the paper's
network (ResNet43-8s, width 1.0) at 160x160, one run per (mode, demos) checkpointed at
every step count asked for (the 100-step row is the 1000-step run's checkpoint at 100:
nothing depends on the total), each evaluated on --scenes unseen scenes (seeds from
1 000 000). Expert demonstrations come from --demos-<mode> (recorded with
`pickcell record-expert` through the node graph when missing). Writes
experiments/results/bc_table.{json,md,png}; finished cells are kept, so the command resumes.
The 10^4 / 10^5 rows are the same command with --steps 100 1000 10000 100000 (GPU).

    .venv/bin/python experiments/bc_table.py [--demos 1 10 50] [--steps 100 1000] [--modes side side_top]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import torch

from pickcell_core.data.demos import demonstrations, episode_bags, episode_seeds
from pickcell_core.learning.bc import BC, BCConfig
from pickcell_core.learning.device import resolve_device, seed_everything
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, check_unseen, evaluate
from pickcell_core.learning.policy import QMapPolicy
from pickcell_core.learning.train import train_bc

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
PAPER = {  # % of 420 parcels, (mode, steps) -> {demos: %}
    ("side", 100): {1: 100, 10: 95, 50: 100},
    ("side", 1000): {1: 98, 10: 100, 50: 100},
    ("side", 10000): {1: 100, 10: 97, 50: 100},
    ("side", 100000): {1: 100, 10: 100, 50: 99},
    ("side_top", 100): {1: 67, 10: 95, 50: 99},
    ("side_top", 1000): {1: 92, 10: 90, 50: 86},
    ("side_top", 10000): {1: 94, 10: 99, 50: 100},
    ("side_top", 100000): {1: 99, 10: 96, 50: 99},
}


def ensure_demos(folder: Path, mode: str, episodes: int) -> None:
    """Record ``episodes`` expert episodes of ``mode`` into ``folder`` if it has fewer."""
    have = len(episode_bags(folder)) if folder.exists() and any(folder.rglob("metadata.yaml")) else 0
    if have < episodes:
        cmd = [str(Path(sys.executable).with_name("pickcell")), "record-expert", "--episodes", str(episodes - have)]
        cmd += ["--seed", str(have), "--mode", mode, "--out", str(folder), "--log-dir", str(ROOT / "runs" / f"record-{mode}")]
        subprocess.run(cmd, check=True)


def markdown(rows: list[dict], steps: list[int], demos: list[int]) -> str:
    lines = ["| mode | steps | " + " | ".join(f"{d} demo{'s' * (d > 1)} (paper)" for d in demos) + " |"]
    lines.append("|---|---|" + "---|" * len(demos))
    for mode in sorted({r["mode"] for r in rows}, key=["side", "side_top"].index):
        for n in steps:
            cells = []
            for d in demos:
                row = next((r for r in rows if (r["mode"], r["steps"], r["demos"]) == (mode, n, d)), None)
                paper = PAPER.get((mode, n), {}).get(d)
                ours = "—" if row is None else f"{row['percent_picked']:.1f}"
                cells.append(f"{ours} ({paper if paper is not None else '—'})")
            lines.append(f"| {mode} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    """Grouped bars: ours next to the paper's, per (mode, steps) and number of demos."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    groups = sorted({(r["mode"], r["steps"]) for r in rows}, key=lambda g: (["side", "side_top"].index(g[0]), g[1]))
    demos = sorted({r["demos"] for r in rows})
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 * len(groups), 3.4), sharey=True, squeeze=False)
    for ax, (mode, steps) in zip(axes[0], groups, strict=True):
        ours = [next((r["percent_picked"] for r in rows if (r["mode"], r["steps"], r["demos"]) == (mode, steps, d)), 0.0) for d in demos]
        paper = [PAPER.get((mode, steps), {}).get(d, 0.0) for d in demos]
        x = range(len(demos))
        ax.bar([i - 0.2 for i in x], ours, 0.4, label="pickcell")
        ax.bar([i + 0.2 for i in x], paper, 0.4, label="paper")
        ax.set_xticks(list(x), [f"{d} demo{'s' * (d > 1)}" for d in demos])
        ax.set_title(f"{mode}, {steps} steps")
        ax.set_ylim(0, 105)
    axes[0][0].set_ylabel("% of 420 parcels (10 unseen scenes)")
    axes[0][0].legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write(rows: list[dict], demos: list[int]) -> None:
    """bc_table.json, .md and .png from the rows measured so far."""
    (RESULTS / "bc_table.json").write_text(json.dumps({"torch": torch.__version__, "rows": rows}, indent=1))
    (RESULTS / "bc_table.md").write_text(markdown(rows, sorted({r["steps"] for r in rows}), demos))
    plot(rows, RESULTS / "bc_table.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, nargs="+", default=[1, 10, 50])
    parser.add_argument("--steps", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--modes", nargs="+", default=["side", "side_top"])
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--width", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "bc_table")
    parser.add_argument("--demos-side", type=Path, default=ROOT / "bags" / "demos50_side")
    parser.add_argument("--demos-side_top", type=Path, default=ROOT / "bags" / "demos50_side_top")
    args = parser.parse_args()
    device = resolve_device(args.device)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out_json = RESULTS / "bc_table.json"
    rows = json.loads(out_json.read_text())["rows"] if out_json.exists() else []
    steps = sorted(args.steps)
    for mode in args.modes:
        folder = getattr(args, f"demos_{mode}")
        ensure_demos(folder, mode, max(args.demos))
        for n_demos in args.demos:
            wanted = [n for n in steps if not any((r["mode"], r["demos"], r["steps"]) == (mode, n_demos, n) for r in rows)]
            if not wanted:
                continue
            data, seeds = demonstrations(folder, n_demos), episode_seeds(folder, n_demos)
            seed_everything(args.seed)
            learner = BC(BCConfig(width=args.width, seed=args.seed), device)
            run_dir = args.runs / f"{mode}_{n_demos}demos"
            train_bc(learner, data, max(wanted), run_dir, min(steps), seeds)
            for n in wanted:
                path = run_dir / f"step_{n:08d}.safetensors"
                policy = QMapPolicy.from_checkpoint(path, device)
                check_unseen(range(EVAL_FIRST_SEED, EVAL_FIRST_SEED + args.scenes), policy.meta["seeds_used"])
                result = evaluate(policy.act, args.scenes, EVAL_FIRST_SEED, mode)
                row = {"mode": mode, "demos": n_demos, "steps": n, "width": args.width, "device": str(device)}
                rows.append(
                    row
                    | {k: result[k] for k in ("percent_picked", "picked", "parcels")}
                    | {"per_scene": [s["picked"] for s in result["per_scene"]]}
                )
                print(json.dumps(rows[-1]), flush=True)
                write(rows, args.demos)
    write(rows, args.demos)


if __name__ == "__main__":
    main()
