"""The one way every pickcell node starts, spins and stops (the ros2/examples shape)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.timer import Timer

from pickcell.params import ParameterError

EXIT_BAD_PARAMETERS = 2
SUPERVISOR_PID = "PICKCELL_SUPERVISOR_PID"  # set by the pickcell command that starts a node (processes.Graph)
PR_SET_PDEATHSIG = 1  # prctl(2)


def die_with_supervisor() -> None:
    """A node started by a pickcell command gets SIGTERM when that command dies (even by
    SIGKILL), and exits at once if it is gone already: no orphan node stays on the graph's
    domain. Nodes started otherwise (ros2 run, ros2 launch) are left alone."""
    supervisor = os.environ.get(SUPERVISOR_PID, "")
    if not supervisor.isdigit() or not sys.platform.startswith("linux"):
        return
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != int(supervisor):
        sys.exit(f"the pickcell command that started this node (pid {supervisor}) is gone")


def steady_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Timer:
    """A timer on the steady clock, for a node's house-keeping (polling the graph, timeouts):
    under use_sim_time the node's clock is the cell's simulated one, which stands still while
    the world does."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def run(make_node: Callable[[], Node], threads: int = 1, spin: Callable[[Node, Executor], None] | None = None) -> None:
    """rclpy.init -> node -> spin (``executor.spin()``, or ``spin(node, executor)``) until
    Ctrl-C or shutdown -> clean up; a node whose parameters are refused exits with
    EXIT_BAD_PARAMETERS and the reason on stderr."""
    die_with_supervisor()
    rclpy.init(args=sys.argv)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        if spin is None:
            executor.spin()
        else:
            spin(node, executor)
    except ParameterError as err:
        print(f"[ERROR] {err}", file=sys.stderr, flush=True)
        sys.exit(EXIT_BAD_PARAMETERS)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
