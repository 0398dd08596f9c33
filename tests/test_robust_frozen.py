"""A frozen camera driver that re-stamps its last image (same pixels, new stamps), and FrameIntake's ``max_age``
checked at tree load (issue 8)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from ocular_skill import create_subtree
from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.intake import FrameIntake
from ocular_skill.clock import ManualClock
from ocular_skill.config import IntakeConfig, LearningConfig, OcularConfig
from ocular_skill.sources import LatestFrameSource, frame_fingerprint
from ocular_skill.store import ObjectStore
from ocular_skill.tree.loader import load_tree
from ocular_skill.types import RGBDFrame
from ocular_skill.yamlsupport import YamlError
from tests.robust_scene import person, scene

RATE = 30.0
REACH = 0.7  # a stretched arm: LEARN


def restamped(frame: RGBDFrame, stamp: float) -> RGBDFrame:
    """What a frozen driver publishes: the same pixels (new arrays, as decoded from a new message), a new stamp."""
    return RGBDFrame(frame.color.copy(), frame.depth.copy(), frame.intrinsics, stamp)


def test_fingerprint_tells_repeated_pixels_from_a_new_frame():
    hand = person(REACH, 0.0).joints["right_hand"]
    a, b = scene(hand, 1.0, noise=1), scene(hand, 1.0, noise=2)
    assert frame_fingerprint(a) == frame_fingerprint(restamped(a, 2.0))
    assert frame_fingerprint(a) != frame_fingerprint(b)  # the sensor's noise alone makes a new frame
    c = restamped(a, 2.0)
    c.color[::24][0, 0, 0] ^= 1  # one pixel of a hashed row
    assert frame_fingerprint(a) != frame_fingerprint(c)


@pytest.fixture
def skill(tmp_path):
    """The whole skill, learning 3 views 0.1 s apart (shorter than intake.max_age 0.5 s)."""
    config = OcularConfig(learning=LearningConfig(views=3, view_interval=0.1, timeout=5.0),
                          intake=IntakeConfig(max_age=0.5))
    clock, source, store = ManualClock(), LatestFrameSource(), ObjectStore(tmp_path / "objects")
    root = create_subtree(config=config, store=store, clock=clock, source=source)
    py_trees.trees.setup(root)
    return root, clock, source, store


def _node(root, name: str):
    return next(n for n in root.iterate() if n.name == name)


def test_a_driver_restamping_its_last_image_gives_one_view_and_then_fails_as_frozen(skill):
    root, clock, source, store = skill
    hand = person(REACH, 0.0).joints["right_hand"]
    intake, cycle = _node(root, "FrameIntake"), _node(root, "LearningCycle")
    frozen = None
    feedback, statuses, learning = [], [], []
    for i in range(40):  # 4 live frames, then 36 ticks (1.2 s) of the driver re-stamping the 5th
        t = i / RATE
        clock.set(t)
        if i <= 4:
            frame = scene(hand, t, noise=i + 1)
            frozen = frame
        else:
            frame = restamped(frozen, t)
        source.set(frame, person(REACH, t))
        root.tick_once()
        feedback.append(intake.feedback_message)
        statuses.append(intake.status)
        learning.append(cycle.feedback_message)
    events = root.ocular_context.events
    captured = [d for _, k, d in events if k == "view_captured"]
    assert captured, "the stretched arm should have started a learning cycle and taken views"
    assert len([d for d in captured if d["stamp"] >= frozen.stamp]) <= 1, captured
    assert not [d for _, k, d in events if k == "learn_finished"] and store.names() == []
    assert any("frame repeats the pixels of the frame stamped" in f for f in feedback[5:]), feedback
    assert any("waiting for a new frame" in f for f in learning), learning
    # 0.5 s after the frozen frame's first stamp the intake fails, saying why, once as an event
    assert statuses[-1] == Status.FAILURE and feedback[-1].startswith("camera frozen:"), feedback[-1]
    assert "repeat the pixels of the frame stamped" in feedback[-1]
    frozen_events = [d for _, k, d in events if k == "camera_frozen"]
    assert len(frozen_events) == 1 and frozen_events[0]["since"] == pytest.approx(frozen.stamp)
    # the camera comes back: the cycle finishes with views of three distinct frames
    for i in range(40, 60):
        t = i / RATE
        clock.set(t)
        source.set(scene(hand, t, noise=i + 1), person(REACH, t))
        root.tick_once()
    ((_, model),) = store.items()
    assert model.n_views == 3 and len({v.stamp for v in model.views}) == 3


def test_a_slow_driver_duplicating_frames_is_not_frozen(skill):
    """A 15 Hz sensor published at 30 Hz (every frame twice, new stamps): never stale, never 'frozen'."""
    root, clock, source, _ = skill
    hand = person(0.25, 0.0).joints["right_hand"]
    intake = _node(root, "FrameIntake")
    frame = None
    for i in range(30):
        t = i / RATE
        clock.set(t)
        frame = scene(hand, t, noise=i + 1) if i % 2 == 0 else restamped(frame, t)
        source.set(frame, person(0.25, t))
        root.tick_once()
        assert intake.status == Status.SUCCESS, intake.feedback_message
    assert not [k for _, k, _ in root.ocular_context.events if k == "camera_frozen"]


@pytest.mark.parametrize("bad", ["-1.0", "-0.1", "0.0", ".nan"])
def test_frame_intake_max_age_must_be_positive_at_tree_load(tmp_path: Path, bad: str):
    tree = tmp_path / "tree.yaml"
    tree.write_text(f"root:\n  type: FrameIntake\n  params: {{max_age: {bad}}}\n")
    with pytest.raises(YamlError, match="max_age") as err:
        load_tree(tree, OcularContext(source=LatestFrameSource()))
    assert "tree.yaml:" in str(err.value)


def test_frame_intake_max_age_checked_when_built_in_python():
    with pytest.raises(ValueError, match=r"parameter 'max_age' must be a finite number of seconds > 0, got -2"):
        FrameIntake(context=OcularContext(), max_age=-2.0)
    with pytest.raises(ValueError, match="max_age"):
        FrameIntake(context=OcularContext(), max_age=math.nan)
    assert FrameIntake(context=OcularContext(), max_age=0.25).max_age == 0.25
    assert np.isfinite(FrameIntake(context=OcularContext()).max_age)  # None: the config's


def test_a_param_in_place_of_a_config_key_is_held_to_that_keys_bounds():
    # config.intake.max_age is at most 3600 s; the param that overrides it may not be more (a tree file too)
    with pytest.raises(ValueError, match=r"FrameIntake params \(max_age\): intake\.max_age must be"):
        FrameIntake(context=OcularContext(), max_age=1e9)
    assert FrameIntake(context=OcularContext(), max_age=3600.0).max_age == 3600.0


def test_detect_frozen_off_takes_repeated_pixels_as_new_frames(tmp_path):
    """A simulated camera without a noise model, watching a still scene, repeats its pixels exactly while it works:
    ``intake.detect_frozen: false`` takes each new stamp as a new frame instead of failing as frozen."""
    hand = person(REACH, 0.0).joints["right_hand"]
    still = scene(hand, 0.0, noise=1)
    for detect, expect_frozen in ((True, True), (False, False)):
        config = OcularConfig(intake=IntakeConfig(max_age=0.5, detect_frozen=detect))
        clock, source = ManualClock(), LatestFrameSource()
        intake = FrameIntake(context=OcularContext(config=config, clock=clock, source=source))
        intake.setup()
        statuses = []
        for i in range(45):  # 1.5 s of the same pixels, three times max_age
            t = i / RATE
            clock.set(t)
            source.set(restamped(still, t), person(REACH, t))
            statuses.append(intake.update())
        frozen = "camera frozen" in intake.feedback_message
        assert frozen == expect_frozen, intake.feedback_message
        assert (statuses[-1] == Status.SUCCESS) == (not expect_frozen)
        if not detect:
            assert intake.read("frame").stamp == pytest.approx(44 / RATE)  # the newest stamp, not the first
        intake.blackboard.unregister(clear=True)


def test_detect_frozen_must_be_a_boolean(tmp_path):
    from ocular_skill.config import load_config

    path = tmp_path / "c.yaml"
    path.write_text("intake:\n  detect_frozen: 3\n")
    with pytest.raises(YamlError, match=r"c.yaml:2:.*detect_frozen"):
        load_config(path)
