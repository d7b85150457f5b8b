"""Wall seconds per expert episode through the node graph next to in-process; one JSON object.

Both are measured in the same run on the same seeds, interleaved episode by episode so
that drifts in the machine's load fall on both alike: `pickcell up` (executor, camera,
expert, reward as separate processes over DDS) runs an episode, then `run_episode` on a
PickingCell (in-process, while the graph idles) runs the same seed; reset included in
both. Target: graph / in-process <= 1.2. Beside the wall time, the CPU seconds of each
episode: every node process's (from /proc, by node) and this process's own in-process (on a
loaded machine the graph's extra CPU becomes wall time: the cores have none to spare).

    .venv/bin/python bench/bench_graph.py [--episodes 5] [--mode side]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from pickcell.graph import bringup, processes
from pickcell_core.episode import run_episode
from pickcell_core.sim import constants as C
from pickcell_core.sim.cell import PickingCell

TARGET_RATIO = 1.2
TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used; 0 if it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) * TICK_S


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--mode", default="side", choices=C.MODES)
    args = parser.parse_args()

    cell = PickingCell()
    summaries, local, graph_cpu, local_cpu = [], [], [], []
    seen: dict[str, float] = {"driver": time.process_time()}  # node -> its CPU seconds at the last episode's end

    def after_graph_episode(episode: dict) -> None:
        used = {p.name: cpu_s(p.popen.pid) for p in graph.processes} | {"driver": time.process_time()}  # (the driver: this process)
        graph_cpu.append({name: round(used[name] - seen.get(name, 0.0), 2) for name in used})
        summaries.append(episode)
        start = time.process_time()
        local.append(run_episode(cell, "expert", episode["seed"], args.mode))
        local_cpu.append(round(time.process_time() - start, 2))
        seen.update(used | {"driver": time.process_time()})

    with tempfile.TemporaryDirectory() as logs:
        graph = processes.Graph(cells=1, actor="expert", domain_id=150 + os.getpid() % 50, log_dir=Path(logs))
        bringup.run(graph, args.episodes, 0, args.mode, C.DEFAULT_OBS_SIZE_PX, after_graph_episode)
    cell.close()
    graph_cpu_s = [sum(e.values()) for e in graph_cpu[1:]]  # (the first episode's holds the start-up)

    local_s = statistics.median(e["wall_s"] for e in local)
    graph_s = statistics.median(e["wall_s"] for e in summaries)
    print(
        json.dumps(
            {
                "bench": "graph",
                "mode": args.mode,
                "episodes": args.episodes,
                "in_process_wall_s": [e["wall_s"] for e in local],
                "graph_wall_s": [e["wall_s"] for e in summaries],
                "in_process_wall_s_median": round(local_s, 3),
                "graph_wall_s_median": round(graph_s, 3),
                "ratio": round(graph_s / local_s, 3),
                "graph_cpu_s_by_node": graph_cpu,
                "graph_cpu_s_median": round(statistics.median(graph_cpu_s), 2) if graph_cpu_s else None,
                "in_process_cpu_s": local_cpu,
                "in_process_cpu_s_median": round(statistics.median(local_cpu), 2),
                "same_picks": [
                    [(x["pixel"], x["outcome"]) for x in a["per_attempt"]] == [(x["pixel"], x["outcome"]) for x in b["per_attempt"]]
                    for a, b in zip(local, summaries, strict=True)
                ],
                "target_ratio": TARGET_RATIO,
                "target_met": graph_s / local_s <= TARGET_RATIO,
            }
        )
    )


if __name__ == "__main__":
    main()
