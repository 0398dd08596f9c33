"""ocular_skill.testing.replay leaves nothing behind and refuses what it cannot do: it never learns into the
configured (real) store unless store= names it, its temporary store goes without a ResourceWarning (also when the
replay raises), the skill's keys (an unused label) are off the blackboard afterwards, and bad arguments are named."""

from __future__ import annotations

import dataclasses
import gc
import logging
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import py_trees
import pytest

from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig, StoreConfig
from ocular_skill.replay.driver import SKIP_STAMP
from ocular_skill.session import SessionFrame
from ocular_skill.sources import LatestFrameSource
from ocular_skill.store import ObjectStore
from ocular_skill.testing import frames_until, learning_matched, replay
from ocular_skill.tree.subtree import create_subtree
from ocular_skill.types import CameraIntrinsics, RGBDFrame


@pytest.fixture(scope="module")
def prefix(ocular_session):
    """The first 5 s of the small session: the box is learned (3.4-4 s)."""
    return list(frames_until(ocular_session.frames(), 5.0))


def tiny_frames(n: int = 3) -> list[RGBDFrame]:
    k = CameraIntrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
    return [RGBDFrame(np.zeros((24, 32, 3), np.uint8), np.ones((24, 32), np.float32), k, i / 30) for i in range(n)]


class Explodes(py_trees.behaviour.Behaviour):
    def update(self):
        raise RuntimeError("boom")


def test_a_built_tree_set_up_first_never_learns_into_the_configured_store(prefix, tmp_path):
    real = tmp_path / "real-objects"  # stands for ~/.local/share/ocular_skill/objects
    config = learning_matched(dataclasses.replace(OcularConfig(), store=StoreConfig(str(real))), 2, 0.5)
    skill = create_subtree(config, clock=ManualClock(), source=LatestFrameSource())
    py_trees.trees.setup(skill)  # as create_subtree's docstring says: the skill's store is now the configured one
    configured = skill.ocular_context.store
    assert configured.directory == real
    result = replay(prefix, skill, labels="red_box")
    assert result.learned == ["red_box"] and result.store.names() == ["red_box"]
    assert result.store.directory == Path(result.workdir.name) != real
    assert not (real / "red_box.npz").exists()
    assert skill.ocular_context.store is configured  # the tree has its own store back
    other = create_subtree(config, clock=ManualClock(), source=LatestFrameSource())
    py_trees.trees.setup(other)
    named = replay(prefix[:3], other, store=real)  # named: learned into it
    assert named.store.directory == real and named.workdir is None


def test_the_temporary_store_goes_without_a_resource_warning_also_when_the_replay_raises(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = replay(tiny_frames(), lambda context: py_trees.behaviours.Success(name="Idle"))
        directory = Path(result.workdir.name)
        assert directory.parent == tmp_path and directory.is_dir()
        del result
        gc.collect()
        assert not directory.exists()
        with pytest.raises(RuntimeError, match="boom"):
            replay(tiny_frames(), lambda context: Explodes(name="x"))
        assert list(tmp_path.iterdir()) == []  # removed at once, not when the traceback goes
        gc.collect()
    assert [w for w in caught if issubclass(w.category, ResourceWarning)] == []
    result = replay(tiny_frames(), lambda context: py_trees.behaviours.Success(name="Idle"))
    result.workdir.cleanup()
    assert list(tmp_path.iterdir()) == [] and "removed" in repr(result.workdir)


def test_a_replay_leaves_neither_an_unused_label_nor_the_skills_keys_on_the_blackboard(prefix):
    storage = py_trees.blackboard.Blackboard.storage
    storage["/mine"] = "the user's own key"
    config = learning_matched(OcularConfig(), 2, 0.5)
    result = replay(prefix, config=config, labels=["mug", "cup"])  # one object is shown: "cup" is not used
    assert result.learned == ["mug"]
    assert "/ocular/pending_label" not in storage
    assert sorted(k for k in storage if k.startswith("/ocular/")) == []
    assert storage["/mine"] == "the user's own key"
    with pytest.raises(RuntimeError, match="boom"):
        replay(tiny_frames(), lambda context: py_trees.composites.Sequence(
            "Robot", memory=False, children=[py_trees.behaviours.Success(name="Ok"), Explodes(name="x")]),
            labels=["mug"])
    assert "/ocular/pending_label" not in storage


def test_bad_arguments_are_named_with_what_is_accepted():
    with pytest.raises(ValueError, match=r"speed= must be one of 'max', 'realtime'.*got 'realtim'"):
        replay([], speed="realtim")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"labels= must be a name or a list of names \(str\).*got int 5"):
        replay([], labels=5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"labels\[1\] is int 3, not a name"):
        replay([], labels=["mug", 3])  # type: ignore[list-item]
    for until in (-1, math.nan, "5"):
        with pytest.raises(ValueError, match=r"until= must be None or a number of seconds >= 0"):
            replay([], until=until)  # type: ignore[arg-type]
    assert replay([], labels="mug", speed="realtime", until=0).frames == 0


def restamped(frame: RGBDFrame, stamp: float) -> RGBDFrame:
    return RGBDFrame(frame.color, frame.depth, frame.intrinsics, stamp)


@pytest.mark.parametrize("at", [0, 3])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "minus_inf"])
def test_until_counts_from_the_first_finite_stamp_and_passes_a_non_finite_one_to_the_driver(caplog, bad, at):
    """A frame stamped NaN / +-inf neither starts the until= prefix nor ends it: the driver skips and names it."""
    items = tiny_frames(60)  # 2 s at 30 fps
    items[at] = restamped(items[at], bad)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.replay"):
        result = replay(items, lambda context: py_trees.behaviours.Success(name="Idle"), until=0.5)
    inside = 15 if at == 0 else 14  # 0.5 s from the first finite stamp: 15 frames, less the skipped one inside
    assert result.frames == inside and result.skipped == {SKIP_STAMP: 1}
    assert result.timeline.records[-1].t == pytest.approx(14 / 30)
    assert f"skipping the frame at index {at} of the source: stamped {bad!r}" in caplog.text
    kept = list(frames_until([SessionFrame(f, None, None) for f in items], 0.5))
    assert len(kept) == inside + 1 and kept[at].frame is items[at]


@pytest.mark.parametrize("until", [np.float32(0.2), np.int64(1), np.float64(0.2), np.inf], ids=repr)
def test_until_may_be_a_numpy_number(until):
    """An until= computed from an array of stamps; inf: the whole source."""
    expected = {0.2: 6, 1: 12, math.inf: 12}[round(float(until), 6) if math.isfinite(until) else math.inf]
    assert replay(tiny_frames(12), lambda context: py_trees.behaviours.Success(name="Idle"),
                  until=until).frames == expected
    for bad in (np.float64(math.nan), np.int64(-1), np.bool_(True), True):
        with pytest.raises(ValueError, match=r"until= must be None or a number of seconds >= 0.*got "):
            replay([], until=bad)  # type: ignore[arg-type]


def test_a_refused_replay_of_a_built_tree_leaves_its_keys_on_the_blackboard(tmp_path):
    """Nothing ran: the live tree's next label (set by the user) must not be wiped with the skill's keys."""
    storage = py_trees.blackboard.Blackboard.storage
    skill = create_subtree(OcularConfig(), clock=ManualClock(), source=LatestFrameSource(),
                           store=ObjectStore(tmp_path / "mine"))
    storage["/ocular/pending_label"] = "mug"
    with pytest.raises(ValueError, match="already has a store"):
        replay([], skill, store=tmp_path / "other")
    assert storage.get("/ocular/pending_label") == "mug"
    no_manual_clock = create_subtree(OcularConfig(), source=LatestFrameSource(), store=ObjectStore(tmp_path / "a"))
    with pytest.raises(TypeError, match="ManualClock"):
        replay([], no_manual_clock)
    assert storage.get("/ocular/pending_label") == "mug"
    replay([], skill)  # a run (of no frames) clears them
    assert "/ocular/pending_label" not in storage
    replay(tiny_frames(3), skill)  # the tree ran: its clock is at the last stamp
    storage["/ocular/pending_label"] = "mug"
    with pytest.raises(ValueError, match="before the skill's clock"):  # a recording before it: refused, as the store
        replay(tiny_frames(3), skill)
    assert storage.get("/ocular/pending_label") == "mug"
