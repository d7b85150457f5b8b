"""An actor's ``execute_pick`` goals: sent for a pixel of a frame, counted, and their ends reported."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.action import ActionClient
from rclpy.node import Node

from pickcell.diagnostics import Diagnostics
from pickcell_core.frames_kept import Stamp
from pickcell_interfaces.action import ExecutePick


class PickGoals:
    """Goals to the cell's executor; ``ended(message)`` is called when each one is over."""

    def __init__(self, node: Node, diagnostics: Diagnostics, ended: Callable[[str], None]) -> None:
        self.client = ActionClient(node, ExecutePick, "execute_pick")
        self.diagnostics, self.ended, self.logger = diagnostics, ended, node.get_logger()
        self.in_flight = 0  # goals on their way or running
        self.generation = 0  # goals sent before the last ``forget`` end uncounted

    def send(self, stamp: Stamp, pixel: tuple[int, int]) -> None:
        """A goal for ``pixel`` (row, col) of the frame of ``stamp``."""
        self.in_flight += 1
        self.diagnostics.count("goals")
        goal = ExecutePick.Goal(row=float(pixel[0]), col=float(pixel[1]))
        goal.frame_stamp.sec, goal.frame_stamp.nanosec = stamp
        generation = self.generation
        self.client.send_goal_async(goal).add_done_callback(lambda future: self.on_sent(future, generation))

    def forget(self) -> None:
        """A new episode started: goals still in flight are of the last one (one sent to an
        executor that died never ends), so none is waited for."""
        self.in_flight, self.generation = 0, self.generation + 1

    def on_sent(self, future, generation: int) -> None:
        handle = future.result()
        if not handle.accepted:
            self.diagnostics.count("goals_refused_by_executor")
            self.end("the executor refused the goal", generation)
            return
        handle.get_result_async().add_done_callback(lambda done: self.end(done.result().result.message, generation))

    def end(self, message: str, generation: int) -> None:
        self.logger.debug(f"pick ended: {message}")
        if generation == self.generation:
            self.in_flight -= 1
        self.ended(message)
