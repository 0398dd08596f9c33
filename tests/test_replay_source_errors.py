"""The replay driver and ``ocular replay`` facing bad input from the frame source: a frame stamped NaN or inf is
skipped with a warning naming it (the clock cannot be set to it); a source failing to read mid-run (a bag damaged
or invalid further on) ends the run with the result of the frames replayed, as Ctrl-C does; a bag read past its
damage is replayed, its report written, and ``ocular replay`` exits 2 saying the bag is damaged."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator

import py_trees
import pytest

from ocular_skill.bag.common import BagError
from ocular_skill.bag.reader import BagReader
from ocular_skill.bag.writer import write_session
from ocular_skill.cli import main
from ocular_skill.replay.driver import SKIP_STAMP, ReplayAborted
from ocular_skill.session import SessionFrame
from ocular_skill.testing import replay
from ocular_skill.types import CameraIntrinsics, RGBDFrame
from tests.robust_scene import person, scene
from tests.test_bag_damage import SKIP_DAMAGED, damaged_mcap
from tests.test_bag_damage import frames as damage_frames

SMALL = CameraIntrinsics(131.25, 131.25, 79.5, 59.5, 160, 120)


def frames(n: int = 12) -> list[SessionFrame]:
    out = []
    for i in range(n):
        t = 1.0 + i / 30
        sk = person(0.3, t)
        out.append(SessionFrame(scene(sk.joints["right_hand"], t, noise=i + 1, k=SMALL), sk, None))
    return out


def stamped(item: SessionFrame, stamp: float) -> SessionFrame:
    f = item.frame
    return SessionFrame(RGBDFrame(f.color, f.depth, f.intrinsics, stamp), item.skeleton, item.truth)


def idle(context) -> py_trees.behaviour.Behaviour:  # a tree that only ticks: the driver is what is tested
    return py_trees.behaviours.Success(name="idle")


@pytest.mark.parametrize("at", [0, 5])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "minus_inf"])
def test_a_frame_stamped_nan_or_inf_is_skipped_naming_it(caplog, bad, at):
    items = frames()
    items[at] = stamped(items[at], bad)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.replay"):
        result = replay(items, idle)
    assert result.frames == len(items) - 1 and result.skipped == {SKIP_STAMP: 1}
    ts = [r.t for r in result.timeline.records]
    assert all(math.isfinite(t) for t in ts) and ts[0] == 0.0 and ts == sorted(ts)
    assert f"skipping the frame at index {at} of the source: stamped {bad!r}, not a finite number" in caplog.text


def failing(items: list[SessionFrame], after: int) -> Iterator[SessionFrame]:
    yield from items[:after]
    raise BagError("x.mcap: topic /camera/color/image_raw at 1.2 s: boom")


def test_a_source_failing_mid_run_ends_it_with_the_partial_result():
    items = frames()
    with pytest.raises(ReplayAborted, match="failed after 5 frame") as caught:
        replay(failing(items, 5), idle)
    assert caught.value.result.frames == 5 and isinstance(caught.value.error, BagError)
    assert caught.value.__cause__ is caught.value.error
    with pytest.raises(BagError, match="boom"):  # nothing replayed: the source's own error
        replay(failing(items, 0), idle)


def test_replay_writes_the_partial_report_when_the_bag_fails_mid_run(tmp_path, capsys, monkeypatch):
    bag = tmp_path / "bag"
    write_session(bag, frames())
    whole = BagReader.frames

    def frames_then_fail(self: BagReader) -> Iterator[SessionFrame]:
        it = whole(self)
        for _ in range(5):
            yield next(it)
        raise BagError(f"{bag}: topic /camera/color/image_raw at 1.2 s: boom")

    monkeypatch.setattr(BagReader, "frames", frames_then_fail)
    report = tmp_path / "report"
    assert main(["replay", str(bag), "--quiet", "--report", str(report)]) == 2
    out, err = capsys.readouterr()
    assert (report / "timeline.json").is_file()
    assert "Partial report: the 5 frame(s) replayed before the read error." in out
    assert "boom (the replay stopped there, after frame 5" in err and "Traceback" not in err


def test_replay_of_a_damaged_bag_writes_the_report_and_exits_2(tmp_path, capsys):
    write_session(tmp_path / "bags" / "mcap", damage_frames(), compression="zstd")
    bag, _ = damaged_mcap(tmp_path / "bags", tmp_path)  # its chunk 2/3 in unreadable: read past, told
    report = tmp_path / "report"
    assert main(["replay", str(bag), "--quiet", "--report", str(report)]) == 2
    out, err = capsys.readouterr()
    assert (report / "timeline.json").is_file()
    assert f"Skipped while reading {bag}:" in out and SKIP_DAMAGED in out
    assert f"ocular: {bag} is damaged: 1 unreadable part(s)" in err and "Traceback" not in err


def broken(context) -> py_trees.behaviour.Behaviour:
    """A tree of one ocular behaviour with a bug: a KeyError on every other tick."""
    from ocular_skill.behaviours.base import OcularBehaviour

    class Buggy(OcularBehaviour):
        def step(self):
            self.ticks = getattr(self, "ticks", 0) + 1
            if self.ticks % 2:
                raise KeyError("no such thing")
            return self.succeed()

    return Buggy(name="buggy", context=context)


def test_the_result_counts_the_behaviours_unexpected_exceptions_in_production_mode():
    from ocular_skill.behaviours.base import strict_mode

    with strict_mode(False):
        result = replay(frames(10), broken)
    assert result.exceptions == {"buggy": 5}  # each failed its tick; the run went on
    assert replay(frames(4), idle).exceptions == {}
    with strict_mode(True), pytest.raises(KeyError, match="no such thing"):  # strict: the first one propagates
        replay(frames(4), broken)


def test_ocular_replay_prints_the_behaviours_unexpected_exceptions(capsys):
    from ocular_skill.cli.replay import finish
    from ocular_skill.evaluation.timeline import Timeline
    from ocular_skill.replay.driver import ReplayResult

    result = ReplayResult(timeline=Timeline(records=[], learned=[]), events=[], frames=3, wall_seconds=1.0,
                          exceptions={"Recognise": 2})
    finish(result, None)
    out = capsys.readouterr().out
    assert "Unexpected exceptions in behaviours (each failed its tick; the warnings above say what): Recognise 2." \
        in out
