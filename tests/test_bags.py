"""Episode bags without ROS: the incomplete mark, repair of a killed writer's bag, and
demonstration loading that leaves out unfinished episodes and names an unreadable bag."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String

from pickcell_core.data.bags import BagWriter, is_complete, pickcell_typestore, read_messages, repair
from pickcell_core.data.demos import demonstrations, episode_bags

ROOT = Path(__file__).resolve().parents[1]
STORE = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])


def _bag(path: Path, messages: int, complete: bool, size: int = 100) -> Path:
    writer = BagWriter(path, STORE)
    for i in range(messages):
        cdr = STORE.serialize_cdr(String(data=f"{i:06d}" + "x" * size), "std_msgs/msg/String")
        writer.write("/cell_0/note", "std_msgs/msg/String", 1_000 + i, cdr)
    return writer.close(complete)


def test_an_episode_closed_before_its_end_is_marked_incomplete(tmp_path):
    whole, cut = _bag(tmp_path / "episode_0001_seed_1", 3, True), _bag(tmp_path / "episode_0002_seed_2", 3, False)
    assert whole.name == "episode_0001_seed_1" and is_complete(whole)
    assert cut.name == "episode_0002_seed_2_incomplete" and not is_complete(cut)
    with Reader(cut) as reader:
        assert reader.message_count == 3  # still readable
    again = _bag(tmp_path / "episode_0002_seed_2", 1, False)  # the episode tried again (a restarted executor), cut again
    assert again.name == "episode_0002_seed_2_incomplete_2" and not is_complete(again)
    with pytest.raises(FileExistsError):
        BagWriter(whole, STORE)


def test_repair_rebuilds_a_killed_writers_bag_from_its_whole_messages(tmp_path):
    bag = _bag(tmp_path / "episode_0001_seed_1", 30, True, size=100_000)  # ~3 MB: three chunks of 1 MB
    (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 2 // 3])  # cut as by a kill
    repaired = repair(bag, STORE, ended=lambda topic, cdr: False)
    assert repaired.name == "episode_0001_seed_1_incomplete" and not bag.exists()
    notes = [m.data[:6] for _, _, m in read_messages(repaired, STORE)]
    assert 10 <= len(notes) < 30 and notes == [f"{i:06d}" for i in range(len(notes))]
    with pytest.raises(ValueError, match="nothing to repair"):
        repair(repaired, STORE, ended=lambda topic, cdr: False)
    early = _bag(tmp_path / "episode_0002_seed_2", 3, True)  # killed before its first chunk went out
    (early / "metadata.yaml").unlink()
    mcap = next(early.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:100])
    empty = repair(early, STORE, ended=lambda topic, cdr: True)
    assert empty.name == "episode_0002_seed_2_incomplete" and not is_complete(empty) and list(read_messages(empty, STORE)) == []


def test_demonstrations_leave_out_incomplete_bags_with_a_warning_and_name_an_unreadable_one(tmp_path):
    _bag(tmp_path / "episode_0001_seed_1", 2, True)
    _bag(tmp_path / "episode_0002_seed_2", 2, False)
    killed = tmp_path / "episode_0003_seed_3"
    killed.mkdir()
    (killed / "episode_0003_seed_3.mcap").write_bytes(b"\x89MCAP0\r\n")
    with pytest.warns(UserWarning, match=r"left out 2 incomplete.*episode_0002_seed_2_incomplete.*pickcell bag repair"):
        assert [b.name for b in episode_bags(tmp_path)] == ["episode_0001_seed_1"]
    garbage = next((tmp_path / "episode_0001_seed_1").glob("*.mcap"))
    garbage.write_bytes(b"not an mcap file")
    with pytest.warns(UserWarning), pytest.raises(ValueError, match=r"bag .*episode_0001_seed_1 cannot be read"):
        demonstrations(tmp_path)
