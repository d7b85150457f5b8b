"""Expert data from recorded episode bags: demonstrations for BC, observations for URSfO.

A bag folder holds one rosbag2 directory per episode (as `pickcell record-expert` and
the recorder node write them). Message types are read from the bags themselves
(rosbags' AnyReader), so no ROS install is needed. Bags of episodes that did not end
(marked incomplete by the recorder) are left out with a warning naming them; a bag that
cannot be read, or whose pick pixel lies outside its frame, is a ValueError naming it.

- Demonstrations (BC): each pick result paired with the colour frame it was chosen on
  (the result's ``frame_stamp``).
- Expert observations (URSfO): only the colour frames, in stamp order; consecutive frames
  of an episode form the (s, s') pairs. No other topic is opened: the expert's actions
  are never read.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError

from pickcell_core.data.bags import is_complete, is_repair_leftover
from pickcell_core.topics import COLOR_TOPIC

RESULT_TOPIC = "pick_result"


@dataclass
class Demonstrations:
    """(observation, expert pixel) pairs."""

    obs: np.ndarray  # (N, H, W, 3) uint8
    pixels: np.ndarray  # (N, 2) int64 (row, col)
    episodes: int

    def __len__(self) -> int:
        return len(self.obs)


def episode_bags(folder: Path) -> list[Path]:
    """Every rosbag2 directory of a whole episode under ``folder`` (sorted), or
    FileNotFoundError; incomplete ones and directories without metadata (a killed
    recorder's: ``pickcell bag repair``) are named in a warning; a repaired bag's kept
    original (``<name>.orig``) is not one."""
    folder = Path(folder)
    found = sorted(p.parent for p in folder.rglob("metadata.yaml"))
    bags = [b for b in found if is_complete(b)]
    unfinished = sorted({p.parent for p in folder.rglob("*.mcap") if not is_repair_leftover(p.parent)} - set(found))
    if len(bags) < len(found) or unfinished:
        names = [b.name for b in found if b not in bags] + [f"{b.name} (no metadata.yaml: pickcell bag repair)" for b in unfinished]
        warnings.warn(f"left out {len(names)} incomplete episode bag(s) under {folder}: {', '.join(names)}", stacklevel=2)
    if not bags:
        raise FileNotFoundError(f"no rosbag2 directory of a whole episode (with metadata.yaml) under {folder}")
    return bags


def episode_seeds(folder: Path, max_episodes: int | None = None) -> list[int]:
    """Seeds of the recorded episodes, from the bag names (episode_<N>_seed_<S>)."""
    return [int(b.name.rsplit("_seed_", 1)[1]) for b in episode_bags(folder)[:max_episodes] if "_seed_" in b.name]


def _image(msg) -> np.ndarray:
    if msg.encoding != "rgb8":
        raise ValueError(f"expected rgb8 colour frames, got {msg.encoding!r}")
    return np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, 3).copy()


def _stamp(header) -> tuple[int, int]:
    return header.stamp.sec, header.stamp.nanosec


def _read(bag: Path, suffixes: tuple[str, ...]) -> dict[str, list]:
    """Deserialised messages of the topics ending in ``suffixes``, by suffix, in time order."""
    out: dict[str, list] = {s: [] for s in suffixes}
    try:
        with AnyReader([bag]) as reader:
            wanted = [c for c in reader.connections if c.topic.endswith(suffixes)]
            for connection, _, raw in reader.messages(connections=wanted):
                suffix = next(s for s in suffixes if connection.topic.endswith(s))
                out[suffix].append(reader.deserialize(raw, connection.msgtype))
    except (AnyReaderError, ReaderError, SerdeError, OSError, ValueError, KeyError, EOFError) as err:
        raise ValueError(f"bag {bag} cannot be read: {type(err).__name__}: {str(err)[:300]}") from err
    return out


def expert_observations(folder: Path, max_episodes: int | None = None) -> list[np.ndarray]:
    """Per episode, its colour frames (T+1, H, W, 3) uint8 in stamp order; only the
    colour topic is read."""
    episodes = []
    for bag in episode_bags(folder)[:max_episodes]:
        frames = {_stamp(m.header): _image(m) for m in _read(bag, (COLOR_TOPIC,))[COLOR_TOPIC]}
        if len(frames) >= 2:
            episodes.append(np.stack([frames[k] for k in sorted(frames)]))
    if not episodes:
        raise ValueError(f"no episode with two or more colour frames ({COLOR_TOPIC}) under {folder}")
    return episodes


def demonstrations(folder: Path, max_episodes: int | None = None) -> Demonstrations:
    """(frame, pixel) of every pick result in the bags, each with the frame it was chosen on."""
    obs, pixels, episodes = [], [], 0
    for bag in episode_bags(folder)[:max_episodes]:
        topics = _read(bag, (COLOR_TOPIC, RESULT_TOPIC))
        frames = {_stamp(m.header): m for m in topics[COLOR_TOPIC]}
        results = topics[RESULT_TOPIC]
        if not results:
            raise ValueError(f"bag {bag} has no {RESULT_TOPIC} messages: record with the recorder's default topics")
        for result in results:
            key = (result.frame_stamp.sec, result.frame_stamp.nanosec)
            if key not in frames:
                raise ValueError(f"bag {bag}: the frame of pick step {result.step} (stamp {key[0]}.{key[1]:09d}) was not recorded")
            image = _image(frames[key])
            if not (result.row < image.shape[0] and result.col < image.shape[1]):
                raise ValueError(
                    f"bag {bag}: pick step {result.step} chose pixel ({result.row}, {result.col}), outside its "
                    f"{image.shape[0]} x {image.shape[1]} px frame"
                )
            obs.append(image)
            pixels.append((result.row, result.col))
        episodes += 1
    return Demonstrations(np.stack(obs), np.array(pixels, dtype=np.int64), episodes)


def expert_pairs(episodes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """All (s, s') pairs of consecutive frames within each episode, never across."""
    return np.concatenate([e[:-1] for e in episodes]), np.concatenate([e[1:] for e in episodes])
