"""A skeleton topic recorded under another name in a bag that has the robot's ``/tf``: the reader falls back to
``/tf`` as documented, but says so, names the bag's topic most like the one asked for, and warns when ``/tf``
holds no skeleton joint at all (the replay would otherwise run without a skeleton, silently)."""

from __future__ import annotations

import logging

import pytest

from ocular_skill.bag.common import BagError, BagTopics
from ocular_skill.bag.reader import BagReader
from ocular_skill.bag.writer import BagWriter
from ocular_skill.messages.names import TF_MESSAGE
from tests.test_bag import ID, T, person, tf_message, write_images

RENAMED = BagTopics(skeleton="/k4a/body_tracking_data")


def robot_tf(w: BagWriter, stamp: float) -> None:
    msg = tf_message(w, [("base_link", "camera_link", stamp, (0.1, 0.0, 1.2), ID)])
    w.write_message(T.tf, TF_MESSAGE, msg, round(stamp * 1e9))


def test_a_renamed_skeleton_topic_beside_the_robots_tf_is_named_and_the_empty_tf_is_told(tmp_path, caplog):
    with BagWriter(tmp_path / "bag", RENAMED) as w:
        for i in range(3):
            write_images(w, 1.0 + i / 10)
            w.write_skeletons([person(i)], 1.0 + i / 10)
            robot_tf(w, 1.0 + i / 10)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        reader = BagReader(tmp_path / "bag")
        got = list(reader.frames())
    assert reader.skeleton_source == "tf" and len(got) == 3 and all(g.skeleton is None for g in got)
    text = caplog.text
    assert ("skeleton topic '/body_tracking_data' is not in the bag (did you mean '/k4a/body_tracking_data'? "
            "--skeleton-topic / BagTopics(skeleton=...)); reading skeletons from the joint frames of '/tf'") in text
    assert "topic /tf: no skeleton joint frame" in text and "['camera_link']" in text
    assert "every frame replays without a recorded skeleton" in text
    named = BagReader(tmp_path / "bag", RENAMED)
    assert named.skeleton_source == "markers" and all(g.skeleton is not None for g in named.frames())


def test_a_depth_skeleton_replay_is_not_warned_and_a_missing_skeleton_names_the_near_topic(tmp_path, caplog):
    with BagWriter(tmp_path / "bag", RENAMED) as w:
        write_images(w, 1.0)
        robot_tf(w, 1.0)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        assert len(list(BagReader(tmp_path / "bag", require_skeleton=False).frames())) == 1
    assert caplog.text == ""  # skeletons from depth: the recorded one is not needed
    with BagWriter(tmp_path / "tf", skeleton_format="tf_openni") as w:  # a tracker publishing on /tf
        write_images(w, 1.0)
        w.write_skeletons([person(0)], 1.0)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        (got,) = list(BagReader(tmp_path / "tf").frames())
    assert got.skeleton is not None and caplog.text == ""  # the documented fallback, nothing to warn about
    with BagWriter(tmp_path / "other", RENAMED) as w:
        write_images(w, 1.0)
        w.write_skeletons([person(0)], 1.0)
    with pytest.raises(BagError, match=r"no skeleton: .* \(did you mean '/k4a/body_tracking_data'\?"):
        BagReader(tmp_path / "other")
