"""Scores of the scripted expert over seeds in both modes; prints one JSON object.

.venv/bin/python bench/expert_scores.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import json
import statistics

from pickcell_core.episode import run_episode
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    cell = PickingCell()
    result = {"bench": "expert_scores", "seeds": list(range(args.seeds))}
    for mode in C.MODES:
        runs = [run_episode(cell, "expert", seed, mode) for seed in range(args.seeds)]
        outcomes = {}
        for r in runs:
            for k, v in r["outcomes"].items():
                outcomes[k] = outcomes.get(k, 0) + v
        result[mode] = {
            "picked": [r["picked"] for r in runs],
            "mean_picked": statistics.mean(r["picked"] for r in runs),
            "min_picked": min(r["picked"] for r in runs),
            "outcomes": outcomes,
            "mean_wall_s": round(statistics.mean(r["wall_s"] for r in runs), 3),
        }
    cell.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
