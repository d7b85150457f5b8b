"""rosbag2 (MCAP) writing and reading with the ``rosbags`` library, without ROS.

Custom message types are registered from their .msg definitions (the interface
package's share/pickcell_interfaces/msg folder), standard ones come with rosbags'
ROS 2 Jazzy type store. Bags are written with MCAP storage, asked for explicitly:
the rosbags writer defaults to sqlite3.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION = 9  # rosbag2 metadata version of ROS 2 Jazzy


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

    def write(self, topic: str, msgtype: str, timestamp_ns: int, cdr: bytes) -> None:
        """Append one serialised (CDR) message."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
        self._writer.write(self._connections[topic], timestamp_ns, cdr)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        """Finish the file and metadata.yaml (a bag is complete only once closed)."""
        self._writer.close()


def read_messages(path: Path, typestore: Typestore, topics: list[str] | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp_ns, deserialised message) of a bag, in time order."""
    with Reader(path) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection, timestamp, raw in reader.messages(connections=connections):
            yield connection.topic, timestamp, typestore.deserialize_cdr(raw, connection.msgtype)
