"""Environment steps per second and bytes per second per cell of DQL training with 2 cells:
local (trainer and cells on one host), remote (the cells on another host: a network namespace
joined to the trainer's by a veth pair, UDP, `--discovery subnet`) and remote with PNG
frames (`--compressed` cells, `--image-transport compressed` trainer); interleaved round by
round in one run; one JSON object. Needs root (`ip netns`).

Each run is `pickcell train dql --preset cpu` for --steps environment steps in a fresh
folder; local: `--cells 2` in the trainer's namespace; remote: `--cells 0 --remote-cells 2`
with one `pickcell cells --count 2` in the other namespace. Rates as bench_training.py
(metrics' wall times from --from-step on). Bytes: the kernel's counters of the veth ends
(both ways: frames and results to the trainer, weights and resets back; DDS discovery
included) for remote runs, of the trainer's namespace's loopback for local ones (Fast DDS
may carry large local samples over shared memory, which no counter sees), over the same
span as the rate, per cell. Target (issue 11): remote >= 0.9x local.

    sudo .venv/bin/python bench/bench_remote.py [--steps 400] [--rounds 2]
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_training import run_options, steps_per_s

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import netns

PICKCELL = Path(sys.executable).with_name("pickcell")
TARGET_RATIO = 0.9
KINDS = ("local", "remote", "remote_png")
CELLS = 2


def counters(trainer: netns.Host, cells: netns.Host, kind: str) -> int:
    """Bytes sent so far on the link a run's traffic takes."""
    if kind == "local":
        out = subprocess.run([*trainer.exec, "cat", "/sys/class/net/lo/statistics/tx_bytes"], capture_output=True, text=True)
        return int(out.stdout)
    return trainer.bytes_sent() + cells.bytes_sent()


def run(kind: str, steps: int, from_step: int, folder: Path, domain: int, trainer: netns.Host, cells: netns.Host) -> dict:
    """One training run of ``kind``: its steps per second and bytes per second per cell."""
    out = folder / "run"
    cmd = [*trainer.exec, str(PICKCELL), "train", "dql", "--preset", "cpu", "--steps", str(steps), "--out", str(out)]
    cmd += ["--domain-id", str(domain), "--log-dir", str(folder / "logs")]
    server = None
    if kind == "local":
        cmd += ["--cells", str(CELLS)]
    else:
        cmd += ["--cells", "0", "--remote-cells", str(CELLS), "--discovery", "subnet"]
        serve = [*cells.exec, str(PICKCELL), "cells", "--count", str(CELLS), "--host", "bench", "--obs-size", "64"]
        serve += ["--domain-id", str(domain), "--discovery", "subnet", "--log-dir", str(folder / "cells")]
        if kind == "remote_png":
            cmd += ["--image-transport", "compressed"]
            serve += ["--compressed"]
        server = subprocess.Popen(serve, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples: list[tuple[float, int]] = []  # (wall time, bytes) every second while the run goes
    done = threading.Event()

    def sample() -> None:
        while not done.wait(1.0):
            samples.append((time.time(), counters(trainer, cells, kind)))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    finally:
        done.set()
        sampler.join()
        if server is not None:
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)
    metrics = out / "metrics.jsonl"
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    span = [r["time_s"] for r in rows if r["step"] >= from_step]
    inside = [(t, b) for t, b in samples if span[0] <= t <= span[-1]]
    rate = (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0]) / CELLS if len(inside) > 1 else float("nan")
    return {"steps_per_s": round(steps_per_s(metrics, from_step), 3), "bytes_per_s_per_cell": round(rate)}


def main() -> None:
    args = run_options(__doc__.splitlines()[0]).parse_args()
    reason = netns.unavailable()
    if reason:
        sys.exit(f"bench_remote needs two network namespaces: {reason}")
    results: dict[str, list[dict]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory() as scratch, netns.host_pair("pcb") as (trainer, cells):
        tmp = args.keep or Path(scratch)
        for r in range(args.rounds):
            for i, kind in enumerate(KINDS):
                domain = 160 + (os.getpid() + 3 * r + i) % 60
                results[kind].append(run(kind, args.steps, args.from_step, tmp / f"{kind}_{r}", domain, trainer, cells))
    median = {k: statistics.median(x["steps_per_s"] for x in v) for k, v in results.items()}
    traffic = {k: statistics.median(x["bytes_per_s_per_cell"] for x in v) for k, v in results.items()}
    ratio = {k: round(median[k] / median["local"], 3) for k in KINDS[1:]}
    print(
        json.dumps(
            {
                "bench": "remote",
                "steps": args.steps,
                "rounds": args.rounds,
                "cells": CELLS,
                "runs": results,
                "steps_per_s_median": median,
                "bytes_per_s_per_cell_median": traffic,
                "bytes_per_step": {k: round(traffic[k] * CELLS / median[k]) for k in KINDS},
                "ratio_to_local": ratio,
                "target_ratio": TARGET_RATIO,
                "target_met": min(ratio.values()) >= TARGET_RATIO,
            }
        )
    )


if __name__ == "__main__":
    main()
