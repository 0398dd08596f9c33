"""Bags as a recording leaves them: a sqlite3 directory whose ``metadata.yaml`` was never written (rosbag2 writes
it at the end; sqlite commits as it goes) reads like the whole bag, and the pytest plugin finds every bag the
reader opens (bare ``.db3`` files, directories without ``metadata.yaml``)."""

from __future__ import annotations

import logging

from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.bag.writer import BagWriter
from ocular_skill.testing.plugin import BagDirectory, is_bag
from tests.test_bag import person, write_images


def test_a_sqlite_recording_without_metadata_reads_like_the_whole_bag(tmp_path, caplog):
    bag = tmp_path / "bag"
    with BagWriter(bag, storage="sqlite3") as w:
        for i in range(3):
            write_images(w, 1.0 + i / 10)
            w.write_skeletons([person(i)], 1.0 + i / 10)
    whole = [g.frame.stamp for g in BagReader(bag).frames()]
    (bag / "metadata.yaml").unlink()
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        reader = BagReader(bag)
        assert [g.frame.stamp for g in reader.frames()] == whole and len(whole) == 3
    assert f"{bag} has no metadata.yaml (an interrupted recording?): reading its storage file bag.db3" in caplog.text
    info = bag_info(bag)
    assert info["storage"] == "sqlite3" and info["topics"]["/camera/color/image_raw"]["count"] == 3


def test_the_plugin_lists_every_bag_the_reader_opens(tmp_path):
    for name in ("a.mcap", "b.db3", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    for name, files in {"c_dir": ["metadata.yaml", "c.mcap"], "d_nometa": ["d.db3"], "e_nometa": ["e.mcap"],
                        "f_empty": []}.items():
        (tmp_path / name).mkdir()
        for f in files:
            (tmp_path / name / f).write_bytes(b"")
    assert [p.name for p in BagDirectory(tmp_path).bags()] == ["a.mcap", "b.db3", "c_dir", "d_nometa", "e_nometa"]
    assert not is_bag(tmp_path / "c_dir" / "c.mcap")  # the storage file of a rosbag2 directory is not a bag itself
