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

Repair touches only a folder that is such a bag: a real directory holding exactly one
regular ``.mcap`` file that starts with MCAP's magic bytes, and nothing else (anything
else is of unknown kind: refused, nothing changed), whose picks lie within its colour frames
(a pixel off them is no recording of a cell: refused too). The repaired bag is written beside it
(in ``<name>.repairing``, then renamed ``<name>`` or ``<name>_incomplete``) and the original
is kept, untouched, as ``<name>.orig``: repair never deletes a file it did not write.
Folders named ``*.orig`` or ``*.repairing`` are never looked into again.
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import struct
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION = 9  # rosbag2 metadata version of ROS 2 Jazzy
COMPLETE_KEY = "pickcell.episode_complete"
INCOMPLETE_SUFFIX = "_incomplete"
ORIGINAL_SUFFIX = ".orig"  # a repaired bag's original, kept beside it
STAGING_SUFFIX = ".repairing"  # a repaired bag while it is written
MCAP_MAGIC = b"\x89MCAP0\r\n"
EPISODE_EVENT = "pickcell_interfaces/msg/EpisodeEvent"
PICK_RESULT = "pickcell_interfaces/msg/PickResult"
Channels = dict[int, tuple[str, str, list[Qos]]]  # an MCAP stream's channel id -> topic, type, QoS
Messages = list[tuple[int, int, bytes]]  # its messages: log time (ns), channel id, CDR
FRAME_TYPES = ("sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Image")  # on .../camera/color/...: the frame's size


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


def is_repair_leftover(path: Path) -> bool:
    """Whether a folder is a repaired bag's kept original (``<name>.orig``, ``.orig_2``, ...)
    or a repair that did not finish (``<name>.repairing``...): not a bag to read or repair."""
    return re.search(rf"({re.escape(ORIGINAL_SUFFIX)}|{re.escape(STAGING_SUFFIX)})(_\d+)?$", Path(path).name) is not None


def killed_bag_file(path: Path) -> Path:
    """The MCAP file of ``path`` if it is a bag whose writer was killed: a real directory
    holding exactly one regular ``.mcap`` file that starts with MCAP's magic bytes (or holds
    fewer bytes, all of them the magic's: empty, its writer killed before anything reached the
    disk), and nothing else. ValueError saying why not (with metadata.yaml: a whole bag)."""
    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        raise ValueError(f"{path} is not a bag directory (not a directory, or a symbolic link): nothing was changed")
    try:
        with os.scandir(path) as listing:
            entries = sorted(listing, key=lambda e: e.name)
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror}") from err
    names = [e.name for e in entries]
    if "metadata.yaml" in names:
        raise ValueError(f"bag {path} has its metadata.yaml: nothing to repair")
    streams = [e for e in entries if e.name.endswith(".mcap")]
    others = [name for name in names if not name.endswith(".mcap")]
    if not streams:
        raise ValueError(f"{path} holds no .mcap file: not a rosbag2 directory")
    if len(streams) > 1 or others:
        unknown = [e.name for e in streams[1:]] + others
        shown = ", ".join(unknown[:5]) + (f" and {len(unknown) - 5} more" if len(unknown) > 5 else "")
        raise ValueError(f"{path} is not a killed recorder's bag (one .mcap file, no other): it also holds {shown}; nothing was changed")
    stream = Path(streams[0].path)
    if not streams[0].is_file(follow_symlinks=False):
        raise ValueError(f"{stream} is not a regular file (a symbolic link, folder or device): nothing was changed")
    try:
        with stream.open("rb") as file:
            magic = file.read(len(MCAP_MAGIC))
    except OSError as err:
        raise ValueError(f"cannot read {stream}: {err.strerror}") from err
    if magic != MCAP_MAGIC[: len(magic)]:  # (shorter: the writer was killed before its first bytes reached the disk)
        raise ValueError(f"{stream} is not an MCAP file (it does not start with MCAP's magic bytes): nothing was changed")
    return stream


def _mcap_records(path: Path) -> Iterator[object]:
    """The whole records of an MCAP file, up to where it was cut."""
    try:
        stream = path.open("rb")
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror}") from err
    with stream:
        try:
            yield from StreamReader(stream, record_size_limit=2**30).records
        except (McapError, EOFError, ValueError, OSError, struct.error, IndexError):  # cut mid-record (or not MCAP past the magic)
            return


def _stream_contents(stream: Path, typestore: Typestore) -> tuple[Channels, Messages]:
    """The channels (id -> topic, type, QoS) and whole messages (log time, channel, CDR) of
    a killed writer's MCAP file; ValueError for a type ``typestore`` does not know."""
    schemas: dict[int, str] = {}
    channels: Channels = {}
    messages: Messages = []
    for record in _mcap_records(stream):
        if isinstance(record, Schema):
            if record.name not in typestore.types:
                raise ValueError(f"{stream} has messages of type {record.name[:100]!r}, not a known type: the bag is left as it was")
            schemas[record.id] = record.name
        elif isinstance(record, Channel) and record.schema_id in schemas:
            try:
                qos = parse_qos(record.metadata.get("offered_qos_profiles", ""))
            except (yaml.YAMLError, TypeError, KeyError, ValueError, AttributeError):  # unreadable QoS: the defaults
                qos = []
            channels[record.id] = (record.topic, schemas[record.schema_id], qos)
        elif isinstance(record, Message) and record.channel_id in channels:
            messages.append((record.log_time, record.channel_id, bytes(record.data)))
    return channels, messages


def pick_outside_frame(channels: Channels, messages: Messages, typestore: Typestore) -> str:
    """Why a stream's pick results cannot be of its camera's frames: the first pixel outside
    the size of its colour camera_info or image, or a message of either that does not
    deserialise ('' if none; no frame size in it, nothing to check)."""

    def read(channel: int, data: bytes):
        topic, msgtype, _ = channels[channel]
        try:
            return typestore.deserialize_cdr(data, msgtype)
        except (SerdeError, ValueError, IndexError, KeyError, struct.error):
            raise ValueError(f"a {msgtype} message on {topic} does not deserialise") from None

    try:
        frames = (read(c, data) for _, c, data in messages if channels[c][1] in FRAME_TYPES and "/camera/color/" in channels[c][0])
        frame = next(frames, None)
        if frame is None:
            return ""
        for _, c, data in messages:
            if channels[c][1] == PICK_RESULT:
                r = read(c, data)
                if not (0 <= r.row < frame.height and 0 <= r.col < frame.width):
                    return f"its pick of step {r.step} chose pixel ({r.row}, {r.col}), outside its {frame.height} x {frame.width} px frame"
    except ValueError as err:
        return str(err)
    return ""


def _killed_recording(path: Path, typestore: Typestore) -> tuple[Channels, Messages]:
    """The channels and whole messages of the killed recorder's bag ``path``; ValueError if it
    is none (``killed_bag_file``) or its picks do not fit its frames (``pick_outside_frame``)."""
    channels, messages = _stream_contents(killed_bag_file(path), typestore)
    wrong = pick_outside_frame(channels, messages, typestore)
    if wrong:
        raise ValueError(f"{path} is no recording of a cell: {wrong}; nothing was changed")
    return channels, messages


def repair(path: Path, typestore: Typestore, ended: Callable[[str, bytes], bool]) -> Path:
    """Rebuild the bag directory ``path`` whose writer was killed (``killed_bag_file``) from
    the whole messages of its stream, with the topics' types and QoS; ``ended(topic, cdr)``
    says whether a message shows the episode's end (else the bag is marked incomplete).
    The repaired bag is written beside it (``<name>.repairing``) and then takes its name
    (``<name>``, or ``<name>_incomplete``...); the original is kept as it was, renamed
    ``<name>.orig`` (``.orig_2``...). The repaired bag's path; ValueError if ``path`` is not
    such a bag, if its picks do not fit its frames (``pick_outside_frame``: not a recording of
    a cell, nothing changed), or if the repair cannot be written (the original is then left
    where it was)."""
    path = Path(path)
    channels, messages = _killed_recording(path, typestore)
    complete = any(ended(channels[c][0], data) for _, c, data in messages)  # (none whole: an empty bag, incomplete)
    staging, writer = unused_path(path.with_name(path.name + STAGING_SUFFIX)), None
    try:
        writer = BagWriter(staging, typestore)
        for stamp_ns, channel, data in sorted(messages, key=lambda m: m[0]):
            topic, msgtype, qos = channels[channel]
            writer.write(topic, msgtype, stamp_ns, data, qos)
        written = writer.close(complete)
        original = path.rename(unused_path(path.with_name(path.name + ORIGINAL_SUFFIX)))
    except BaseException as err:
        shutil.rmtree(staging if writer is None else writer.path, ignore_errors=True)  # what this call wrote, only
        if isinstance(err, OSError):
            raise ValueError(f"cannot write the repair of {path} beside it: {err.strerror or err}") from err
        raise
    try:
        return written.rename(path if complete else unused_path(path.with_name(path.name + INCOMPLETE_SUFFIX)))
    except OSError as err:
        raise ValueError(f"repaired {path} into {written}, its original kept as {original}, but cannot rename it: {err.strerror}") from err


def episode_ended(typestore: Typestore) -> Callable[[str, bytes], bool]:
    """``repair``'s ``ended`` for pickcell's bags: an EpisodeEvent ENDED on an ``.../episode``
    topic (a cut or foreign message shows no end)."""
    ended_code = typestore.types[EPISODE_EVENT].ENDED

    def ended(topic: str, cdr: bytes) -> bool:
        try:
            return topic.endswith("/episode") and typestore.deserialize_cdr(cdr, EPISODE_EVENT).event == ended_code
        except (SerdeError, ValueError, IndexError, KeyError, struct.error):
            return False

    return ended


def repair_bags(folder: Path, typestore: Typestore) -> list[Path]:
    """``repair`` the bag ``folder``, or every bag under it whose writer was killed (a
    directory with a .mcap file and no metadata.yaml; kept originals and unfinished repairs
    are not looked into; symbolic links are not followed). Every one is checked before any
    is touched: ValueError naming the first that is not a killed writer's bag, and nothing
    changed. The repaired bags."""
    folder = Path(folder)
    if folder.is_symlink() or not folder.is_dir():
        raise ValueError(f"{folder} is not a directory (or is a symbolic link): give the folder of the bags")

    def unreadable(err: OSError) -> None:
        raise ValueError(f"cannot read {err.filename}: {err.strerror}") from err

    killed = []
    for root, dirs, files in os.walk(folder, onerror=unreadable):
        dirs[:] = sorted(d for d in dirs if not is_repair_leftover(Path(d)))
        if "metadata.yaml" not in files and any(name.endswith(".mcap") for name in [*files, *dirs]):
            killed.append(Path(root))
    for bag in killed:  # (ValueError before any is touched)
        _killed_recording(bag, typestore)
    ended = episode_ended(typestore)
    return [repair(bag, typestore, ended) for bag in killed]


def read_messages(path: Path, typestore: Typestore, topics: list[str] | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp_ns, deserialised message) of a bag, in time order."""
    with Reader(path) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection, timestamp, raw in reader.messages(connections=connections):
            yield connection.topic, timestamp, typestore.deserialize_cdr(raw, connection.msgtype)
