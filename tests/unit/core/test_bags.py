"""Episode bags without ROS: the incomplete mark, repair of a killed writer's bag (and of
nothing else: every other file keeps its bytes, the original is kept), and demonstration
loading that leaves out unfinished episodes and names an unreadable or out-of-frame bag."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as String

from pickcell_core.data.bags import BagWriter, is_complete, pickcell_typestore, read_messages, repair, repair_bags
from pickcell_core.data.demos import demonstrations, episode_bags

ROOT = Path(__file__).resolve().parents[3]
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


def _killed(path: Path, messages: int = 3) -> Path:
    """A bag whose writer was killed: its metadata.yaml gone, its MCAP file cut."""
    bag = _bag(path, messages, True)
    (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-200])
    return bag


def test_repair_touches_only_a_killed_writers_bag_and_leaves_every_byte_of_anything_else(tmp_path, not_a_bag, digest):
    """Random bytes named data.mcap beside other files, an MCAP file beside a stranger, a
    file with the wrong magic bytes, a symbolic link loop named like a bag's file: each is
    refused with a ValueError naming it, and no byte under the folder changes."""
    hostile = not_a_bag
    before = digest(tmp_path)
    with pytest.raises(ValueError, match=r"hostile is not a killed recorder's bag.*keep_me.txt, notes.md; nothing was changed"):
        repair_bags(tmp_path, STORE)
    assert digest(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["hostile"]
    (hostile / "keep_me.txt").unlink()
    (hostile / "notes.md").unlink()
    with pytest.raises(ValueError, match=r"data.mcap is not an MCAP file"):
        repair_bags(hostile, STORE)
    (hostile / "data.mcap").unlink()
    (hostile / "data.mcap").symlink_to("data.mcap")  # a loop: opening it fails with ELOOP
    with pytest.raises(ValueError, match=r"data.mcap is not a regular file"):
        repair_bags(tmp_path, STORE)
    (hostile / "data.mcap").unlink()
    stranger = _killed(tmp_path / "episode_0001_seed_1")
    (stranger / "stranger.bin").write_bytes(b"\x00" * 10)
    killed = _killed(tmp_path / "episode_0002_seed_2")
    before = digest(tmp_path)
    with pytest.raises(ValueError, match=r"episode_0001_seed_1 is not a killed recorder's bag.*stranger.bin"):
        repair_bags(tmp_path, STORE)  # every bag is checked before any is touched
    assert digest(tmp_path) == before and killed.is_dir()
    with pytest.raises(ValueError, match="is not a directory"):
        repair_bags(tmp_path / "episode_0002_seed_2" / "episode_0002_seed_2.mcap", STORE)


def test_repair_keeps_the_original_beside_the_repaired_bag_and_never_repairs_it_again(tmp_path, digest):
    killed = _killed(tmp_path / "episode_0001_seed_1", messages=5)
    (tmp_path / "episode_0001_seed_1.orig").mkdir()  # someone's folder of that name is not overwritten
    (tmp_path / "episode_0001_seed_1.orig" / "mine.txt").write_text("mine")
    before = digest(killed)
    [repaired] = repair_bags(tmp_path, STORE)
    original = tmp_path / "episode_0001_seed_1.orig_2"
    assert repaired == tmp_path / "episode_0001_seed_1_incomplete" and digest(original) == before
    assert (tmp_path / "episode_0001_seed_1.orig" / "mine.txt").read_text() == "mine"
    assert [m.data[:6] for _, _, m in read_messages(repaired, STORE)] == [f"{i:06d}" for i in range(5)]  # (the cut took the summary)
    assert repair_bags(tmp_path, STORE) == []  # the originals are not bags to repair
    _bag(tmp_path / "episode_0002_seed_2", 2, True)
    with pytest.warns(UserWarning) as warned:
        assert [b.name for b in episode_bags(tmp_path)] == ["episode_0002_seed_2"]
    assert "left out 1 incomplete" in str(warned[0].message) and ".orig" not in str(warned[0].message)


def test_a_demonstration_whose_pixel_is_outside_its_frame_is_refused_naming_the_bag(tmp_path, pick_bag):
    for episode, pixel in enumerate(((7, 7), (60000, 3)), start=1):
        pick_bag(tmp_path / f"episode_{episode:04d}_seed_{episode}", pixel)
    with pytest.raises(ValueError, match=r"episode_0002_seed_2: pick step 0 chose pixel \(60000, 3\), outside its 8 x 8 px frame"):
        demonstrations(tmp_path)
    assert demonstrations(tmp_path, max_episodes=1).pixels.tolist() == [[7, 7]]


def test_a_killed_bag_whose_pick_is_outside_its_frame_is_not_repaired(tmp_path, pick_bag, digest):
    """No recording of a cell picks off its image: refused, every byte left, before any bag is touched."""
    good = pick_bag(tmp_path / "episode_0001_seed_1", (7, 7), killed=True)
    pick_bag(tmp_path / "episode_0002_seed_2", (60000, 3), killed=True)
    before = digest(tmp_path)
    with pytest.raises(ValueError, match=r"episode_0002_seed_2 is no recording of a cell: its pick of step 0 chose pixel \(60000, 3\)"):
        repair_bags(tmp_path, STORE)
    assert digest(tmp_path) == before
    assert repair(good, STORE, ended=lambda topic, cdr: True).name == "episode_0001_seed_1"


def test_a_bag_killed_before_anything_reached_the_disk_is_repaired_empty(tmp_path, digest):
    """Its .mcap file empty, or holding the first bytes of MCAP's magic only (the recorder died
    right after opening it): an empty bag marked incomplete, the original kept; other short
    bytes are no MCAP file."""
    for name, data in (("episode_0001_seed_1", b""), ("episode_0002_seed_2", b"\x89MC")):
        folder = tmp_path / name
        folder.mkdir()
        (folder / f"{name}.mcap").write_bytes(data)
        repaired = repair(folder, STORE, ended=lambda topic, cdr: True)
        assert repaired.name == f"{name}_incomplete" and list(read_messages(repaired, STORE)) == []
        assert (tmp_path / f"{name}.orig" / f"{name}.mcap").read_bytes() == data
    stranger = tmp_path / "episode_0003_seed_3"
    stranger.mkdir()
    (stranger / "episode_0003_seed_3.mcap").write_bytes(b"\x89MX")
    before = digest(tmp_path)
    with pytest.raises(ValueError, match="is not an MCAP file"):
        repair(stranger, STORE, ended=lambda topic, cdr: True)
    assert digest(tmp_path) == before
