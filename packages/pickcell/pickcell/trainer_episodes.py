"""The trainer node's episodes on its cells: started on idle cells (the core's ``start_up``
decision), begun on their executors' STARTED events, ended on their end events, started over
when a cell stalls; and the wait for the cells asked for (the core's ``CellWait``)."""

from __future__ import annotations

import time

from rclpy.task import Future

from pickcell.senders import participant
from pickcell_core.learning.cell_start import START_OVER, backlog_full, start_up
from pickcell_core.refusals import Refusal
from pickcell_interfaces.msg import EpisodeEvent
from pickcell_interfaces.srv import ResetScene


class EpisodeDriver:
    """The trainer node's episodes (a part of ``TrainerNode``)."""

    def drive(self) -> None:
        """Start an episode on every idle cell while steps remain and at most an episode's
        results, of all cells together, wait for the learner (``backlog_full``), once every
        cell asked for is there (remote_cells); start a stalled one over; finish when done."""
        if self.exit_code is not None:
            raise SystemExit(self.exit_code)
        if self.learner.step >= self.p["steps"]:
            self.finish()
        self.send_schedules()
        self.check_failure_rules()
        if backlog_full(self.cells) or self.waited_too_long():
            return
        asked = self.p["cells"] + self.p["remote_cells"]
        for action, c in start_up(self.cells, time.monotonic(), self.p["stall_timeout_s"], asked, self.begun, self.can_start):
            if action == START_OVER:
                self.start_over(c)
            else:
                self.start_episode(c)

    def can_start(self, c: int) -> bool:
        """Cell ``c``'s reset service answers and a policy node listens to its frames."""
        return self.links[c].reset_client.service_is_ready() and self.policy_listens(c)

    def waited_too_long(self) -> bool:
        """True (and the run ends, exit code 1, saying what it found) once it has waited
        cells_wait_s for the cells asked for to count (before they all did once) or, later,
        for any cell that counts and whose reset service is there."""
        have = sum(self.cells[c].counted and self.links[c].reset_client.service_is_ready() for c in self.live_cells())
        target = self.wait.target()
        if not self.wait.gave_up(have, time.monotonic()):
            return False
        waiting = [c for c in self.live_cells() if not self.cells[c].counted]
        candidates = "; ".join(f"{self.cells[c].ns}: {self.why_not_counted(c)}" for c in waiting)
        self.get_logger().error(
            f"gave up after {self.p['cells_wait_s']:.0f} s: {have} of the {target} cells asked for answer like cells "
            f"(camera_info from its camera, episode events from its executor, a reset answered by an episode); "
            f"candidates: {candidates or 'none'}; dropped: {', '.join(sorted(self.dropped_ns)) or 'none'}"
        )
        self.exit_code = 1
        return True

    def why_not_counted(self, c: int) -> str:
        """Why candidate cell ``c`` has not started an episode."""
        if not self.links[c].reset_client.service_is_ready():
            return "its reset_scene is gone"
        if self.cells[c].resetting:
            return "its reset is not answered by an episode"
        return "no policy node listens to its frames" if not self.policy_listens(c) else "not asked yet"

    def start_episode(self, c: int, seed: int | None = None) -> None:
        """Reset cell ``c`` to a new episode: of ``seed`` (one started over), of a seed whose
        cell went away, or of the next seed."""
        cell, links = self.cells[c], self.links[c]
        seed = self.seeds.next() if seed is None else seed
        self.begun = True
        cell.ask_reset(seed, time.monotonic())
        links.reset_future = links.reset_client.call_async(ResetScene.Request(seed=seed, mode=self.p["mode"]))
        links.reset_future.add_done_callback(lambda f, c=c: self.on_reset(c, f))

    def on_reset(self, c: int, future: Future) -> None:
        """The reset's answer. Only the cell's executor's STARTED event begins the episode (a
        second server on the service's name can answer first, either way); a refusal is
        logged, and a candidate cell that refuses is dropped."""
        cell, answer = self.cells[c], future.result()
        if future is not self.links[c].reset_future or not cell.resetting or cell.gone:
            return  # a reset given up on (and sent again), or answered by the executor's event already
        if not answer.success:
            self.refuse(f"{cell.ns}/reset_scene", "its server", Refusal("success", f"the reset was refused: {answer.message[:200]!r}"))
            if not cell.counted and c >= self.p["cells"]:
                self.drop_cell(c, f"it refused a reset: {answer.message[:200]!r}")

    def start_over(self, c: int) -> None:
        """Cell ``c`` showed nothing for stall_timeout_s while it played: its reset or its
        episode is lost (its executor died); drop what is left of the episode and start it
        over with its seed, or, if the cell is gone (no reset service), leave the seed to the
        next cell that starts an episode."""
        cell, links, stall_s = self.cells[c], self.links[c], self.p["stall_timeout_s"]
        if cell.resetting and not cell.counted and c >= self.p["cells"]:
            links.reset_client.remove_pending_request(links.reset_future)
            self.drop_cell(c, f"no episode started in {stall_s:.0f} s after its reset")
            return
        if cell.resetting:
            links.reset_client.remove_pending_request(links.reset_future)
        dropped = cell.give_up()
        lost = "its reset was not answered" if dropped is None else f"its episode is lost, {dropped} results not learned from dropped"
        quiet = f"nothing for {stall_s:.0f} s"
        if not links.reset_client.service_is_ready():
            self.seeds.hand_back(cell.leave())
            self.get_logger().warning(f"{cell.ns} is gone ({quiet}; {lost}): seed {cell.seed} goes to the next cell that starts")
            return
        self.get_logger().warning(f"{cell.ns}: {quiet} ({lost}; did its executor restart?): seed {cell.seed} starts over")
        self.start_episode(c, cell.seed)

    def on_episode(self, c: int, msg: EpisodeEvent, gid: bytes) -> None:
        """The cell's executor started an episode (the one asked for, if it is of its seed and
        newer than what it announced before the reset went out: its results and end count only
        from the process of publisher ``gid``) or ended one."""
        cell = self.cells[c]
        if msg.event == EpisodeEvent.STARTED:
            if cell.on_started(msg.episode, msg.seed, gid):
                cell.begin(msg.episode, participant(gid), time.monotonic())
                self.get_logger().info(f"{cell.ns}: episode {msg.episode} started (seed {cell.seed})")
            return
        if msg.event != EpisodeEvent.ENDED or not cell.ends(msg.episode, msg.seed):
            return
        refusal = cell.transitions.end_refusal(msg.attempts) or cell.participant_refusal(participant(gid))
        if refusal is not None:
            self.refuse(f"{cell.ns}/episode", f"{cell.ns}/executor", refusal)
            return
        cell.end(msg.attempts, time.monotonic())
