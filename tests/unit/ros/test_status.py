"""`pickcell status`'s reading of /diagnostics statuses: what counts as healthy, one line per node."""

import os
import subprocess
import sys
from pathlib import Path

from pickcell.graph.status import NodeHealth, healthy
from pickcell_core.health import ERROR, OK, WARN


def test_healthy_needs_a_reporting_node_and_every_reporter_ok() -> None:
    ok = NodeHealth("/cell_0/camera", OK, "OK", {"frames": "4", "frames_per_s": "2.00", "refused": "0"})
    silent = NodeHealth("/probe")
    assert healthy([ok, silent]) and not healthy([silent]) and not healthy([])
    assert not healthy([ok, NodeHealth("/cell_0/executor", WARN, "refused goal: stale frame", {"refused": "1"})])
    assert not healthy([ok, NodeHealth("/trainer", ERROR, "its camera sends 160x160 px images")])
    assert silent.level_name == "no diagnostics" and ok.level_name == "OK"
    assert ok.summary() == "frames 2.00/s"
    assert NodeHealth("/e", WARN, "", {"goals_per_s": "0.50", "refused": "3"}).summary() == "goals 0.50/s, 3 refused"


def test_status_without_a_domain_says_which_option_gives_it() -> None:
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    proc = subprocess.run([str(Path(sys.executable).with_name("pickcell")), "status"], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--domain-id" in proc.stderr
