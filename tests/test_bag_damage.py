"""A bag damaged in the middle (a bad sector, a partial copy) that still opens: the readable parts are read (an
MCAP chunk stepped over, sqlite3 up to the damage), the lost part is told (file, where, log times, messages) and
counted among the skips. ``ocular replay`` of such a bag: tests/test_replay_source_errors.py."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2.storage_mcap import McapReader

from ocular_skill.bag.damage import SKIP_DAMAGED
from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.bag.writer import write_session
from ocular_skill.session import SessionFrame
from ocular_skill.types import CameraIntrinsics
from tests.robust_scene import person, scene

SMALL = CameraIntrinsics(131.25, 131.25, 79.5, 59.5, 160, 120)
FRAMES = 60


def frames(first: int = 0, n: int = FRAMES) -> list[SessionFrame]:
    out = []
    for i in range(first, first + n):
        t = 1.0 + i / 30
        sk = person(0.3, t)
        out.append(SessionFrame(scene(sk.joints["right_hand"], t, noise=i + 1, k=SMALL), sk, None))
    return out


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("damage")
    session = frames()
    write_session(root / "mcap", session, compression="zstd")
    write_session(root / "sqlite", session, storage="sqlite3")
    return root


def damaged_mcap(bags: Path, tmp_path: Path) -> tuple[Path, tuple[int, int]]:
    """The zstd bag with the compressed data of its chunk two thirds in overwritten; that chunk's log times."""
    bag = tmp_path / "bag"
    shutil.copytree(bags / "mcap", bag)
    (f,) = bag.glob("*.mcap")
    reader = McapReader(f)
    reader.open()
    chunk = reader.chunks[len(reader.chunks) * 2 // 3]
    reader.close()
    data = bytearray(f.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 4096] = np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes()
    f.write_bytes(bytes(data))
    return bag, (chunk.message_start_time, chunk.message_end_time)


def test_a_damaged_mcap_chunk_loses_only_its_frames(bags, tmp_path, caplog):
    whole = [round(g.frame.stamp * 1e9) for g in BagReader(bags / "mcap").frames()]
    bag, (start, end) = damaged_mcap(bags, tmp_path)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        reader = BagReader(bag)
        got = [round(g.frame.stamp * 1e9) for g in reader.frames()]
    assert got == [s for s in whole if not start <= s <= end] and 0 < len(got) < len(whole) == FRAMES
    assert reader.skipped[SKIP_DAMAGED] > 0 and reader.damage
    (f,) = bag.glob("*.mcap")
    told = [r.getMessage() for r in caplog.records if "is damaged" in r.getMessage()]
    assert told and all(str(f) in m and "the chunk at byte" in m and "log time" in m for m in told), told
    assert f"{start / 1e9:.9f} s to {end / 1e9:.9f} s" in told[0]
    assert bag_info(bag)["message_count"] == bag_info(bags / "mcap")["message_count"]  # the summary is whole


def test_strict_makes_the_damage_an_error_naming_the_chunk(bags, tmp_path):
    from ocular_skill.bag.common import BagError

    bag, _ = damaged_mcap(bags, tmp_path)
    with pytest.raises(BagError, match="is damaged: the chunk at byte"):
        list(BagReader(bag, strict=True).frames())


def test_a_damaged_sqlite_page_stops_the_reading_there(bags, tmp_path, caplog):
    bag = tmp_path / "bag"
    shutil.copytree(bags / "sqlite", bag)
    (f,) = bag.glob("*.db3")
    data = bytearray(f.read_bytes())
    size = int.from_bytes(data[16:18], "big")  # the page size, from the database header
    # two thirds in, the first page of an image's chain of overflow pages (its first 4 bytes: the next page's
    # number, 1-based); a damaged table page would stop the bag opening at all (sqlite counts the rows)
    page = next(p for p in range(len(data) * 2 // 3 // size * size, len(data), size)
                if int.from_bytes(data[p : p + 4], "big") == p // size + 2)
    data[page : page + size] = np.random.default_rng(0).integers(0, 256, size, dtype=np.uint8).tobytes()
    f.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        reader = BagReader(bag)
        got = [g.frame.stamp for g in reader.frames()]
    assert 0 < len(got) < FRAMES and got == pytest.approx([1.0 + i / 30 for i in range(len(got))])
    assert reader.skipped[SKIP_DAMAGED] >= 2 * (FRAMES - len(got))  # the colour and depth images not read
    assert f"{f} is damaged: the rest of the file after log time" in caplog.text


def corrupt_markers(bags: Path, tmp_path: Path, which: list[int]) -> tuple[Path, list[int]]:
    """The uncompressed bag (``ros2 bag record``'s fastwrite preset: nothing checks a chunk's bytes) with the
    MarkerArray messages numbered ``which`` made undecodable (their marker count set to 2**31 - 1); their log
    times."""
    bag = tmp_path / "bag"
    shutil.copytree(bags / "none", bag)
    (f,) = bag.glob("*.mcap")
    reader = McapReader(f)
    reader.open()
    markers = [(t, raw) for c, t, raw in reader.messages([c for c in reader.connections
                                                          if c.topic == "/body_tracking_data"])]
    reader.close()
    data = bytearray(f.read_bytes())
    for i in which:
        at = data.find(markers[i][1])
        assert at > 0 and data.find(markers[i][1], at + 1) < 0
        data[at + 4 : at + 8] = (2**31 - 1).to_bytes(4, "little")
    f.write_bytes(bytes(data))
    return bag, [markers[i][0] for i in which]


@pytest.fixture(scope="module")
def uncompressed(bags: Path) -> Path:
    write_session(bags / "none", frames(), compression="none")
    return bags


@pytest.mark.parametrize("which", [[FRAMES // 2], [0]], ids=["middle", "first"])
def test_an_undecodable_message_in_an_uncompressed_bag_is_damage(uncompressed, tmp_path, caplog, which):
    bag, (stamp,) = corrupt_markers(uncompressed, tmp_path, which)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        reader = BagReader(bag)
        got = list(reader.frames())
    assert len(got) == FRAMES and sum(g.skeleton is None for g in got) <= 1
    assert reader.skipped[SKIP_DAMAGED] == 1 and [d.lost for d in reader.damage] == [(("/body_tracking_data", 1),)]
    (f,) = bag.glob("*.mcap")
    assert (f"{f} is damaged: a visualization_msgs/msg/MarkerArray message (log time {stamp / 1e9:.9f} s) is "
            "unreadable") in caplog.text


def test_a_topic_whose_messages_do_not_decode_is_an_error(uncompressed, tmp_path):
    from ocular_skill.bag.common import BagError

    bag, (first, _) = corrupt_markers(uncompressed, tmp_path, [0, 1])
    with pytest.raises(BagError, match=f"topic /body_tracking_data: message at log time {first / 1e9:.9f} s is not "
                                       "a valid visualization_msgs/msg/MarkerArray"):
        list(BagReader(bag).frames())
