"""Recognise with a camera slower than the tick rate: the tree ticks on a fixed timer (the ROS node's), so a 15 fps
camera at a 30 Hz tick shows every frame twice. With ORB interleaved with 3D (``shape.interleave``, the default)
the ORB features computed on a frame's first tick are handed over on its second, whose colour was ranked already:
they must still be ranked, once, and never ORB features of a later frame (an earlier time base's)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from py_trees.common import Status

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.roi import Roi2D, Roi3D
from ocular_skill.config import OcularConfig
from ocular_skill.sources import LatestFrameSource
from tests.robust_scene import scene
from tests.test_behaviours import NS, RECOGNISE, Board, hand_of, needs_perception, person, tick

TICK_HZ = 30


@pytest.fixture
def bb() -> Board:
    return Board()


def context(ocular_clock, ocular_store, *, interleave: bool = True) -> OcularContext:
    cfg = OcularConfig()
    cfg = dataclasses.replace(cfg, vote=dataclasses.replace(cfg.vote, calibration_background=False),
                              shape=dataclasses.replace(cfg.shape, interleave=interleave))
    return OcularContext(config=cfg, clock=ocular_clock, store=ocular_store, source=LatestFrameSource(),
                         namespace=NS)


def slow_camera_ticks(ctx: OcularContext, bb: Board, n: int, ticks_per_frame: int) -> list[dict]:
    """``n`` recognising ticks at 30 Hz of Roi3D -> Roi2D -> Descriptors2D -> Descriptors3D -> Recognise, the camera
    showing each frame for ``ticks_per_frame`` ticks: per tick the frame's stamp and the stamps of the predictions
    written on it (None: none)."""
    from ocular_skill.behaviours.descriptors import Descriptors2D, Descriptors3D
    from ocular_skill.behaviours.recognition import Recognise

    nodes = [Roi3D(context=ctx), Roi2D(context=ctx), Descriptors2D(context=ctx),
             Descriptors3D(context=ctx, match_next_tick=True), Recognise(context=ctx)]
    for node in nodes:
        node.setup()
    hand = hand_of(person(0.3))
    log, frame, before = [], None, {}
    for i in range(n):
        t = 1.0 + i / TICK_HZ
        ctx.clock.set(t)  # a ManualClock
        if i % ticks_per_frame == 0:  # a new camera frame, stamped when it was taken
            frame = scene(hand.hand, t)
        bb.put(frame=frame, hand=hand, gesture=RECOGNISE)
        assert all(tick(node) == Status.SUCCESS for node in nodes), [n.feedback_message for n in nodes]
        entry = {"frame": frame.stamp}
        for cue in ("orb", "colour", "shape"):
            p = bb.value(f"prediction_{cue}")
            entry[cue] = None if p is None or p is before.get(cue) else p.stamp  # written on this tick
            before[cue] = p
        log.append(entry)
    return log


def written(log: list[dict], cue: str) -> list[float]:
    return [e[cue] for e in log if e[cue] is not None]


@needs_perception
@pytest.mark.parametrize("ticks_per_frame", [2, 3])  # a 15 and a 10 fps camera at a 30 Hz tick
def test_interleaved_orb_of_a_frame_shown_again_is_ranked_once(ocular_clock, ocular_store, bb, ticks_per_frame):
    ctx = context(ocular_clock, ocular_store)
    assert OcularConfig().shape.interleave  # the default
    log = slow_camera_ticks(ctx, bb, 24, ticks_per_frame)
    frames = sorted({e["frame"] for e in log})
    assert len(frames) == 24 // ticks_per_frame
    # one ORB prediction per distinct frame, stamped with it (before the fix: none at 15 fps, the hand-over
    # always fell on the frame's repeat, whose colour was ranked already, and was dropped)
    assert written(log, "orb") == frames
    assert written(log, "colour") == frames and written(log, "shape") == frames
    for e in log:  # never of a later frame than the one the tick shows
        assert e["orb"] is None or e["orb"] <= e["frame"]
    if ticks_per_frame == 2:  # extracted on a frame's first tick, ranked on its second (its repeat)
        assert [e["orb"] for e in log[1::2]] == frames and all(e["orb"] is None for e in log[::2])


@needs_perception
def test_interleaved_orb_at_the_camera_rate_is_unchanged(ocular_clock, ocular_store, bb):
    """A 30 fps camera at a 30 Hz tick: ORB extracted on every other frame (the 3D slots) and ranked on the next
    tick with that frame's stamp, colour of every frame on its own tick, as before."""
    log = slow_camera_ticks(context(ocular_clock, ocular_store), bb, 12, 1)
    assert [e["colour"] for e in log] == [e["frame"] for e in log]
    assert [e["orb"] for e in log[::2]] == [None] * 6
    assert [e["orb"] for e in log[1::2]] == [e["frame"] for e in log[::2]]
    assert [e["shape"] for e in log[1::2]] == [e["frame"] for e in log[::2]]


@needs_perception
def test_without_interleaving_a_frame_shown_again_is_ranked_once(ocular_clock, ocular_store, bb):
    log = slow_camera_ticks(context(ocular_clock, ocular_store, interleave=False), bb, 12, 2)
    # ORB and colour on the frame's first tick, nothing again on its repeat
    assert [e["orb"] for e in log[::2]] == [e["frame"] for e in log[::2]] == [e["colour"] for e in log[::2]]
    assert all(e["orb"] is None and e["colour"] is None for e in log[1::2])


@needs_perception
def test_recognise_ranks_orb_once_per_frame_and_never_of_a_later_frame(ocular_clock, ocular_store, bb):
    from ocular_skill.behaviours.recognition import Recognise
    from ocular_skill.perception.features2d import OrbFeatures
    from ocular_skill.perception.pipeline import Features2D

    node = Recognise(context=context(ocular_clock, ocular_store))
    node.setup()
    rng = np.random.default_rng(0)
    orb = OrbFeatures(rng.random((40, 2), dtype=np.float32), rng.integers(0, 256, (40, 32), dtype=np.uint8))
    colour = np.full(128, 1 / 128, np.float32)
    hand = hand_of(person(0.3)).hand
    seen = []
    # (tick time, the frame's stamp, the ORB features' frame): ORB of a later frame than this one (held over a
    # clock going back in a tree without FrameIntake) is not used; the frame's own, handed over on its repeat, is,
    # once; the next frame's colour and its own ORB as usual
    for t, stamp, orb_frame in ((3.0, 3.0, 3.6), (3.1, 3.0, 3.0), (3.2, 3.0, 3.0), (3.3, 3.3, 3.3)):
        ocular_clock.set(t)
        f2d = Features2D(orb, colour, stamp, None if orb_frame == stamp else orb_frame)
        bb.put(gesture=RECOGNISE, frame=scene(hand, stamp), features_2d=f2d, features_3d=None)
        assert tick(node) == Status.SUCCESS
        p_orb = bb.value("prediction_orb")
        seen.append((None if p_orb is None else p_orb.stamp, "orb " in node.feedback_message,
                     "colour " in node.feedback_message))
    assert seen == [(None, False, True), (3.0, True, False), (3.0, False, False), (3.3, True, True)]
