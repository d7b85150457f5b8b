"""rosbag2 (MCAP) writing and reading with the ``rosbags`` library, without ROS.

Custom message types are registered from their .msg definitions (the interface
package's share/pickcell_interfaces/msg folder), standard ones come with rosbags'
ROS 2 Jazzy type store. Bags are written with MCAP storage, asked for explicitly:
the rosbags writer defaults to sqlite3.

An episode bag says whether its episode ended: ``pickcell.episode_complete`` in the
metadata's ``custom_data``, and a directory name ending in ``_incomplete`` (``_incomplete_2``,
... for later cut tries of the same episode) when it did not
(its writer was closed before the episode's end: a node of the cell died). A bag whose
writer was killed has no metadata.yaml; ``repair`` rebuilds it from the MCAP stream
(what ``ros2 bag reindex`` does for rosbag2), keeping every whole message.
"""

from __future__ import annotations

import itertools
import re
import shutil
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION = 9  # rosbag2 metadata version of ROS 2 Jazzy
COMPLETE_KEY = "pickcell.episode_complete"
INCOMPLETE_SUFFIX = "_incomplete"


def pickcell_typestore(msg_dirs: list[Path]) -> Typestore:
    """The Jazzy type store plus every .msg found in ``msg_dirs`` (package/msg folders)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for folder in msg_dirs:
        package = folder.parent.name
        for path in sorted(folder.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{package}/msg/{path.stem}"))
    store.register(types)
    return store


class BagWriter:
    """One rosbag2 directory with MCAP storage; topics are added as they first appear."""

    def __init__(self, path: Path, typestore: Typestore) -> None:
        if path.exists():
            raise FileExistsError(f"bag directory {path} already exists: choose a new output folder")
        self.path = path
        self.typestore = typestore
        self._writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.counts: dict[str, int] = {}

    def write(self, topic: str, msgtype: str, timestamp_ns: int, cdr: bytes, offered_qos: Sequence[Qos] = ()) -> None:
        """Append one serialised (CDR) message; ``offered_qos``: the QoS profiles of the
        topic's publishers, kept with the topic when it first appears (for playback)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore, offered_qos_profiles=offered_qos
            )
        self._writer.write(self._connections[topic], timestamp_ns, cdr)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self, complete: bool = True) -> Path:
        """Finish the file and metadata.yaml (a bag is whole only once closed), saying
        whether the episode ended; an incomplete one is renamed <name>_incomplete. Its path."""
        self._writer.set_custom_data(COMPLETE_KEY, "true" if complete else "false")
        self._writer.close()
        if not complete:  # <name>_incomplete, or _incomplete_2, ... if an earlier try of the episode was cut too
            self.path = self.path.rename(unused_path(self.path.with_name(self.path.name + INCOMPLETE_SUFFIX)))
        return self.path


def closed_tries(folder: Path, name: str) -> list[Path]:
    """The closed bags (with metadata.yaml) of the episode bag ``name`` in ``folder``: the
    bag itself and its tries (name_2, ..., name_incomplete, name_incomplete_2, ...)."""
    tries = re.compile(re.escape(name) + rf"(_\d+|{INCOMPLETE_SUFFIX}(_\d+)?)?")
    return sorted(p for p in Path(folder).glob(f"{name}*") if tries.fullmatch(p.name) and (p / "metadata.yaml").is_file())


def unused_path(path: Path) -> Path:
    """``path``, or the first of path_2, path_3, ... that does not exist."""
    return next(p for p in (path.with_name(path.name + ("" if k == 1 else f"_{k}")) for k in itertools.count(1)) if not p.exists())


def is_complete(path: Path) -> bool:
    """Whether a bag directory holds a whole episode (by its name and metadata; a bag
    written before the mark existed counts as whole)."""
    if INCOMPLETE_SUFFIX in Path(path).name:
        return False
    try:
        info = yaml.safe_load((Path(path) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError):
        return False
    return ((info.get("custom_data") or {}) if isinstance(info, dict) else {}).get(COMPLETE_KEY, "true") == "true"


def _mcap_records(path: Path) -> Iterator[object]:
    """The whole records of an MCAP file, up to where it was cut."""
    with path.open("rb") as stream:
        try:
            yield from StreamReader(stream, record_size_limit=2**30).records
        except (McapError, EOFError, ValueError, OSError):
            return


def repair(path: Path, typestore: Typestore, ended: Callable[[str, bytes], bool]) -> Path:
    """Rebuild the bag directory ``path`` whose writer was killed (MCAP file, no
    metadata.yaml) from the whole messages of its stream, with the topics' types and QoS;
    ``ended(topic, cdr)`` says whether a message shows the episode's end (else the bag is
    marked incomplete). The repaired bag's path; ValueError if there is nothing to repair."""
    path = Path(path)
    if (path / "metadata.yaml").is_file():
        raise ValueError(f"bag {path} has its metadata.yaml: nothing to repair")
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise ValueError(f"{path} holds no .mcap file: not a rosbag2 directory")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, list[Qos]]] = {}
    messages: list[tuple[int, int, bytes]] = []
    for file in files:
        for record in _mcap_records(file):
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel) and record.schema_id in schemas:
                qos = parse_qos(record.metadata.get("offered_qos_profiles", ""))
                channels[record.id] = (record.topic, schemas[record.schema_id], qos)
            elif isinstance(record, Message) and record.channel_id in channels:
                messages.append((record.log_time, record.channel_id, bytes(record.data)))
    complete = any(ended(channels[c][0], data) for _, c, data in messages)  # (none whole: an empty bag, incomplete)
    broken = path.with_name(path.name + ".broken")
    path.rename(broken)
    writer = BagWriter(path, typestore)
    try:
        for stamp_ns, channel, data in sorted(messages, key=lambda m: m[0]):
            topic, msgtype, qos = channels[channel]
            writer.write(topic, msgtype, stamp_ns, data, qos)
        repaired = writer.close(complete)
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        broken.rename(path)
        raise
    shutil.rmtree(broken)
    return repaired


def read_messages(path: Path, typestore: Typestore, topics: list[str] | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp_ns, deserialised message) of a bag, in time order."""
    with Reader(path) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection, timestamp, raw in reader.messages(connections=connections):
            yield connection.topic, timestamp, typestore.deserialize_cdr(raw, connection.msgtype)
