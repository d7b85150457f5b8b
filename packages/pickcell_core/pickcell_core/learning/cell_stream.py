"""One cell's side of a run over the node graph: its episodes as the trainer asks for them
and its executor announces them, and its transitions being assembled. Pure Python, time
passed in (``now_s``: any monotonic clock, s); the trainer node keeps the cell's clients,
subscriptions and publishers beside it and calls these on the cell's messages.

An episode is numbered by the trainer (``key``, one per reset asked for) and named on the
cell by its executor's episode number and its seed; it begins on a STARTED event of the
seed asked for that is newer than what the executor announced before the reset went out,
and only the process (DDS participant) of that event counts for its results and its end.
"""

from __future__ import annotations

from pickcell_core.learning.transitions import FRAMES_KEPT, CellTransitions
from pickcell_core.refusals import Refusal
from pickcell_core.sim import constants as C

LAST_FRAME_WAIT_S = 5.0  # an ended episode's last frame (s' of its last step) is waited for this long once nothing else is pending
RESULTS_LOST_S = 60.0  # an ended episode whose results have not all come by then lost some (e.g. its executor restarted)


class CellStream:
    """One cell's episodes, seeds and transitions (``ns``: its namespace, for the logs)."""

    def __init__(self, ns: str, removed_per_attempt: int = 0) -> None:
        self.ns = ns
        self.transitions = CellTransitions(FRAMES_KEPT, removed_per_attempt)
        self.seed = -1  # of the newest episode
        self.key = 0  # the trainer's number of the newest episode asked for
        self.keys: dict[tuple[int, int], int] = {}  # (the executor's episode number, seed) -> key, of the episodes started
        self.seeds: dict[int, int] = {}  # key -> seed, until its episode's last transition is learned from
        self.progress_s = 0.0  # when the cell last showed progress: a reset sent or answered, a result
        self.resetting = False
        self.ended = False
        self.ended_s = 0.0  # when the episode's end was seen
        self.attempts = 0  # attempts of the ended episode (its end event's)
        self.counted = False  # an episode of it began: it answers like a cell (a candidate until then)
        self.gone = False  # dropped: it did not answer like a cell
        self.started: dict[bytes, int] = {}  # executor GID -> newest episode number it announced
        self.executor: bytes | None = None  # the participant (GID prefix) whose STARTED began the episode: its results count
        self.floor: dict[bytes, int] = {}  # the same when the last reset went out: a STARTED must be newer

    def playing(self) -> bool:
        """Its reset was asked for, or its episode runs: its processes are busy."""
        return not self.gone and (self.resetting or (self.transitions.episode is not None and not self.ended))

    def idle(self, now_s: float) -> bool:
        """No episode, or it ended and every one of its results (its end event says how many;
        they can come after the event) and the frame after the last came in, with at most an
        episode's worth of results still waiting for the learner (they are learned from in
        order while the next episode runs); or that frame has not come for LAST_FRAME_WAIT_S
        since the end (it was lost); or RESULTS_LOST_S passed."""
        if self.transitions.episode is None:
            return True
        if not self.ended:
            return False
        if self.transitions.complete(self.attempts, backlog=C.ATTEMPTS_PER_EPISODE):
            return True
        waited_s = now_s - self.ended_s
        frame_lost = waited_s > LAST_FRAME_WAIT_S and self.transitions.received >= self.attempts and self.transitions.waiting_for_frame()
        return frame_lost or waited_s > RESULTS_LOST_S

    def stalled(self, now_s: float, stall_timeout_s: float) -> bool:
        """It plays but has shown nothing for more than ``stall_timeout_s``."""
        return self.playing() and now_s - self.progress_s > stall_timeout_s

    def ask_reset(self, seed: int, now_s: float) -> None:
        """A reset to a new episode of ``seed`` goes out (the trainer's next ``key``)."""
        self.resetting, self.seed, self.key, self.progress_s = True, seed, self.key + 1, now_s
        self.floor = dict(self.started)

    def on_started(self, episode: int, seed: int, gid: bytes) -> bool:
        """The executor's publisher ``gid`` announced episode ``episode`` of ``seed``: True if
        it is the one asked for (of its seed, newer than what ``gid`` announced before the
        reset went out); then ``begin`` it."""
        asked = self.resetting and seed == self.seed and episode > self.floor.get(gid, 0)
        self.started[gid] = max(self.started.get(gid, 0), episode)
        return asked

    def begin(self, episode: int, executor: bytes, now_s: float) -> None:
        """The episode asked for began as the executor's ``episode``, announced by the
        participant ``executor``: its results and end count only from that process."""
        self.executor = executor
        self.ended, self.resetting, self.progress_s, self.counted = False, False, now_s, True
        self.keys[(episode, self.seed)] = self.key
        self.seeds[self.key] = self.seed
        self.transitions.start(self.key)

    def episode_key(self, episode: int, seed: int) -> int | None:
        """The trainer's number of the cell's episode (the executor's number and the seed name
        it); None for one the trainer did not start or gave up on."""
        key = self.keys.get((episode, seed))
        if key is None and self.resetting and seed == self.seed:
            return self.key  # a result that came before the reset's answer
        return key

    def ends(self, episode: int, seed: int) -> bool:
        """An end event of (``episode``, ``seed``) is about the episode being played, not ended yet."""
        key = self.episode_key(episode, seed)
        return key is not None and key == self.transitions.episode and not self.ended

    def end(self, attempts: int, now_s: float) -> None:
        """The episode being played ended after ``attempts`` attempts (its end event checked)."""
        self.ended, self.ended_s, self.attempts = True, now_s, attempts

    def participant_refusal(self, sender: bytes) -> Refusal | None:
        """Why a message of the cell's episode from the participant ``sender`` is not its
        executor's: it comes from another process than the one whose STARTED began the episode
        (a second graph's executor, or a peer, with the same node name), or before any did
        (the cell's first episode, or one started over); None if it does not."""
        if self.executor is None:
            return Refusal("publisher", "no STARTED event of this cell's executor yet names the process whose messages count")
        if sender != self.executor:
            return Refusal("publisher", f"another process than the one that started episode {self.key} (same name: a twin)")
        return None

    def give_up(self) -> int | None:
        """The reset or the episode asked for last is lost (its executor died): forget it, so
        that it can start over; the results not learned from it dropped (None: it was still
        being reset)."""
        lost = None
        if not self.resetting:
            lost = self.transitions.drop(self.key)
            self.seeds.pop(self.key, None)
        self.keys = {k: key for k, key in self.keys.items() if key != self.key}
        self.executor = None  # (a restarted executor is another process: its STARTED names it)
        return lost

    def leave(self) -> int:
        """Stop the episode given up on without starting it over; its seed (for another cell)."""
        self.resetting = False
        self.transitions.drop(self.key)
        return self.seed

    def drop(self) -> int | None:
        """It does not count as a cell (gone): the seed of the episode it was playing, for
        another cell (None if it played none)."""
        seed = None
        if self.playing():  # its episode is not learned: the seed goes to another cell
            self.transitions.drop(self.key)
            seed = self.seed
        self.gone, self.resetting = True, False
        return seed
