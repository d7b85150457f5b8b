"""When each message of a recorded episode is played (``pickcell play``): the schedule,
with time passed in, so that it is tested without ROS.

Two paces:
- ``recorded``: each message at its recorded time after the first (of those not latched),
  the gaps divided by ``rate`` (as ``ros2 bag play --rate``);
- ``consumer``: as fast as the consumer takes the frames: after a colour frame of the
  running episode (between its STARTED and ENDED events) nothing more is played until the
  consumer answers for that frame's stamp (``answered``), or ``frame_wait_s`` passed (the
  frame is then counted as unanswered). A frame outside the episode is not waited for: no
  actor acts on it. The message after an episode event waits its recorded gap, at most
  EVENT_GAP_S, so that the event is read before the frame that follows it (an actor does
  not act, in that episode either, on a frame that came before the episode's start).

Latched topics (camera_info, tf_static, robot_description) open the play, as a subscriber
joining the live graph would get them first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys.store import Typestore

from pickcell_core.data.bags import EPISODE_EVENT, is_complete
from pickcell_core.topics import COLOR_INFO_TOPIC, COLOR_TOPIC, DEPTH_INFO_TOPIC

PACES = ("recorded", "consumer")
LATCHED_TOPICS = (COLOR_INFO_TOPIC, DEPTH_INFO_TOPIC, "tf_static", "robot_description")
EPISODE_TOPIC = "episode"
NOT_PLAYED = ("pick_result",)
EVENT_GAP_S = 0.2  # the executor's answers: what a consumer does is compared with them, not fed them


@dataclass(frozen=True)
class Recorded:
    """One recorded message: its topic relative to the cell's namespace, its bag time, its
    serialised bytes, and what the schedule needs of it (a frame's stamp, an episode event)."""

    topic: str
    time_ns: int
    raw: bytes
    stamp: tuple[int, int] | None = None  # header stamp (sec, nanosec) of a colour frame
    event: str = ""  # "started" or "ended" for an episode event


def relative_topic(topic: str, namespace: str) -> str:
    """``topic`` without the recorded cell's namespace (``/cell_0/camera/...`` -> ``camera/...``);
    a topic outside it keeps its absolute name."""
    prefix = namespace.rstrip("/") + "/"
    return topic[len(prefix) :] if namespace and topic.startswith(prefix) else topic


def cell_namespace_of(topics: list[str]) -> str:
    """The namespace a cell's bag was recorded in: that of its episode topic (``/cell_0``),
    or '' when the bag has none. ValueError for several episode topics."""
    episode = sorted({t for t in topics if t.rsplit("/", 1)[-1] == EPISODE_TOPIC})
    if len(episode) > 1:
        raise ValueError(f"the bag holds {len(episode)} episode topics ({', '.join(episode)}): one cell's bag was expected")
    return episode[0].rsplit("/", 1)[0] if episode else ""


def play_order(messages: list[Recorded]) -> list[Recorded]:
    """Latched topics' messages first (each topic's last one), then the rest in time order."""
    latched = {m.topic: m for m in sorted(messages, key=lambda m: m.time_ns) if m.topic in LATCHED_TOPICS}
    rest = sorted((m for m in messages if m.topic not in LATCHED_TOPICS and m.topic not in NOT_PLAYED), key=lambda m: m.time_ns)
    return [*latched.values(), *rest]


def read_episode(path: Path, typestore: Typestore) -> tuple[list[Recorded], dict[str, str]]:
    """The messages of an episode bag (topics relative to its cell's namespace) and each
    topic's type; ValueError naming what is wrong (no bag, an incomplete one, no colour frame)."""
    if not (path / "metadata.yaml").is_file():
        raise ValueError(f"{path} is not a bag (no metadata.yaml; a killed recorder's bag: pickcell bag repair {path})")
    if not is_complete(path):
        raise ValueError(f"{path} holds an incomplete episode (its recorder stopped before the episode's end)")
    with Reader(path) as reader:
        namespace = cell_namespace_of([c.topic for c in reader.connections])
        types = {relative_topic(c.topic, namespace): c.msgtype for c in reader.connections}
        messages = []
        for connection, time_ns, raw in reader.messages():
            topic, stamp, event = relative_topic(connection.topic, namespace), None, ""
            if topic == COLOR_TOPIC:
                header = typestore.deserialize_cdr(raw, connection.msgtype).header
                stamp = (header.stamp.sec, header.stamp.nanosec)
            elif connection.msgtype == EPISODE_EVENT:
                event = {0: "started", 1: "ended"}.get(typestore.deserialize_cdr(raw, connection.msgtype).event, "")
            messages.append(Recorded(topic, time_ns, bytes(raw), stamp, event))
    if not any(m.topic == COLOR_TOPIC for m in messages):
        raise ValueError(f"{path} holds no colour frames ({COLOR_TOPIC}): nothing to play")
    return messages, types


@dataclass
class Schedule:
    """The messages still to play and when (monotonic seconds passed in)."""

    messages: list[Recorded]
    pace: str = "recorded"
    rate: float = 1.0
    frame_wait_s: float = 30.0
    played: int = 0
    unanswered: list[tuple[int, int]] = field(default_factory=list)  # consumer: frames whose wait ran out
    _start_s: float | None = None
    _waiting: tuple[int, int] | None = None  # consumer: the frame whose answer is awaited
    _waiting_since_s: float = 0.0
    _running: bool = False
    _hold_until_s: float = 0.0  # consumer: after an episode event, nothing before this

    def __post_init__(self) -> None:
        if self.pace not in PACES:
            raise ValueError(f"pace {self.pace!r} is not one of {', '.join(PACES)}")
        if not self.rate > 0.0:
            raise ValueError(f"rate {self.rate} must be > 0")
        self.messages = play_order(self.messages)

    def done(self) -> bool:
        return self.played == len(self.messages) and self._waiting is None

    def due(self, now_s: float) -> list[Recorded]:
        """The messages to publish now, in order (and mark them played)."""
        if self._start_s is None:
            self._start_s = now_s
        if self._waiting is not None:
            if now_s - self._waiting_since_s < self.frame_wait_s:
                return []
            self.unanswered.append(self._waiting)
            self._waiting = None
        out = []
        origin_ns = min((m.time_ns for m in self.messages if m.topic not in LATCHED_TOPICS), default=0)
        while self.played < len(self.messages) and self._waiting is None:
            m = self.messages[self.played]
            after_s = 0.0 if m.topic in LATCHED_TOPICS else (m.time_ns - origin_ns) / 1e9 / self.rate
            if (self.pace == "recorded" and after_s > now_s - self._start_s) or now_s < self._hold_until_s:
                break
            out.append(m)
            self.played += 1
            self._running = {"started": True, "ended": False}.get(m.event, self._running)
            if self.pace == "consumer" and m.event and self.played < len(self.messages):
                gap_s = (self.messages[self.played].time_ns - m.time_ns) / 1e9
                self._hold_until_s = now_s + min(max(gap_s, 0.0), EVENT_GAP_S)
            if self.pace == "consumer" and m.topic == COLOR_TOPIC and self._running:
                self._waiting, self._waiting_since_s = m.stamp, now_s
        return out

    def answered(self, stamp: tuple[int, int]) -> bool:
        """The consumer answered for the frame of ``stamp``: play on (True if it was awaited)."""
        if self._waiting is None or stamp != self._waiting:
            return False
        self._waiting = None
        return True
