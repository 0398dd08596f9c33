"""The built-in synthetic session: determinism, frame format, geometry, truth and the script's content."""

from __future__ import annotations

import inspect
import itertools
import re

import cv2
import numpy as np
import pytest

from ocular_skill.session import SessionFrame, Truth
from ocular_skill.sim.objects import OBJECT_CATALOGUE, UNKNOWN_OBJECT
from ocular_skill.sim.render import Canvas
from ocular_skill.sim.session import KINECT, generate_session
from ocular_skill.sim.shapes import (
    LABEL_BACKGROUND,
    LABEL_OBJECT,
    LABEL_PERSON,
    Box,
    Capsule,
    Ellipsoid,
    Sphere,
)
from ocular_skill.types import JOINTS, CameraIntrinsics


@pytest.fixture(scope="module")
def session():
    return generate_session()


def _hand_pixel(k: CameraIntrinsics, xyz: np.ndarray) -> tuple[int, int]:
    u, v = np.round(k.project(np.asarray(xyz)[None])[0]).astype(int)
    return int(u), int(v)


def _mid_frames(script, gesture: str, obj_filter=lambda o: o is not None, per_interval: int = 2) -> list[int]:
    """Frames well inside each interval of ``gesture`` (away from its ends)."""
    out = []
    for iv in script.intervals:
        if iv.gesture == gesture and obj_filter(iv.object):
            for t in np.linspace(iv.start + 0.3, iv.end - 0.3, per_interval):
                i = int(t * script.fps)
                if i not in script.glitch_frames:
                    out.append(i)
    return out


# --- determinism -------------------------------------------------------------------------------------------
def _assert_same_frame(a: SessionFrame, b: SessionFrame) -> None:
    np.testing.assert_array_equal(a.frame.color, b.frame.color)
    np.testing.assert_array_equal(a.frame.depth, b.frame.depth)
    assert a.frame.stamp == b.frame.stamp
    assert a.truth == b.truth
    assert (a.skeleton is None) == (b.skeleton is None)
    if a.skeleton is not None:
        for name in JOINTS:
            np.testing.assert_array_equal(a.skeleton.joints[name], b.skeleton.joints[name])
        assert a.skeleton.confidence == b.skeleton.confidence


def test_same_seed_gives_identical_frames_in_any_order(session):
    other = generate_session(seed=0)
    picks = [0, 45, 300, 1000, session.n_frames - 1]
    for i in reversed(picks):  # rendering order must not matter
        _assert_same_frame(session.frame(i), other.frame(i))
    assert session.intervals == other.intervals
    it = other.frames()
    assert inspect.isgenerator(it)
    for i in range(3):
        _assert_same_frame(next(it), session.frame(i))


def test_different_seed_differs(session):
    other = generate_session(seed=1)
    i = 600
    a, b = session.frame(i), other.frame(i)
    assert not np.array_equal(a.frame.depth, b.frame.depth)
    assert not np.array_equal(a.frame.color, b.frame.color)
    assert not np.array_equal(a.skeleton.joints["torso"], b.skeleton.joints["torso"])


# --- frame format ------------------------------------------------------------------------------------------
def test_frames_are_kinect_like_rgbd(session):
    k = session.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (525.0, 525.0, 319.5, 239.5, 640, 480)
    assert session.n_frames == int(session.duration * 30 + 1e-9)
    for i in (0, 700):
        f = session.frame(i)
        assert f.frame.color.shape == (480, 640, 3) and f.frame.color.dtype == np.uint8
        assert f.frame.depth.shape == (480, 640) and f.frame.depth.dtype == np.float32
        assert f.frame.intrinsics == KINECT
        assert f.frame.stamp == pytest.approx(i / 30.0)
        assert isinstance(f.truth, Truth)
    assert session.frame(0).skeleton is None  # the tracker has not locked on yet
    sk = session.frame(700).skeleton
    assert set(sk.joints) == set(JOINTS)
    assert set(sk.confidence) == set(JOINTS)
    assert all(0.0 <= c <= 1.0 for c in sk.confidence.values())
    assert sk.confidence[session.holding_hand] == 1.0 and sk.confidence["torso"] == 1.0
    assert sk.stamp == pytest.approx(700 / 30.0)


def test_depth_is_quantised_noisy_and_holed(session):
    r = session.render(700)
    d, labels = r.frame.frame.depth, r.labels
    valid = d > 0
    mm = d[valid] * 1000.0
    np.testing.assert_allclose(mm, np.round(mm), atol=0.05)  # 1 mm steps
    holes = ~valid
    assert 0.001 < holes.mean() < 0.06
    # holes gather along silhouettes: near a label boundary they are far more frequent than elsewhere
    edge = cv2.dilate((cv2.Canny(labels * 100, 50, 100) > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert holes[edge].mean() > 10 * holes[~edge].mean()
    bg = d[(labels == LABEL_BACKGROUND) & valid]
    assert bg.min() > 2.4 and bg.max() < 4.2
    # noise grows with z: second differences along rows on the far wall vs the person's torso
    second = np.abs(d[:, 2:] - 2 * d[:, 1:-1] + d[:, :-2])
    ok = valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]
    far = ok & (np.abs(d[:, 1:-1] - 4.0) < 0.1) & (labels[:, 1:-1] == LABEL_BACKGROUND)
    u, v = _hand_pixel(session.intrinsics, session.true_joints(700)["torso"])
    near = np.zeros_like(ok)
    near[v - 60 : v + 60, u - 1 - 25 : u - 1 + 25] = True
    near &= ok & (labels[:, 1:-1] == LABEL_PERSON)
    assert far.sum() > 1000 and near.sum() > 1000
    assert np.median(second[far]) > 3 * np.median(second[near]) + 1e-4


# --- geometry ------------------------------------------------------------------------------------------------
def test_skeleton_hand_lies_on_the_rendered_object(session):
    k = session.intrinsics
    frames = _mid_frames(session, "learn") + _mid_frames(session, "recognise")
    assert len(frames) >= 12
    for i in frames:
        r = session.render(i)
        hand = r.frame.skeleton.joints[session.holding_hand]
        u, v = _hand_pixel(k, hand)
        win = (slice(v - 2, v + 3), slice(u - 2, u + 3))
        assert np.mean(r.labels[win] == LABEL_OBJECT) > 0.9, f"frame {i}: hand pixel not on the object"
        d = r.frame.frame.depth[win]
        assert (d > 0).any()
        assert abs(float(np.median(d[d > 0])) - hand[2]) < 0.07, f"frame {i}: depth at hand far from hand z"


def test_zbuffer_nearest_surface_wins_whatever_the_order():
    k = CameraIntrinsics(100.0, 100.0, 31.5, 31.5, 64, 64)
    sphere = Sphere((0.0, 0.0, 1.0), 0.1, (250, 0, 0), label=LABEL_OBJECT)
    box = Box((0.0, 0.0, 2.0), (0.6, 0.6, 0.05), ((0, 250, 0),), label=LABEL_PERSON)
    outs = []
    for prims in ([sphere, box], [box, sphere]):
        c = Canvas(k)
        c.draw(prims)
        outs.append(c)
    np.testing.assert_array_equal(outs[0].color, outs[1].color)
    np.testing.assert_array_equal(outs[0].depth, outs[1].depth)
    np.testing.assert_array_equal(outs[0].labels, outs[1].labels)
    c = outs[0]
    # centre ray (pixel ~31.5 -> nearest pixel 31/32): sphere front at z = 0.9
    assert c.depth[32, 32] == pytest.approx(0.9, abs=2e-3) and c.labels[32, 32] == LABEL_OBJECT
    assert c.color[32, 32, 0] > 100 and c.color[32, 32, 1] == 0
    # beside the sphere (r = 0.1 at 1 m is 10 px) the box front at 1.95 shows, beyond the box nothing
    assert c.depth[32, 50] == pytest.approx(1.95, abs=1e-3) and c.labels[32, 50] == LABEL_PERSON
    assert c.color[32, 50, 1] > 100
    assert np.isinf(c.depth[0, 0]) and c.labels[0, 0] == LABEL_BACKGROUND


def test_capsule_and_ellipsoid_depths_are_analytic():
    k = CameraIntrinsics(200.0, 200.0, 50.0, 50.0, 101, 101)  # pixel 50 is the optical axis
    c = Canvas(k)
    c.draw([Capsule((-0.1, 0.0, 1.0), (0.1, 0.0, 1.0), 0.05, (200, 200, 200))])
    assert c.depth[50, 50] == pytest.approx(0.95, abs=1e-4)  # side of the horizontal capsule
    assert np.isinf(c.depth[50 + 20, 50])  # 0.1 m below the axis at z 1: outside radius 0.05
    # beyond the segment's end the ray meets the end sphere at (0.1, 0, 1): solve |t d - c| = r
    d = np.array([24 / 200.0, 0.0, 1.0])  # pixel 74: slope 0.12
    centre = np.array([0.1, 0.0, 1.0])
    b, a, cc = d @ centre, d @ d, centre @ centre - 0.05**2
    assert c.depth[50, 74] == pytest.approx((b - np.sqrt(b * b - a * cc)) / a, abs=1e-4)
    c = Canvas(k)
    c.draw([Ellipsoid((0.0, 0.0, 2.0), (0.2, 0.3, 0.1), (200, 200, 200))])
    assert c.depth[50, 50] == pytest.approx(1.9, abs=1e-4)


def test_object_in_front_of_torso_wins_and_background_is_behind(session):
    k = session.intrinsics
    for i in _mid_frames(session, "recognise"):
        r = session.render(i)
        j = session.true_joints(i)
        u, v = _hand_pixel(k, j[session.holding_hand])
        # the torso is right behind the hand pixel (the ray would hit it) but loses the z-test
        torso = Ellipsoid(j["torso"] + np.array([0.0, -0.04, 0.02]), (0.16, 0.27, 0.10), (0, 0, 0))
        dx = np.array([[(u - k.cx) / k.fx]], np.float32)
        dy = np.array([[(v - k.cy) / k.fy]], np.float32)
        with np.errstate(invalid="ignore"):
            z_torso = float(torso.hit(dx, dy, dx * dx + dy * dy + 1)[0, 0])
        assert np.isfinite(z_torso)
        assert r.labels[v, u] == LABEL_OBJECT
        assert r.frame.frame.depth[v, u] < z_torso - 0.1
    r = session.render(700)
    person = (r.labels == LABEL_PERSON) & (r.frame.frame.depth > 0)
    bg = (r.labels == LABEL_BACKGROUND) & (r.frame.frame.depth > 0)
    assert np.percentile(r.frame.frame.depth[person], 99) < 1.8
    assert r.frame.frame.depth[bg].min() > 2.4


# --- the script --------------------------------------------------------------------------------------------
def _distances(script, gesture: str, obj_filter=lambda o: True) -> tuple[list[float], list[float]]:
    """Hand-torso distances of the tracked skeleton over all frames of ``gesture`` intervals: (non-glitch, glitch)."""
    clean, glitch = [], []
    for iv in script.intervals:
        if iv.gesture != gesture or not obj_filter(iv.object):
            continue
        for i in range(int(np.ceil(iv.start * script.fps)), int(np.ceil(iv.end * script.fps))):
            sk = script.skeleton(i)
            d = float(np.linalg.norm(sk.joints[script.holding_hand] - sk.joints["torso"]))
            (glitch if i in script.glitch_frames else clean).append(d)
    return clean, glitch


def test_learn_stretches_the_arm_and_recognise_keeps_it_near(session):
    learn, learn_glitched = _distances(session, "learn")
    recog, _ = _distances(session, "recognise")
    assert len(learn) + len(learn_glitched) >= 3 * 7 * 30 - 3 and len(recog) > 20 * 30
    assert min(learn) > 0.5 and np.median(learn) == pytest.approx(0.6, abs=0.03)
    assert max(recog) < 0.4 and 0.22 < np.median(recog) < 0.32


def test_hand_glitches_are_single_frames(session):
    g = session.glitch_frames
    assert len(g) >= 8
    for i in g:
        true = session.true_joints(i)[session.holding_hand]
        assert np.linalg.norm(session.skeleton(i).joints[session.holding_hand] - true) > 0.1
        for n in (i - 1, i + 1):
            near = session.skeleton(n).joints[session.holding_hand] - session.true_joints(n)[session.holding_hand]
            assert np.linalg.norm(near) < 0.02
    # jitter is a few mm
    errs = [
        np.linalg.norm(session.skeleton(i).joints["torso"] - session.true_joints(i)["torso"]) for i in range(40, 400)
    ]
    assert 0.002 < np.median(errs) < 0.01


def test_truth_covers_every_frame_and_names_every_object(session):
    ivs = session.intervals
    assert ivs[0].start == 0.0 and ivs[-1].end == pytest.approx(session.duration)
    for a, b in itertools.pairwise(ivs):
        assert a.end == pytest.approx(b.start) and a.end > a.start
    seen = set()
    for i in range(session.n_frames):
        t = session.truth(i)
        assert isinstance(t, Truth) and t.gesture in ("learn", "recognise", "none")
        seen.add(t.object)
        iv = next(iv for iv in ivs if iv.start <= i / session.fps < iv.end)
        assert (t.object, t.gesture) == (iv.object, iv.gesture)
    assert seen == {*session.object_names, UNKNOWN_OBJECT, None}
    assert session.truth(0) == Truth(None, "none")


@pytest.mark.parametrize(("objects", "views"), [(3, 5), (1, 1), (5, 10)])
def test_one_learn_interval_per_object_long_enough_for_the_views(objects, views):
    s = generate_session(objects=objects, views=views)
    learn = [iv for iv in s.intervals if iv.gesture == "learn"]
    assert len(learn) == objects
    assert [iv.object for iv in learn] == list(s.object_names) == list(OBJECT_CATALOGUE[:objects])
    for iv in learn:
        assert iv.end - iv.start >= views * 1.0 + 2.0 - 1e-9
    assert s.learned_by(0.0) == ()
    assert s.learned_by(learn[0].end) == (learn[0].object,)
    assert s.learned_by(s.duration) == s.object_names


def test_recognition_phase_shows_every_object_again_differently(session):
    last_learn = max(iv.end for iv in session.intervals if iv.gesture == "learn")
    # the recognition phase starts when the last learned object is put down
    phase = next(iv.start for iv in session.intervals if iv.start >= last_learn and iv.object is None)
    later = [iv for iv in session.intervals if iv.gesture == "recognise" and iv.start >= phase]
    shown = [iv.object for iv in later if iv.object in session.object_names]
    assert sorted(shown) == sorted(session.object_names)
    assert shown != list(session.object_names)  # a different order
    for iv in later:
        assert iv.end - iv.start >= 3.0
    # each object's later showing starts from a different rotation than its learning showing did
    for name in session.object_names:
        first = next(iv for iv in session.intervals if iv.object == name)
        again = next(iv for iv in later if iv.object == name)
        yaw0 = session.object_pose(int(np.ceil(first.start * 30)))[1]
        yaw1 = session.object_pose(int(np.ceil(again.start * 30)))[1]
        diff = abs((yaw1 - yaw0 + np.pi) % (2 * np.pi) - np.pi)
        assert diff > np.radians(30)


def test_empty_hand_and_unknown_object_stretches(session):
    last_learn = max(iv.end for iv in session.intervals if iv.gesture == "learn")
    empty = [iv for iv in session.intervals if iv.gesture == "recognise" and iv.object is None]
    unknown = [iv for iv in session.intervals if iv.gesture == "recognise" and iv.object == UNKNOWN_OBJECT]
    assert len(empty) == 1 and len(unknown) == 1
    for iv in (empty[0], unknown[0]):
        assert iv.start >= last_learn and iv.end - iv.start >= 3.0
    assert UNKNOWN_OBJECT not in session.object_names and UNKNOWN_OBJECT not in OBJECT_CATALOGUE

    def mid(iv) -> int:
        return int((iv.start + iv.end) / 2 * session.fps)

    r = session.render(mid(empty[0]))
    assert not (r.labels == LABEL_OBJECT).any()
    assert session.object_pose(mid(empty[0])) is None
    r = session.render(mid(unknown[0]))
    assert (r.labels == LABEL_OBJECT).sum() > 500
    recog, _ = _distances(session, "recognise", lambda o: o is None)
    assert max(recog) < 0.4  # the empty hand is near the body too


def test_the_object_visibly_turns_while_learning():
    s = generate_session(objects=len(OBJECT_CATALOGUE))
    k = s.intrinsics

    def crop(i: int) -> np.ndarray:
        u, v = _hand_pixel(k, s.true_joints(i)[s.holding_hand])
        c = s.frame(i).frame.color[v - 20 : v + 20, u - 20 : u + 20].astype(np.float32)
        return cv2.resize(c, (6, 6), interpolation=cv2.INTER_AREA)  # coarse: insensitive to 1 px shifts

    for iv in s.intervals:
        if iv.gesture != "learn":
            continue
        for offset in (1.0, 4.0):
            i = int((iv.start + offset) * s.fps)
            a, b, c = crop(i), crop(i + 1), crop(i + int(s.fps))
            one_frame, one_second = np.abs(a - b).mean(), np.abs(a - c).mean()
            assert one_second > 8.0 and one_second > 1.5 * one_frame, (iv.object, offset, one_frame, one_second)


def test_left_hand_option():
    s = generate_session(objects=1, hand="left")
    assert s.holding_hand == "left_hand"
    i = _mid_frames(s, "learn")[0]
    r = s.render(i)
    j = r.frame.skeleton.joints
    assert np.linalg.norm(j["left_hand"] - j["torso"]) > 0.5
    assert np.linalg.norm(j["right_hand"] - j["torso"]) < 0.45
    u, v = _hand_pixel(s.intrinsics, j["left_hand"])
    assert r.labels[v, u] == LABEL_OBJECT
    assert u > s.intrinsics.cx - 40  # the person's left is the camera's right


def test_object_names_are_readable_and_distinct():
    assert len(OBJECT_CATALOGUE) >= 8 and len(set(OBJECT_CATALOGUE)) == len(OBJECT_CATALOGUE)
    for name in (*OBJECT_CATALOGUE, UNKNOWN_OBJECT):
        assert re.fullmatch(r"[a-z]+(_[a-z]+)+", name), name
    assert OBJECT_CATALOGUE[:3] == ("red_box", "striped_can", "blue_ball")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"objects": 0}, "objects must be 1..8"),
        ({"objects": 9}, "objects must be 1..8"),
        ({"views": 0}, "views must be >= 1"),
        ({"fps": 0.0}, "fps must be > 0"),
        ({"view_interval": -1.0}, "view_interval must be > 0"),
        ({"hand": "middle"}, "hand must be 'right' or 'left'"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        generate_session(**kwargs)


def test_frame_index_out_of_range(session):
    with pytest.raises(IndexError, match="outside"):
        session.frame(session.n_frames)
