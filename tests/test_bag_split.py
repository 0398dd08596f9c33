"""A split MCAP bag (``ros2 bag record --max-bag-size``: several files) whose last file was cut (power loss), with
or without its ``metadata.yaml``: the complete files are read, then the readable part of the cut one, in recording
order, with a warning naming the cut file."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest
import yaml

from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.bag.split import recording_order
from ocular_skill.bag.writer import write_session
from tests.test_bag_damage import frames


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("split")
    write_session(root / "a", frames(0, 20))
    write_session(root / "b", frames(20, 40))  # 2 MB: two 1 MiB chunks
    return root


def split_bag(bags: Path, where: Path, *, metadata: bool) -> Path:
    """A two-file split recording (split_0: 20 frames, split_1: 40) whose last file is cut at 3/4."""
    split = where / "split"
    split.mkdir()
    for i, name in enumerate("ab"):
        shutil.copy(next((bags / name).glob("*.mcap")), split / f"split_{i}.mcap")
    if metadata:
        meta = yaml.safe_load((bags / "a" / "metadata.yaml").read_text())
        info = meta["rosbag2_bagfile_information"]
        info["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
        info["files"] = [dict(info["files"][0], path=f"split_{i}.mcap") for i in range(2)]
        (split / "metadata.yaml").write_text(yaml.safe_dump(meta))
    last = split / "split_1.mcap"
    last.write_bytes(last.read_bytes()[: last.stat().st_size * 3 // 4])
    return split


@pytest.mark.parametrize("metadata", [True, False], ids=["metadata", "no_metadata"])
def test_a_split_bag_with_its_last_file_cut_reads_the_complete_files(bags, tmp_path, caplog, metadata):
    split = split_bag(bags, tmp_path, metadata=metadata)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        got = [g.frame.stamp for g in BagReader(split).frames()]
    assert 20 < len(got) < 60 and got == pytest.approx([1.0 + i / 30 for i in range(len(got))])
    assert "split_1.mcap is truncated" in caplog.text and "split_0.mcap, split_1.mcap" in caplog.text
    info = bag_info(split)
    assert info["storage"] == "mcap" and len(got) <= info["topics"]["/camera/color/image_raw"]["count"] <= len(got) + 1


def test_split_files_are_read_in_recording_order(tmp_path):
    files = [tmp_path / f"rec_{i}.mcap" for i in (10, 2, 1, 0)]
    assert [f.name for f in recording_order(tmp_path, files)] == ["rec_0.mcap", "rec_1.mcap", "rec_2.mcap",
                                                                   "rec_10.mcap"]
    (tmp_path / "metadata.yaml").write_text(yaml.safe_dump(
        {"rosbag2_bagfile_information": {"relative_file_paths": ["rec_10.mcap", "rec_2.mcap"]}}))
    assert [f.name for f in recording_order(tmp_path, files)][:2] == ["rec_10.mcap", "rec_2.mcap"]


@pytest.mark.parametrize(("names", "error"), [
    (("kitchen", "office"), "not named as one split bag's .*: kitchen.mcap, office.mcap"),
    (("rec_0", "rec_1"), r"not one split bag: rec_0.mcap \(log time 1.000 to 1.633 s\) and rec_1.mcap \(1.000 to "
                         r"1.633 s\) overlap"),
], ids=["names", "overlap"])
def test_separate_recordings_in_one_directory_are_refused_naming_them(bags, tmp_path, names, error):
    """Two recordings copied into one directory (no metadata.yaml) are not read as one split bag: the second's
    frames would all be dropped as going backwards, or replayed as one session with the first."""
    from ocular_skill.bag.common import BagError

    for name in names:
        shutil.copy(next((bags / "a").glob("*.mcap")), tmp_path / f"{name}.mcap")
    with pytest.raises(BagError, match=error):
        list(BagReader(tmp_path).frames())


@pytest.mark.parametrize(("content", "said"), [(b"\0" * 200_000, "is not an MCAP file"), (b"", "is empty")],
                         ids=["zeroed", "empty"])
def test_a_split_file_that_is_not_mcap_is_named_and_left_out(bags, tmp_path, caplog, content, said):
    split = split_bag(bags, tmp_path, metadata=False)
    (split / "split_2.mcap").write_bytes(content)  # zeroed by a bad copy / the next file just opened
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        got = list(BagReader(split).frames())
    assert len(got) > 20 and f"split_2.mcap {said}" in caplog.text
    assert "split_2.mcap is truncated" not in caplog.text
