"""A cell's simulated clock as its nodes follow it, whoever else publishes on its topic.

Under use_sim_time each node of a cell takes its time from the cell's clock topic, which
only the cell's executor is meant to publish. ROS takes every message on it: a second
publisher stuck at 0 would drag each node's clock back to 0 with every message, and every
frame of the cell would then lie in that clock's future and be refused. Messages are
judged by their times, the cell's clock running forward only (its executor's physics
steps), so

- a time at or after the clock's is followed (one more than MAX_JUMP_AHEAD_S ahead is
  followed and reported: only a newer clock can never make a frame look too new);
- a time before it (a publisher stuck at an older time, or running backwards) is not
  followed, and reported: the first, then at most one report every REPORT_EVERY_S, with
  the count so far;
- once the clock has had no message at or after it for QUIET_S (its executor died and
  started again from 0, its heartbeat gone meanwhile), the next older time is taken: a
  restart, reported;
- where the sender is known (its publisher GID, ``pickcell.senders``), a publisher other
  than the cell's executor whose times were not followed REFUSE_AFTER times is refused from
  then on, whatever it sends (reported once, by name).

Pure Python, wall time (monotonic seconds) passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

NS_PER_S = 10**9
QUIET_S = 5.0  # without a message at or after the clock this long, the clock restarts with the next older time
REPORT_EVERY_S = 5.0  # at most one report of times not followed this often
MAX_JUMP_AHEAD_S = 60.0  # a jump ahead by more is reported (and followed)
REFUSE_AFTER = 10  # times of another publisher than the cell's executor not followed before it is refused


@dataclass(frozen=True)
class ClockVerdict:
    """What to do with one clock message: follow it (set the clock to ``time_ns``), and what
    to report ('' if nothing)."""

    follow: bool
    time_ns: int = 0
    report: str = ""


@dataclass
class ClockMonitor:
    """Follows one cell's clock from the messages on its topic (see the module's docstring)."""

    executor: str = ""  # the cell's executor (its full node name): never refused as a publisher
    quiet_s: float = QUIET_S
    report_every_s: float = REPORT_EVERY_S
    time_ns: int | None = None  # the clock as followed (None: no message yet)
    alive_s: float = -math.inf  # when the last message at or after the clock came
    refused: int = 0  # messages not followed so far
    last_refused_ns: int | None = None
    reported_s: float = -math.inf
    misses: dict[str, int] = field(default_factory=dict)  # publisher -> its times not followed
    refused_senders: set[str] = field(default_factory=set)

    def offer(self, sec: int, nanosec: int, now_s: float, sender: str = "") -> ClockVerdict:
        """Judge a clock message of ``sec``.``nanosec`` that arrived at ``now_s`` from
        ``sender`` (a publisher's name; '' if not known)."""
        if sender in self.refused_senders:
            self.refused += 1
            return ClockVerdict(False)
        verdict = self.judge(sec, nanosec, now_s)
        if verdict.follow or not sender or sender == self.executor:
            return verdict
        self.misses[sender] = self.misses.get(sender, 0) + 1
        if self.misses[sender] < REFUSE_AFTER:
            return verdict
        self.refused_senders.add(sender)
        return ClockVerdict(False, report=f"refusing {sender} from now on: {REFUSE_AFTER} of its times not followed")

    def judge(self, sec: int, nanosec: int, now_s: float) -> ClockVerdict:
        """Follow a time or not, by the times alone."""
        if sec < 0 or not 0 <= nanosec < NS_PER_S:
            return self.refuse(None, now_s, f"sent a malformed time {sec} s {nanosec} ns")
        t_ns = sec * NS_PER_S + nanosec
        if self.time_ns is None or t_ns >= self.time_ns:
            ahead_s = 0.0 if self.time_ns is None else (t_ns - self.time_ns) / NS_PER_S
            self.time_ns, self.alive_s = t_ns, now_s
            report = f"jumped ahead {ahead_s:.1f} s to {seconds(t_ns)}" if ahead_s > MAX_JUMP_AHEAD_S else ""
            return ClockVerdict(True, t_ns, report)
        if now_s - self.alive_s >= self.quiet_s:
            report = f"restarted at {seconds(t_ns)} (no time at or after {seconds(self.time_ns)} for {now_s - self.alive_s:.1f} s)"
            self.time_ns, self.alive_s = t_ns, now_s
            return ClockVerdict(True, t_ns, report)
        what = f"stuck at {seconds(t_ns)}" if t_ns == self.last_refused_ns else f"back to {seconds(t_ns)}"
        return self.refuse(t_ns, now_s, what)

    def refuse(self, t_ns: int | None, now_s: float, what: str) -> ClockVerdict:
        """Count a message not followed; its report if one is due."""
        self.refused += 1
        self.last_refused_ns = t_ns
        if now_s - self.reported_s < self.report_every_s:
            return ClockVerdict(False)
        self.reported_s = now_s
        clock = "no time yet" if self.time_ns is None else seconds(self.time_ns)
        return ClockVerdict(False, report=f"{what}, the cell's clock is at {clock}: not followed [{self.refused} not followed so far]")


def seconds(t_ns: int) -> str:
    """A time as '12.345 s'."""
    return f"{t_ns / NS_PER_S:.3f} s"
