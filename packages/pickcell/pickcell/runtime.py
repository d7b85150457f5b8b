"""The one way every pickcell node starts, spins and stops (the ros2/examples shape)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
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


def run(
    make_node: Callable[[], Node],
    threads: int = 1,
    spin: Callable[[Node, Executor], None] | None = None,
    executor_type: type[Executor] | None = None,
    drain_s: float = 0.0,
) -> None:
    """rclpy.init -> node -> spin (``executor.spin()``, or ``spin(node, executor)``; the
    executor an ``executor_type`` if given) until Ctrl-C or shutdown -> clean up; a node
    whose parameters are refused exits with EXIT_BAD_PARAMETERS and the reason on stderr.
    With ``drain_s`` > 0, SIGINT/SIGTERM first let the node take what already reached it
    (until nothing is waiting, at most drain_s): a recorder keeps the messages queued at
    its signal."""
    die_with_supervisor()
    if drain_s > 0:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        spin = drain_on_signal(drain_s)
    else:
        rclpy.init(args=sys.argv)
    node = None
    try:
        node = make_node()
        if executor_type is not None:
            executor = executor_type()
        else:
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


def drain_on_signal(drain_s: float, poll_s: float = 0.1, idle_s: float = 0.05) -> Callable[[Node, Executor], None]:
    """A spin that ends on SIGINT/SIGTERM after taking what is already queued: callbacks
    run until none is ready for idle_s, or for at most drain_s after the signal."""
    signalled: list[int] = []

    def spin(node: Node, executor: Executor) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda number, _frame: signalled.append(number))
        while not signalled and rclpy.ok():
            executor.spin_once(timeout_sec=poll_s)
        deadline = time.monotonic() + drain_s
        while rclpy.ok() and time.monotonic() < deadline:
            try:
                handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=idle_s)
            except TimeoutException:
                return
            handler()
            handler.result()

    return spin
