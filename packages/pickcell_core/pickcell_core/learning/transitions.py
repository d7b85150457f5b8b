"""Transitions from a cell's streams: frames and pick results, as they arrive over the node
graph, paired into (s, a, f, s', terminated, truncated).

A pick result names the stamp of the frame its pixel was chosen on (s); s' is the first
frame after it. Results wait until their s' has arrived; a result whose s is no longer kept
(or was never received) is dropped and counted. Results of an episode whose start has not
been seen yet (the cell can answer its first pick before the learner reads the reset's
answer) wait for it; those of episodes older than every one started are dropped.

Nothing a peer sends reaches the learner unchecked: ``CellTransitions.refusal`` says why a
result cannot be the next step of its episode (a pixel off the image, a step or a parcel
count its episode cannot have, a reward that is not f of its outcome, a result of an episode
that already ended), ``end_refusal`` the same of an episode's end. Pure Python: the trainer
node feeds it from its subscriptions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pickcell_core.frames_kept import keep_newest
from pickcell_core.refusals import Refusal
from pickcell_core.sim import constants as C
from pickcell_core.sim.primitives import Outcome
from pickcell_core.task import accuracy_error_problem, episode_end, task_reward

FRAMES_KEPT = 200  # colour frames buffered per cell while the learner updates

Stamp = tuple[int, int]  # (sec, nanosec): ordered
OUTCOMES = tuple(o.value for o in Outcome)
REWARD_TOLERANCE = 1e-5  # f travels as a float32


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
    accuracy_error_m: float = 0.0  # of a success; f = task_reward(success, accuracy_error_m)
    source: object = field(default=None, compare=False)  # what it came from (the trainer: its message)


def record_refusal(record: PickRecord, size_px: int) -> Refusal | None:
    """Why ``record`` cannot be a pick result of a cell whose images are ``size_px`` wide,
    judged on its own fields (None if it can)."""
    row, col = record.pixel
    if record.outcome not in OUTCOMES:
        return Refusal("outcome", f"outcome {record.outcome!r} is not one of {OUTCOMES}")
    if not (0 <= row < size_px and 0 <= col < size_px):
        return Refusal("row/col", f"pixel ({row}, {col}) lies outside the {size_px}x{size_px} px image")
    if not 0 <= record.step < C.ATTEMPTS_PER_EPISODE:
        return Refusal("step", f"step {record.step} is not in [0, {C.ATTEMPTS_PER_EPISODE})")
    if not 0 <= record.parcels_left <= C.N_PARCELS:
        return Refusal("parcels_left", f"parcels_left {record.parcels_left} is not in [0, {C.N_PARCELS}]")
    if not 0 <= record.frame[1] < 10**9 or record.frame[0] < 0:
        return Refusal("frame_stamp", f"frame stamp {record.frame} is not a time")
    if problem := accuracy_error_problem(record.outcome == Outcome.SUCCESS, record.accuracy_error_m):
        return Refusal("accuracy_error_m", problem)
    f = task_reward(record.outcome == Outcome.SUCCESS, record.accuracy_error_m)
    if not math.isfinite(record.reward) or abs(record.reward - f) > REWARD_TOLERANCE:
        return Refusal("task_reward", f"task_reward {record.reward} is not f = {f:.6f} of a {record.outcome} ({record.accuracy_error_m} m)")
    return None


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
    removed_per_attempt: int = 0  # parcels every attempt takes away at least (1 under the failure rule discard)
    frames: dict[Stamp, np.ndarray] = field(default_factory=dict)
    pending: list[PickRecord] = field(default_factory=list)
    episode: int | None = None  # the newest episode started
    episodes: set[int] = field(default_factory=set)  # every episode started: their results count
    last_out: int | None = None  # episode of the last transition that went out
    received: int = 0  # results of the newest episode received so far
    dropped: int = 0  # results whose frame was lost
    last: dict[int, tuple[int, int]] = field(default_factory=dict)  # episode -> (step, parcels_left) of its newest result
    closed: set[int] = field(default_factory=set)  # episodes whose last result came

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
        keep_newest(self.frames, self.frames_kept)

    def refusal(self, record: PickRecord, size_px: int) -> Refusal | None:
        """Why ``record`` cannot be the next result of its episode (None if it can: then
        ``add_result`` it): a bad field (``record_refusal``), an episode that already ended, a
        step that does not come after the newest one, or a parcel count the steps between
        cannot give: parcels never come back (the wall starts full) and each attempt takes
        ``removed_per_attempt`` away at least. There is no bound the other way: one attempt
        can take several (the conveyor carries off whatever falls onto it)."""
        return record_refusal(record, size_px) or self.sequence_refusal(record)

    def sequence_refusal(self, record: PickRecord) -> Refusal | None:
        """The part of ``refusal`` that judges ``record`` against its episode so far (its own
        fields checked already)."""
        if record.episode in self.closed:
            return Refusal("episode", f"episode {record.episode} already ended")
        step, left = self.last.get(record.episode, (-1, C.N_PARCELS))
        if record.step <= step:
            return Refusal("step", f"step {record.step} does not come after step {step} of its episode")
        if not record.parcels_left <= left - self.removed_per_attempt * (record.step - step):
            after = f"{left} at step {step}" if step >= 0 else f"the full wall's {left}"
            return Refusal("parcels_left", f"parcels_left {record.parcels_left} at step {record.step} after {after}")
        return None

    def end_refusal(self, attempts: int) -> Refusal | None:
        """Why an end event of the newest episode with ``attempts`` attempts cannot be (None if
        it can): more than an episode has, or fewer than its results already show."""
        step, _ = self.last.get(self.episode, (-1, C.N_PARCELS)) if self.episode is not None else (-1, 0)
        if not max(1, step + 1) <= attempts <= C.ATTEMPTS_PER_EPISODE:
            return Refusal("attempts", f"attempts {attempts} is not in [{max(1, step + 1)}, {C.ATTEMPTS_PER_EPISODE}]")
        return None

    def add_result(self, record: PickRecord) -> None:
        """A pick result (rejected goals are not results: leave them out; check it with ``refusal`` first)."""
        self.pending.append(record)
        self.received += record.episode == self.episode
        self.last[record.episode] = (record.step, record.parcels_left)
        if any(episode_end(record.step + 1, record.parcels_left)):
            self.closed.add(record.episode)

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
