"""Environment steps per second of DQL training: in-process, through the node graph with 1
cell and with 2 cells, interleaved round by round in one run; one JSON object.

Each is `pickcell train dql --preset cpu` for --steps environment steps in a fresh folder
(in-process: `--in-process --eval-every 0`; graph: `--cells K`). The rate is taken from the
wall times of the run's metrics.jsonl rows, from the first row at or after --from-step (past
the seed steps and the bring-up) to the last, so start-up is not counted. Rounds alternate
the three so that drifts in the machine's load fall on all alike; the figure is the median
over rounds. Target (issue 9): graph with 2 cells >= 1.0x in-process. ``--kinds`` picks
others too: graph_2_data is graph_2 with the weights sent over DDS (`--weights-transport
data`) instead of as a path (issue 11: keep the path form on one host if it is faster).

    .venv/bin/python bench/bench_training.py [--steps 400] [--rounds 2] [--kinds in_process graph_2 graph_2_data]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

PICKCELL = Path(sys.executable).with_name("pickcell")
TARGET_RATIO = 1.0
KINDS = ("in_process", "graph_1", "graph_2", "graph_2_data")


def steps_per_s(metrics: Path, from_step: int) -> float:
    """Environment steps per second between the first logged row at or after ``from_step`` and the last."""
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    rows = [r for r in rows if r["step"] >= from_step]
    first, last = rows[0], rows[-1]
    return (last["step"] - first["step"]) / (last["time_s"] - first["time_s"])


def train(kind: str, steps: int, folder: Path, domain: int) -> Path:
    """One training run of ``kind`` (KINDS); its metrics.jsonl."""
    cmd = [str(PICKCELL), "train", "dql", "--preset", "cpu", "--steps", str(steps), "--out", str(folder / "run")]
    if kind == "in_process":
        cmd += ["--in-process", "--eval-every", "0"]
    else:
        cmd += ["--cells", kind.split("_")[1], "--log-dir", str(folder / "logs")]
        cmd += ["--weights-transport", "data"] if kind.endswith("_data") else []
    env = os.environ | {"ROS_DOMAIN_ID": str(domain)}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return folder / "run" / "metrics.jsonl"


def run_options(description: str) -> argparse.ArgumentParser:
    """The options of a bench of training runs (this one's, bench_remote's)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--from-step", type=int, default=120, help="rates count from this step on (after the 100 seed steps)")
    parser.add_argument("--keep", type=Path, default=None, help="keep the runs (metrics, node logs) in this folder")
    return parser


def main() -> None:
    parser = run_options(__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS[:3]), help="in_process first: the others' baseline")
    args = parser.parse_args()
    kinds = tuple(args.kinds)
    if kinds[0] != "in_process":
        parser.error("--kinds must start with in_process (the baseline)")
    rates: dict[str, list[float]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.keep or scratch
        for r in range(args.rounds):
            for i, kind in enumerate(kinds):
                folder = Path(tmp) / f"{kind}_{r}"
                metrics = train(kind, args.steps, folder, 160 + (os.getpid() + 3 * r + i) % 60)
                rates[kind].append(round(steps_per_s(metrics, args.from_step), 3))
    median = {k: statistics.median(v) for k, v in rates.items()}
    ratio = {k: round(median[k] / median["in_process"], 3) for k in kinds[1:]}
    result = {
        "bench": "training",
        "steps": args.steps,
        "rounds": args.rounds,
        "steps_per_s": rates,
        "steps_per_s_median": median,
        "ratio_to_in_process": ratio,
        "target_ratio_graph_2": TARGET_RATIO,
        "target_met": ratio["graph_2"] >= TARGET_RATIO if "graph_2" in ratio else None,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
