"""A bag cut short by an interrupted recording (issue 8): read what is readable and say where it stopped."""

from __future__ import annotations

import logging
import shutil

import pytest

from ocular_skill.bag.common import BagError
from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.bag.writer import write_session
from ocular_skill.session import SessionFrame
from ocular_skill.types import CameraIntrinsics
from tests.robust_scene import person, scene

SMALL = CameraIntrinsics(131.25, 131.25, 79.5, 59.5, 160, 120)
FRAMES = 40


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "session"
    frames = []
    for i in range(FRAMES):
        t = 1.0 + i / 30
        sk = person(0.3, t)
        frames.append(SessionFrame(scene(sk.joints["right_hand"], t, noise=i + 1, k=SMALL), sk, None))
    for compression in ("none", "zstd"):
        write_session(path.with_name(f"session_{compression}"), frames, compression=compression)
    return path.parent


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("keep", [0.5, 0.9])
@pytest.mark.parametrize("as_directory", [True, False], ids=["bag_dir", "mcap_file"])
def test_a_truncated_mcap_is_read_up_to_the_cut(bag, tmp_path, caplog, compression, keep, as_directory):
    whole = bag / f"session_{compression}"
    cut = tmp_path / "cut"
    shutil.copytree(whole, cut)
    (cut / "metadata.yaml").unlink()  # an interrupted recording never writes it
    (mcap,) = cut.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * keep)])
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag"):
        reader = BagReader(cut if as_directory else mcap)
        frames = list(reader.frames())
    assert 0 < len(frames) < FRAMES
    stamps = [f.frame.stamp for f in frames]
    assert stamps == sorted(stamps) and stamps[0] == pytest.approx(1.0)
    assert all(f.skeleton is not None for f in frames)
    warning = " ".join(r.getMessage() for r in caplog.records)
    assert "truncated" in warning and "log time" in warning and "byte" in warning, warning
    info = bag_info(cut)
    assert info["message_count"] > 0 and info["end"] > info["start"] == pytest.approx(1.0, abs=0.05)


def test_a_whole_bag_is_read_as_before_and_junk_is_still_refused(bag, tmp_path):
    assert len(list(BagReader(bag / "session_none").frames())) == FRAMES
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 10)
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        BagReader(junk)


@pytest.mark.parametrize("bad", ["a\x00b.mcap", "a" * 300 + ".mcap"], ids=["nul", "too_long"])
def test_replay_refuses_an_impossible_bag_path_with_rc_2(bad, tmp_path, capsys):
    from ocular_skill import cli

    assert cli.main(["replay", str(tmp_path / bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and ("cannot open" in err or "no such bag" in err) and "\x00" not in err
