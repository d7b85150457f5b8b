"""The play schedule without ROS: latched topics first, recorded gaps over the rate, the
consumer pace waiting for each frame of the episode (and no longer than its wait), and an
episode bag read back with its namespace dropped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__Image as Image
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header

from pickcell_core.data.bags import BagWriter, pickcell_typestore
from pickcell_core.data.playback import Recorded, Schedule, cell_namespace_of, read_episode, relative_topic

ROOT = Path(__file__).resolve().parents[3]
STORE = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
S = 10**9


def _episode() -> list[Recorded]:
    """camera_info with every frame; STARTED, two frames each with a result, ENDED, a last frame."""
    return [
        Recorded("camera/color/camera_info", 0 * S, b"info0"),
        Recorded("episode", 1 * S, b"start", event="started"),
        Recorded("camera/color/image_raw", 2 * S, b"f1", stamp=(2, 0)),
        Recorded("camera/color/camera_info", 2 * S, b"info1"),
        Recorded("pick_result", 3 * S, b"r1"),
        Recorded("camera/color/image_raw", 4 * S, b"f2", stamp=(4, 0)),
        Recorded("pick_result", 5 * S, b"r2"),
        Recorded("episode", 6 * S, b"end", event="ended"),
        Recorded("camera/color/image_raw", 7 * S, b"f3", stamp=(7, 0)),
    ]


def test_latched_topics_open_the_play_with_their_last_message_and_results_are_not_played():
    order = [m.raw for m in Schedule(_episode()).messages]
    assert order == [b"info1", b"start", b"f1", b"f2", b"end", b"f3"]


def test_the_recorded_pace_keeps_the_gaps_divided_by_the_rate():
    schedule = Schedule(_episode(), "recorded", rate=2.0)
    assert [m.raw for m in schedule.due(100.0)] == [b"info1", b"start"]  # the origin: the first message not latched (1 s)
    assert schedule.due(100.49) == []
    assert [m.raw for m in schedule.due(100.5)] == [b"f1"]  # 1 s later in the bag, at rate 2
    assert [m.raw for m in schedule.due(103.0)] == [b"f2", b"end", b"f3"]
    assert schedule.done()


def test_the_consumer_pace_waits_for_each_frame_of_the_episode_only():
    schedule = Schedule(_episode(), "consumer", frame_wait_s=5.0)
    assert [m.raw for m in schedule.due(0.0)] == [b"info1", b"start"]
    assert schedule.due(0.19) == []  # the event is read first: EVENT_GAP_S (its recorded gap is 1 s)
    assert [m.raw for m in schedule.due(0.2)] == [b"f1"]
    assert schedule.due(1.0) == [] and not schedule.answered((9, 9))  # another frame's answer does not count
    assert schedule.answered((2, 0)) and not schedule.answered((2, 0))
    assert [m.raw for m in schedule.due(1.0)] == [b"f2"]
    assert schedule.due(5.9) == []
    assert [m.raw for m in schedule.due(6.0)] == [b"end"]  # f2's wait ran out
    assert [m.raw for m in schedule.due(6.2)] == [b"f3"]  # after the end: not waited for
    assert schedule.unanswered == [(4, 0)] and schedule.done()


def test_bad_paces_and_rates_are_refused():
    with pytest.raises(ValueError, match="pace 'fast'"):
        Schedule(_episode(), "fast")
    with pytest.raises(ValueError, match="rate 0"):
        Schedule(_episode(), rate=0)


def test_namespaces():
    assert cell_namespace_of(["/cell_0/episode", "/cell_0/camera/color/image_raw", "/tf"]) == "/cell_0"
    assert cell_namespace_of(["/h1/cell_2/episode"]) == "/h1/cell_2" and cell_namespace_of(["/tf"]) == ""
    with pytest.raises(ValueError, match="2 episode topics"):
        cell_namespace_of(["/cell_0/episode", "/cell_1/episode"])
    assert relative_topic("/cell_0/camera/color/image_raw", "/cell_0") == "camera/color/image_raw"
    assert relative_topic("/cell_01/episode", "/cell_0") == "/cell_01/episode" and relative_topic("/tf", "") == "/tf"


def _write(path: Path, complete: bool = True, frames: bool = True) -> Path:
    """An episode bag of cell_0: its STARTED event and (``frames``) one 2x2 colour frame."""
    writer = BagWriter(path, STORE)
    event_type = "pickcell_interfaces/msg/EpisodeEvent"
    start = STORE.types[event_type](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id="base_link"), event=0, episode=1, seed=3, mode="side", attempts=0, picked=0
    )
    writer.write("/cell_0/episode", event_type, 1 * S, STORE.serialize_cdr(start, event_type))
    if frames:
        header = Header(stamp=Time(sec=12, nanosec=34), frame_id="camera")
        image = Image(header=header, height=2, width=2, encoding="rgb8", is_bigendian=0, step=6, data=np.zeros(12, np.uint8))
        writer.write("/cell_0/camera/color/image_raw", "sensor_msgs/msg/Image", 2 * S, STORE.serialize_cdr(image, "sensor_msgs/msg/Image"))
    return writer.close(complete)


def test_an_episode_bag_is_read_with_its_namespace_dropped_and_bad_bags_are_named(tmp_path):
    messages, types = read_episode(_write(tmp_path / "episode_0001_seed_3"), STORE)
    assert types == {"episode": "pickcell_interfaces/msg/EpisodeEvent", "camera/color/image_raw": "sensor_msgs/msg/Image"}
    assert [(m.topic, m.event, m.stamp) for m in messages] == [("episode", "started", None), ("camera/color/image_raw", "", (12, 34))]
    with pytest.raises(ValueError, match="incomplete episode"):
        read_episode(_write(tmp_path / "episode_0002_seed_3", complete=False), STORE)
    with pytest.raises(ValueError, match="no colour frames"):
        read_episode(_write(tmp_path / "episode_0003_seed_3", frames=False), STORE)
    with pytest.raises(ValueError, match="not a bag"):
        read_episode(tmp_path, STORE)
