"""What a receiver refused of what its peers sent, counted by sender and field, and when to
say so: a hostile or broken peer can send thousands of bad messages a second, and one log
line per message would drown the log (and the CPU). Pure Python, time passed in.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

LOG_PERIOD_S = 5.0  # at most one log line per (sender, field) this often


@dataclass(frozen=True)
class Refusal:
    """Why a message was refused: the field at fault and what is wrong with it."""

    field: str
    reason: str


@dataclass
class Refusals:
    """Refusals counted by (sender, field); ``note`` says whether this one is to be logged:
    the first of its kind, then at most once every ``period_s``."""

    period_s: float = LOG_PERIOD_S
    counts: Counter = field(default_factory=Counter)
    logged_s: dict[tuple[str, str], float] = field(default_factory=dict)

    def note(self, sender: str, what: str, now_s: float) -> bool:
        """Count a refusal of ``what`` (a topic's field) from ``sender``; True if it is to be logged."""
        key = (sender, what)
        self.counts[key] += 1
        last_s = self.logged_s.get(key)
        if last_s is not None and now_s - last_s < self.period_s:
            return False
        self.logged_s[key] = now_s
        return True

    def total(self) -> int:
        """Every refusal so far."""
        return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        """'sender: field' -> count, the most refused first."""
        return {f"{sender}: {what}": n for (sender, what), n in self.counts.most_common()}
