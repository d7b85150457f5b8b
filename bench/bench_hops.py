"""Where a pick's time goes in the node graph, hop by hop (timestamps across processes); one JSON object.

One expert episode through the graph (executor, camera, expert, reward as processes), watched by
a probe node on the same machine and clock: for every pick k after the first, the frame it was
chosen on was requested at the previous pick's view clear (the frame's stamp, the executor's
clock), reached the probe (as it reaches the actor), the actor's choice came out (its
``expert/pick``), and the executor's next goal started running (its first feedback). Medians,
in ms:

- render: frame stamp -> colour frame received (the camera's mirror, render, publish, one hop);
- choose: colour frame received -> the actor's pick received (the actor's parts, choice, one hop);
- motion_left: frame stamp -> the previous attempt's end (the arm's motion the render overlaps);
- late: the previous attempt's end -> the actor's pick received (> 0: the executor waited for it);
- start: the previous attempt's end -> the next goal's first feedback (all the serial cost
  between two picks: the late choice, the goal's round trip, the executor's checks);
- pick: first feedback -> the attempt's end.

    .venv/bin/python bench/bench_hops.py [--seed 0] [--state-rate-hz HZ]

(bench/run_all.py runs it alone and beside one busy-loop process per core: hops, hops_loaded.)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from pickcell.graph import processes
from pickcell.qos import RESULTS
from pickcell_core.sim import constants as C
from pickcell_core.topics import COLOR_TOPIC
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import PickPoint, PickResult
from pickcell_interfaces.srv import ResetScene

NS = "/cell_0"


def ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def watch_episode(probe: Node, graph: processes.Graph, seed: int) -> dict[str, list]:
    """Receive times (ns) of every frame, pick, result and first feedback of one episode."""
    seen: dict[str, list] = {"frames": [], "picks": [], "results": [], "starts": []}
    started: set[bytes] = set()

    def on_feedback(msg) -> None:
        goal = bytes(msg.goal_id.uuid)
        if goal not in started:
            started.add(goal)
            seen["starts"].append(time.time_ns())

    probe.create_subscription(
        Image, f"{NS}/{COLOR_TOPIC}", lambda m: seen["frames"].append((ns(m.header.stamp), time.time_ns())), qos_profile_sensor_data
    )
    probe.create_subscription(PickPoint, f"{NS}/expert/pick", lambda m: seen["picks"].append((ns(m.header.stamp), time.time_ns())), 100)
    probe.create_subscription(
        PickResult, f"{NS}/pick_result", lambda m: seen["results"].append((ns(m.frame_stamp), ns(m.header.stamp))), RESULTS
    )
    probe.create_subscription(ExecutePick.Impl.FeedbackMessage, f"{NS}/execute_pick/_action/feedback", on_feedback, 100)
    reset = probe.create_client(ResetScene, f"{NS}/reset_scene")
    while not (reset.service_is_ready() and probe.count_publishers(f"{NS}/expert/pick") >= 1):
        graph.check()
        rclpy.spin_once(probe, timeout_sec=0.1)
    time.sleep(2.0)  # every subscription matched
    future = reset.call_async(ResetScene.Request(seed=seed, mode="side"))
    deadline = time.monotonic() + 600
    while len(seen["results"]) < C.ATTEMPTS_PER_EPISODE and time.monotonic() < deadline:
        graph.check()
        rclpy.spin_once(probe, timeout_sec=0.05)
    assert future.done() and len(seen["results"]) >= 1, "the episode did not run"
    return seen


def hops(seen: dict[str, list]) -> dict[str, float]:
    """The medians of the module's docstring, ms."""
    frames, picks = dict(seen["frames"]), dict(seen["picks"])
    results, starts = seen["results"], seen["starts"]
    rows = {k: [] for k in ("render", "choose", "motion_left", "late", "start", "pick")}
    for k in range(1, min(len(results), len(starts))):
        stamp, prev_end = results[k][0], results[k - 1][1]
        if stamp not in frames or stamp not in picks:
            continue  # (a best-effort frame the probe missed)
        rows["render"].append(frames[stamp] - stamp)
        rows["choose"].append(picks[stamp] - frames[stamp])
        rows["motion_left"].append(prev_end - stamp)
        rows["late"].append(picks[stamp] - prev_end)
        rows["start"].append(starts[k] - prev_end)
        rows["pick"].append(results[k][1] - starts[k])
    return {k: round(statistics.median(v) / 1e6, 2) for k, v in rows.items() if v} | {"picks_measured": len(rows["pick"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--state-rate-hz", type=float, help="the executor's state_rate_hz (default: its parameter file's)")
    args = parser.parse_args()
    domain = 150 + os.getpid() % 50
    with tempfile.TemporaryDirectory() as logs:
        executor = [] if args.state_rate_hz is None else ["-p", f"state_rate_hz:={args.state_rate_hz}"]
        graph = processes.Graph(cells=1, actor="expert", domain_id=domain, log_dir=Path(logs), node_args={"executor": executor})
        processes.init_ros(domain)
        probe = Node("hops_probe")
        try:
            graph.start()
            seen = watch_episode(probe, graph, args.seed)
        finally:
            graph.stop()
            probe.destroy_node()
            rclpy.try_shutdown()
    print(json.dumps({"bench": "hops", "seed": args.seed, "state_rate_hz": args.state_rate_hz, "cpu": processes_cpu(), **hops(seen)}))


def processes_cpu() -> str:
    """The CPU's model name (/proc/cpuinfo)."""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


if __name__ == "__main__":
    main()
