"""The seeds of a run's training episodes: first_seed, first_seed + 1, ... in the order
episodes start, a seed handed back (its episode's cell went away) going first to the next
episode that starts. Shared by the in-process loop (``train_rl``) and the trainer node."""

from __future__ import annotations


class SeedQueue:
    """Training seeds in start order; ``started`` episodes took one already (a resumed run's)."""

    def __init__(self, first_seed: int, started: int = 0) -> None:
        self.first_seed = first_seed
        self.started = started  # seeds handed out in order so far: the next is first_seed + started
        self.redo: list[int] = []  # seeds of episodes whose cell went away: the next episodes start them
        self.last = -1  # the seed handed out last (-1: none yet)

    def next(self) -> int:
        """The seed of the next episode to start: one handed back, oldest first, else a new one."""
        if self.redo:
            self.last = self.redo.pop(0)
        else:
            self.last, self.started = self.first_seed + self.started, self.started + 1
        return self.last

    def hand_back(self, seed: int) -> None:
        """The episode of ``seed`` was not learned from: the next episode that starts plays it."""
        self.redo.append(seed)

    def used(self) -> list[int]:
        """Every seed handed out so far (what the checkpoints record as ``seeds_used``)."""
        return list(range(self.first_seed, self.first_seed + self.started))
