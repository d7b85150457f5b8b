"""A node's health, as it reports it on /diagnostics: what it handled, what it refused and
why, its last error, and a level from what happened lately.

The level is ERROR while a standing problem holds (the node cannot do its work: a camera
it cannot act on) or if an error came within the last RECENT_S, WARN if a refusal did, else
OK (diagnostic_msgs/DiagnosticStatus's levels). Times are passed in (seconds of a steady
clock), so that the rules are tested without a clock; rates are per second between two
reports.
"""

from __future__ import annotations

import math
from collections import Counter

OK, WARN, ERROR = 0, 1, 2  # DiagnosticStatus.OK / WARN / ERROR
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", 3: "STALE"}
RECENT_S = 10.0  # a refusal or an error this recent sets the level
MAX_TEXT = 200  # characters of a reason or an error kept


class Health:
    """Counters and the last refusal and error of one node."""

    def __init__(self) -> None:
        self.handled: Counter[str] = Counter()  # what the node did: frames, goals, requests ...
        self.refused: Counter[str] = Counter()  # what it refused, by kind
        self.values: dict[str, str] = {}  # node-specific facts (weights step, episode ...)
        self.last_refusal, self.last_error = "", ""
        self.problem = ""  # a standing condition that keeps the node from its work ('' if none)
        self.refused_at_s = self.error_at_s = -math.inf
        self.reported: tuple[float, Counter[str]] | None = None  # (when, handled then) of the last report

    def count(self, what: str, n: int = 1) -> None:
        """``n`` more of ``what`` handled."""
        self.handled[what] += n

    def refuse(self, kind: str, reason: str, now_s: float) -> None:
        """A message, goal or request of ``kind`` refused for ``reason``."""
        self.refused[kind] += 1
        self.last_refusal, self.refused_at_s = f"{kind}: {reason}"[:MAX_TEXT], now_s

    def fail(self, message: str, now_s: float) -> None:
        """Something went wrong that is not a peer's input (the node cannot do its work)."""
        self.last_error, self.error_at_s = message[:MAX_TEXT], now_s

    def level(self, now_s: float) -> int:
        if self.problem or now_s - self.error_at_s <= RECENT_S:
            return ERROR
        return WARN if now_s - self.refused_at_s <= RECENT_S else OK

    def report(self, now_s: float) -> tuple[int, str, dict[str, str]]:
        """(level, message, key values) now: totals and rates of what was handled, refusals by
        kind, the last refusal and error, the node's own values."""
        level = self.level(now_s)
        message = {ERROR: self.problem or self.last_error, WARN: f"refused {self.last_refusal}", OK: "OK"}[level]
        values = {what: str(n) for what, n in sorted(self.handled.items())}
        if self.reported is not None and now_s > self.reported[0]:
            then_s, before = self.reported
            values |= {f"{what}_per_s": f"{(n - before[what]) / (now_s - then_s):.2f}" for what, n in sorted(self.handled.items())}
        values |= {f"refused_{kind}": str(n) for kind, n in sorted(self.refused.items())}
        values |= {"refused": str(self.refused.total()), "last_refusal": self.last_refusal, "last_error": self.last_error}
        self.reported = (now_s, Counter(self.handled))
        return level, message, values | self.values
