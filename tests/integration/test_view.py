"""`pickcell view` over a running cell, read by a Foxglove WebSocket client (the protocol
foxglove.sdk.v1, spoken here with the websockets library): the graph's channels are
advertised with ros2msg schemas, and a subscribed colour frame and tf message decode to what
the graph published (real node processes over real DDS)."""

from __future__ import annotations

import json
import re
import struct
import subprocess
import threading
import time
from pathlib import Path

from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image
from tf2_msgs.msg import TFMessage
from websockets.sync.client import ClientConnection, connect

from pickcell.graph import processes
from pickcell_core.data.bags import pickcell_typestore
from pickcell_interfaces.srv import ResetScene

from .conftest import BIN, spin_until

NS = "/cell_0"
ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK server's (foxglove_bridge spoke foxglove.websocket.v1, the same messages)
MESSAGE_DATA = 0x01  # binary opcode of a message: subscription id (u32), log time (u64), payload


class Client:
    """A Foxglove WebSocket client in a thread: the advertised channels, the messages by subscription."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.channels: dict[str, dict] = {}
        self.messages: dict[int, list[bytes]] = {}
        self.lock = threading.Lock()
        threading.Thread(target=self.read, daemon=True).start()

    def read(self) -> None:
        for frame in self.ws:
            with self.lock:
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "advertise":
                        self.channels.update({c["topic"]: c for c in op["channels"]})
                elif frame[0] == MESSAGE_DATA:
                    (sub,) = struct.unpack_from("<I", frame, 1)
                    self.messages.setdefault(sub, []).append(bytes(frame[13:]))

    def subscribe(self, subscriptions: dict[int, str]) -> None:
        with self.lock:
            subs = [{"id": i, "channelId": self.channels[topic]["id"]} for i, topic in subscriptions.items()]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def _port(log: Path, view: subprocess.Popen) -> int:
    deadline = time.monotonic() + 60
    while not (found := re.search(r"ws://127\.0\.0\.1:(\d+)", log.read_text())):
        assert view.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
        time.sleep(0.1)
    return int(found.group(1))


def test_view_advertises_the_graph_with_ros2msg_schemas_and_serves_what_it_published(graph, tmp_path):
    g, probe = graph
    log = tmp_path / "view.log"
    with open(log, "w") as out:
        view = subprocess.Popen(
            [str(BIN / "pickcell"), "view", "--domain-id", str(g.domain_id), "--port", "0"],
            env=processes.isolated_env(g.domain_id),
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        with connect(f"ws://127.0.0.1:{_port(log, view)}", subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            _check_view(Client(ws), g, probe)
        assert view.poll() is None
    finally:
        view.terminate()
        view.wait(timeout=30)


def _check_view(client: Client, g, probe) -> None:
    """The channels and schemas advertised, the layout's topics among them, and the frames and tf served."""
    wanted = {f"{NS}/camera/color/image_raw", f"{NS}/tf", f"{NS}/tf_static", f"{NS}/robot_description", "/diagnostics"}
    spin_until(probe, lambda: wanted <= client.channels.keys(), 60, g)
    with client.lock:
        color, tf = client.channels[f"{NS}/camera/color/image_raw"], client.channels[f"{NS}/tf"]
    assert (color["encoding"], color["schemaEncoding"], color["schemaName"]) == ("cdr", "ros2msg", "sensor_msgs/msg/Image")
    assert tf["schemaName"] == "tf2_msgs/msg/TFMessage" and "MSG: geometry_msgs/TransformStamped" in tf["schema"]
    layout = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    shown = {t.split(".")[0] for t in re.findall(r'"(/[a-z_0-9/]+(?:\.[a-z_]+)?)"', json.dumps(layout))}
    expected = {t for t in shown if not t.startswith(f"{NS}/policy/")}  # (Q map, markers, pose: a policy's; here the expert acts)
    spin_until(probe, lambda: expected <= client.channels.keys(), 30, g)
    with client.lock:
        markers = client.channels[f"{NS}/expert/markers"]
    assert markers["schemaName"] == "visualization_msgs/msg/MarkerArray" and "MSG: visualization_msgs/Marker" in markers["schema"]

    frames: dict[tuple[int, int], bytes] = {}
    tfs: dict[tuple[int, int], list] = {}
    probe.create_subscription(
        Image,
        f"{NS}/camera/color/image_raw",
        lambda m: frames.update({(m.header.stamp.sec, m.header.stamp.nanosec): bytes(m.data)}),
        qos_profile_sensor_data,
    )
    probe.create_subscription(
        TFMessage,
        f"{NS}/tf",
        lambda m: tfs.update({_stamp(m.transforms[0]): [t.child_frame_id for t in m.transforms]}),
        QoSProfile(depth=1000),
    )
    client.subscribe({1: f"{NS}/camera/color/image_raw", 2: f"{NS}/tf"})
    time.sleep(1.0)  # (the subscription reaches the server)
    reset = probe.create_client(ResetScene, f"{NS}/reset_scene")
    spin_until(probe, reset.service_is_ready, graph=g)
    answered = reset.call_async(ResetScene.Request(seed=3, mode="side"))
    spin_until(probe, lambda: answered.done() and len(client.messages.get(1, [])) >= 3 and len(client.messages.get(2, [])) >= 3, 120, g)

    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    with client.lock:
        served_frames, served_tfs = list(client.messages[1]), list(client.messages[2])
    images = [store.deserialize_cdr(raw, "sensor_msgs/msg/Image") for raw in served_frames]
    spin_until(probe, lambda: all((i.header.stamp.sec, i.header.stamp.nanosec) in frames for i in images), 30, g)
    for image in images:  # every frame served is a frame the camera published, byte for byte
        assert (image.height, image.width, image.encoding) == (160, 160, "rgb8")
        assert bytes(image.data) == frames[(image.header.stamp.sec, image.header.stamp.nanosec)]
    decoded = [store.deserialize_cdr(raw, "tf2_msgs/msg/TFMessage") for raw in served_tfs]
    spin_until(probe, lambda: all(_stamp(m.transforms[0]) in tfs for m in decoded), 30, g)
    for m in decoded:
        assert [t.child_frame_id for t in m.transforms] == tfs[_stamp(m.transforms[0])]
        assert all(t.header.frame_id.startswith("cell_0/") for t in m.transforms)


def _stamp(transform) -> tuple[int, int]:
    return transform.header.stamp.sec, transform.header.stamp.nanosec
