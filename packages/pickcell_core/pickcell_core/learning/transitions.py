"""Transitions from a cell's streams: frames and pick results, as they arrive over the node
graph, paired into (s, a, f, s', terminated, truncated).

A pick result names the stamp of the frame its pixel was chosen on (s); s' is the first
frame after it. Results wait until their s' has arrived; a result whose s is no longer kept
(or was never received) is dropped and counted. Results of an episode whose start has not
been seen yet (the cell can answer its first pick before the learner reads the reset's
answer) wait for it; those of episodes older than every one started are dropped. Pure
Python: the trainer node feeds it from its subscriptions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pickcell_core.task import episode_end

FRAMES_KEPT = 200  # colour frames buffered per cell while the learner updates

Stamp = tuple[int, int]  # (sec, nanosec): ordered


@dataclass(frozen=True)
class PickRecord:
    """What the trainer needs of one pick result."""

    episode: int  # the executor's episode number
    step: int  # the attempt's index in its episode, from 0
    frame: Stamp  # stamp of the frame the pixel was chosen on
    pixel: tuple[int, int]
    reward: float  # the task reward f
    outcome: str  # an Outcome value
    parcels_left: int
    source: object = field(default=None, compare=False)  # what it came from (the trainer: its message)


@dataclass
class Transition:
    """One step of a cell, ready for the replay."""

    obs: np.ndarray
    pixel: tuple[int, int]
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    outcome: str
    first: bool  # the first transition of its episode: obs starts the replay's stream
    record: PickRecord

    @property
    def last(self) -> bool:
        """The episode ended with this step."""
        return self.terminated or self.truncated


@dataclass
class CellTransitions:
    """One cell's frames and pending results, paired into transitions in step order. The
    cell may start its next episode while results of the last one still wait for the learner
    (``complete``): they stay queued, in order, and the replay sees one episode after the other."""

    frames_kept: int = FRAMES_KEPT
    frames: dict[Stamp, np.ndarray] = field(default_factory=dict)
    pending: list[PickRecord] = field(default_factory=list)
    episode: int | None = None  # the newest episode started
    episodes: set[int] = field(default_factory=set)  # every episode started: their results count
    last_out: int | None = None  # episode of the last transition that went out
    received: int = 0  # results of the newest episode received so far
    dropped: int = 0  # results whose frame was lost

    def start(self, episode: int) -> None:
        """A new episode of the cell began (its reset was answered). Results of earlier
        episodes still without a next frame lost it (the new episode's frames must not
        become their s'): they are dropped and counted."""
        newest = max(self.frames, default=None)
        lost = [r for r in self.pending if r.episode != episode and (newest is None or newest <= r.frame)]
        self.dropped += len(lost)
        self.episode = episode
        self.episodes.add(episode)
        self.pending = [r for r in self.pending if r.episode in self.episodes and r not in lost]
        self.received = sum(r.episode == episode for r in self.pending)

    def drop(self, episode: int) -> int:
        """Give ``episode`` up (its cell's world was lost): its results not learned from yet
        are dropped and counted; the number."""
        lost = [r for r in self.pending if r.episode == episode]
        self.pending = [r for r in self.pending if r.episode != episode]
        self.dropped += len(lost)
        if self.episode == episode:
            self.episode, self.received = None, 0
        return len(lost)

    def add_frame(self, stamp: Stamp, rgb: np.ndarray) -> None:
        """A colour frame; only the newest ``frames_kept`` are kept."""
        self.frames[stamp] = rgb
        if len(self.frames) > self.frames_kept:
            for old in sorted(self.frames)[: len(self.frames) - self.frames_kept]:
                del self.frames[old]

    def add_result(self, record: PickRecord) -> None:
        """A pick result (rejected goals are not results: leave them out)."""
        self.pending.append(record)
        self.received += record.episode == self.episode

    def complete(self, attempts: int, backlog: int | None = None) -> bool:
        """True once all ``attempts`` results of the newest episode (its end event says how
        many) and the frame after its last came in, and at most ``backlog`` results wait for
        the learner: the cell can start its next episode without losing or mixing one."""
        mine = [r for r in self.pending if r.episode == self.episode]
        if self.received < attempts or (backlog is not None and len(self.pending) > backlog):
            return False
        return not mine or any(k > mine[-1].frame for k in self.frames)

    def waiting_for_frame(self) -> bool:
        """True if the last pending result of the newest episode waits for its s' (no later
        frame yet): only a frame that is still to come can complete the episode."""
        mine = [r for r in self.pending if r.episode == self.episode]
        return bool(mine) and not any(k > mine[-1].frame for k in self.frames)

    def ready(self, limit: int | None = None) -> list[Transition]:
        """The transitions whose s' has arrived, in order (at most ``limit``); lost ones are
        counted in ``dropped``. Results of an episode not started yet are left waiting."""
        out, i = [], 0
        while i < len(self.pending) and (limit is None or len(out) < limit):
            record = self.pending[i]
            if record.episode not in self.episodes:
                if self.episode is None or record.episode > self.episode:
                    i += 1  # its episode's start (the reset's answer) is not in yet
                else:
                    del self.pending[i]  # an episode older than the newest, never started here
                continue
            later = [k for k in self.frames if k > record.frame]
            if not later:
                break  # s' is not in yet
            del self.pending[i]
            if record.frame not in self.frames:
                self.dropped += 1
                continue
            terminated, truncated = episode_end(record.step + 1, record.parcels_left)
            obs, next_obs = self.frames[record.frame], self.frames[min(later)]
            first = record.episode != self.last_out
            out.append(Transition(obs, record.pixel, record.reward, next_obs, terminated, truncated, record.outcome, first, record))
            self.last_out = record.episode
        return out
