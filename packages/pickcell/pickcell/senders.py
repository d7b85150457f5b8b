"""Who sent a message: the publisher's GID with every message of a subscription, so that a
node takes a cell's messages only from that cell's own nodes (a second graph, a stale process
or a hostile peer on the domain can publish on the same topics).

rclpy (Jazzy) gives a callback the message info's timestamps and sequence numbers, not the
publisher GID that rmw hands over with each message (``rmw_message_info_t.publisher_gid``).
A subscription made by ``sender_subscription`` is taken through rcl itself
(``rcl_take_serialized_message``, by ctypes, then rclpy's ``deserialize_message``) by a
``SenderExecutor``, and its callback gets ``(message, gid)``; the subscription counts, by
GID, the messages it never got (gaps in the publisher's sequence numbers: its queue
overflowed, e.g. under a flood). ``Publishers`` names the node of a GID from the graph
(``get_publishers_info_by_topic``: the same 16 bytes).
"""

from __future__ import annotations

import ctypes
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor, await_or_execute
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

GID_BYTES = 16  # RMW_GID_STORAGE_SIZE (rmw/types.h, Jazzy)
GUID_PREFIX_BYTES = 12  # of a DDS GUID: the participant's; the last 4 bytes name the endpoint
RCL_RET_OK = 0
RESOLVE_WAIT_S, RESOLVE_POLL_S = 2.0, 0.01  # a publisher the graph does not name yet is waited for this long
UNKNOWN_FOR_S = 10.0  # one still unnamed then is taken as unknown this long before it is looked up again
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # the graph's name for a node it has not heard of (yet)


class _Gid(ctypes.Structure):
    _fields_ = (("implementation_identifier", ctypes.c_char_p), ("data", ctypes.c_uint8 * GID_BYTES))


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = (
        ("source_timestamp", ctypes.c_int64),
        ("received_timestamp", ctypes.c_int64),
        ("publication_sequence_number", ctypes.c_uint64),
        ("reception_sequence_number", ctypes.c_uint64),
        ("publisher_gid", _Gid),
        ("from_intra_process", ctypes.c_bool),
    )


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = tuple((name, ctypes.c_void_p) for name in ("allocate", "deallocate", "reallocate", "zero_allocate", "state"))


class _SerializedMessage(ctypes.Structure):  # rcutils_uint8_array_t
    _fields_ = (
        ("buffer", ctypes.POINTER(ctypes.c_uint8)),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    )


def _loaded_library(name: str) -> ctypes.CDLL:
    """A shared library rclpy has loaded already (found in this process's maps: rclpy loads
    its libraries privately, so they are not in the global namespace)."""
    for line in Path("/proc/self/maps").read_text().splitlines():
        path = line.split(maxsplit=5)[-1]
        if Path(path).name.startswith(name + ".so"):
            return ctypes.CDLL(path)
    return ctypes.CDLL(name + ".so")


class _Rcl:
    """The few rcl and rcutils functions a take with its message info needs (rmw's
    serialized-message functions are macros over rcutils' uint8 arrays)."""

    def __init__(self) -> None:
        rcl, rcutils = _loaded_library("librcl"), _loaded_library("librcutils")
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        self.allocator = rcutils.rcutils_get_default_allocator()
        rcutils.rcutils_get_zero_initialized_uint8_array.restype = _SerializedMessage
        self.zero = rcutils.rcutils_get_zero_initialized_uint8_array
        self.init = rcutils.rcutils_uint8_array_init
        self.init.argtypes = (ctypes.POINTER(_SerializedMessage), ctypes.c_size_t, ctypes.POINTER(_Allocator))
        self.take = rcl.rcl_take_serialized_message
        self.take.argtypes = (ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.POINTER(_MessageInfo), ctypes.c_void_p)

    def buffer(self) -> _SerializedMessage:
        """A serialized-message buffer (rmw grows it to each message's size)."""
        buf = self.zero()
        if self.init(ctypes.byref(buf), 0, ctypes.byref(self.allocator)) != RCL_RET_OK:
            raise RuntimeError("rcutils_uint8_array_init failed")
        return buf


_RCL: _Rcl | None = None


def sender_subscription(
    node: Node, msg_type, topic: str, callback: Callable[[object, bytes], None], qos: QoSProfile, raw: bool = False
) -> Subscription:
    """A subscription whose callback gets (message, publisher GID) (the message's bytes if
    ``raw``); spin its node with a ``SenderExecutor``."""
    global _RCL
    _RCL = _RCL or _Rcl()
    sub = node.create_subscription(msg_type, topic, callback, qos, raw=raw)
    sub.sender_buffer = _RCL.buffer()
    sub.sender_sequence = {}  # publisher GID -> the publication sequence number of its newest message taken
    sub.sender_lost = Counter()  # publisher GID -> its messages never taken (gaps in its sequence: a queue overflowed)
    return sub


class SenderExecutor(SingleThreadedExecutor):
    """rclpy's single-threaded executor, taking ``sender_subscription``s through rcl with
    their publisher GID."""

    def _take_subscription(self, sub):
        buf = getattr(sub, "sender_buffer", None)
        if buf is None:
            return super()._take_subscription(sub)
        info = _MessageInfo()
        with sub.handle:
            if _RCL.take(sub.handle.pointer, ctypes.byref(buf), ctypes.byref(info), None) != RCL_RET_OK:
                return None
            data = ctypes.string_at(buf.buffer, buf.buffer_length)
            try:
                msg = data if sub.raw else deserialize_message(data, sub.msg_type)
            except (RuntimeError, ValueError, TypeError):  # what rmw passed on does not deserialize: nothing taken
                return None
        gid, number = bytes(info.publisher_gid.data), info.publication_sequence_number
        last = sub.sender_sequence.get(gid)
        if last is not None and number > last + 1:
            sub.sender_lost[gid] += number - last - 1
        sub.sender_sequence[gid] = number

        async def _execute():
            await await_or_execute(sub.callback, msg, gid)

        return _execute


def participant(gid: bytes) -> bytes:
    """The DDS participant (a process's context) of a publisher GID: the first 12 bytes, the
    GUID prefix (Fast DDS and Cyclone DDS make a GID of the endpoint's GUID: prefix and
    entity id). Two nodes of one name in two processes have different ones."""
    return gid[:GUID_PREFIX_BYTES]


def only_from(
    publishers: Publishers, topic: str, node: str, handle: Callable[[object, bytes], None], refused: Callable[[str], None]
) -> Callable[[object, bytes], None]:
    """A ``sender_subscription`` callback for ``topic`` that hands a message on to
    ``handle(msg, gid)`` only if it came from ``node`` (a full node name; '' takes any
    publisher), and calls ``refused(sender)`` with the sender's name otherwise."""

    def on_message(msg, gid: bytes) -> None:
        sender = publishers.name(topic, gid) if node else node
        if sender == node:
            handle(msg, gid)
        else:
            refused(sender)

    return on_message


class Publishers:
    """The node (its full name) of each publisher GID on some topics, from the graph. A GID
    the graph does not name yet (its node's announcement can come after its first message,
    e.g. a latched one) is waited for, up to RESOLVE_WAIT_S (the graph is kept by the
    middleware's own threads: no spinning needed); one still unnamed then is taken as unknown
    for UNKNOWN_FOR_S, so that a flood from it costs one wait."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.names: dict[bytes, str] = {}
        self.unknown_until_s: dict[bytes, float] = {}

    def name(self, topic: str, gid: bytes) -> str:
        """The full name of the node whose publisher on ``topic`` has ``gid``, or
        'an unknown publisher <gid>'."""
        if gid not in self.names and time.monotonic() >= self.unknown_until_s.get(gid, 0.0):
            deadline_s = time.monotonic() + RESOLVE_WAIT_S
            while not self.look_up(topic, gid) and time.monotonic() < deadline_s:
                time.sleep(RESOLVE_POLL_S)
            if gid not in self.names:
                self.unknown_until_s[gid] = time.monotonic() + UNKNOWN_FOR_S
        return self.names.get(gid, f"an unknown publisher {gid.hex()}")

    def look_up(self, topic: str, gid: bytes) -> bool:
        """Name the publishers of ``topic`` the graph knows the nodes of; True if ``gid`` is one."""
        for info in self.node.get_publishers_info_by_topic(topic):
            if info.node_name != UNKNOWN_NODE:
                self.names[bytes(info.endpoint_gid)] = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
        return gid in self.names
