"""Gesture core: hysteresis, debounce, hand hold, gaps, distance scaling, and the rule on real UTKinect tracks."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from ocular_skill.config import GestureConfig
from ocular_skill.evaluation.datasets.utkinect import frame_index, read_action_labels, read_utkinect, sequence_name
from ocular_skill.perception.gesture import GestureClassifier, GestureState
from ocular_skill.types import Skeleton

TORSO_Z = 1.5  # == reference_distance: scale 1, thresholds exactly learn_enter 0.5 / learn_leave 0.4


def person(right: float = 0.3, left: float = 0.25, *, z: float = TORSO_Z, right_up: bool = True, conf=None) -> Skeleton:
    """A person facing the camera; each hand ``right`` / ``left`` m in front of the torso (towards the camera).

    The raised hand is 0.1 m higher (smaller y) than the other; arms are straight along the shoulder->hand line.
    """
    torso = np.array([0.0, 0.0, z])
    joints = {"torso": torso, "head": torso + np.array([0.0, -0.5, 0.0])}
    for side, reach, sx in (("right", right, -1.0), ("left", left, 1.0)):
        hand = torso + np.array([0.0, -0.1 if (side == "right") == right_up else 0.0, -reach])
        shoulder = torso + np.array([sx * 0.18, -0.3, 0.0])
        joints[f"{side}_hand"] = hand
        joints[f"{side}_shoulder"] = shoulder
        joints[f"{side}_elbow"] = (shoulder + hand) / 2  # straight arm
    return Skeleton(joints=joints, confidence=dict(conf or {}))


def run(clf: GestureClassifier, frames) -> list[GestureState]:
    return [clf.update(f) for f in frames]


def classifier(**kw) -> GestureClassifier:
    return GestureClassifier(GestureConfig(**{"debounce_frames": 3, **kw}))


def test_enters_recognise_then_learn_after_debounce():
    clf = classifier()
    states = run(clf, [person(0.3)] * 3)
    assert [s.mode for s in states] == ["none", "none", "recognise"]  # nothing held until 3 consistent frames
    assert "recognise pending 1/3" in states[0].reason and states[2].changed
    assert states[2].side == "right" and states[2].distance == pytest.approx(np.hypot(0.3, 0.1))
    states = run(clf, [person(0.7)] * 3)
    assert [s.mode for s in states] == ["recognise", "recognise", "learn"]
    assert [s.changed for s in states] == [False, False, True]
    assert states[2].threshold == pytest.approx(0.5)


def test_hysteresis_oscillation_does_not_toggle():
    clf = classifier(debounce_frames=1)  # hysteresis alone, no debounce to hide behind
    run(clf, [person(0.7)])
    assert clf.update(person(0.7)).mode == "learn"
    # 0.45 / 0.55: around the enter threshold but above leave (0.4 m): stays LEARN, never switches.
    states = run(clf, [person(d) for d in [0.45, 0.55] * 20])
    assert all(s.mode == "learn" and not s.changed for s in states)
    # Between the two thresholds for a long time: still LEARN (with the default debounce too).
    clf = classifier()
    run(clf, [person(0.7)] * 3)
    states = run(clf, [person(0.45)] * 30)
    assert all(s.mode == "learn" and not s.changed for s in states)
    # Without hysteresis (leave == enter) and without debounce the same sequence toggles every frame.
    bare = classifier(learn_leave=0.5, debounce_frames=1)
    run(bare, [person(0.7)])
    states = run(bare, [person(d) for d in [0.45, 0.55] * 20])
    assert sum(s.changed for s in states) == 40
    # From RECOGNISE the same oscillation crosses the enter threshold every other frame, never 3 frames running.
    rec = classifier()
    run(rec, [person(0.3)] * 3)
    states = run(rec, [person(d) for d in [0.45, 0.55] * 20])
    assert all(s.mode == "recognise" for s in states)
    # Leaving needs the distance below learn_leave for debounce_frames frames.
    states = run(clf, [person(0.35)] * 3)
    assert [s.mode for s in states] == ["learn", "learn", "recognise"] and states[2].changed


@pytest.mark.parametrize("k", [2, 3, 5])
def test_debounce_spikes_shorter_than_k_never_switch(k):
    clf = classifier(debounce_frames=k)
    run(clf, [person(0.3)] * k)
    for _ in range(10):
        states = run(clf, [person(0.8)] * (k - 1) + [person(0.3)] * 2)
        assert all(s.mode == "recognise" and not s.changed for s in states)
    states = run(clf, [person(0.8)] * k)
    assert [s.changed for s in states] == [False] * (k - 1) + [True] and states[-1].mode == "learn"


def test_hand_is_held_while_in_a_gesture():
    clf = classifier()
    states = run(clf, [person(0.7, 0.3)] * 3)  # right raised and stretched
    assert states[-1].mode == "learn" and states[-1].side == "right"
    # The left hand goes higher and further; the right stays stretched: the gesture keeps the right hand.
    states = run(clf, [person(0.6, 0.9, right_up=False)] * 10)
    assert all(s.mode == "learn" and s.side == "right" and s.distance == pytest.approx(0.6) for s in states)
    # The held hand drops out for one frame: that frame is "none", the gesture and hand survive it.
    gap = clf.update(person(0.7, 0.9, right_up=False, conf={"right_hand": 0.0}))
    assert (gap.mode, gap.held, gap.side, gap.changed) == ("none", "learn", "right", False)
    assert "held right hand missing" in gap.reason
    after = clf.update(person(0.7, 0.3))
    assert (after.mode, after.side, after.changed) == ("learn", "right", False)
    # Gone for hand_loss_timeout (1 s of skeleton stamps): the gesture is dropped, and the hand choice with it.
    lost = person(0.7, 0.9, right_up=False, conf={"right_hand": 0.0})
    states = run(clf, [dataclasses.replace(lost, stamp=t) for t in (0.0, 0.5, 0.99, 1.0)])
    assert [s.held for s in states] == ["learn", "learn", "learn", "none"] and states[-1].changed
    assert "hand_loss_timeout" in states[-1].reason
    states = run(clf, [person(0.3, 0.9, right_up=False)] * 3)  # re-entered: now the (higher) left hand
    assert states[-1].mode == "learn" and states[-1].side == "left"


def test_recognise_to_learn_with_the_other_hand():
    clf = classifier()
    run(clf, [person(0.3, 0.2)] * 3)  # RECOGNISE, right hand (raised)
    states = run(clf, [person(0.3, 0.8, right_up=False)] * 3)  # left arm stretched and now the higher one
    assert states[-1].mode == "learn" and states[-1].side == "left" and states[-1].changed


def test_gaps_neither_count_nor_reset_a_pending_switch():
    clf = classifier()
    run(clf, [person(0.3)] * 3)
    states = run(clf, [person(0.8), person(0.8), None, person(0.8)])
    assert [s.mode for s in states] == ["recognise", "recognise", "none", "learn"]
    assert states[2].reason.startswith("no skeleton") and states[2].held == "recognise"
    # A real frame of the old gesture does reset it.
    clf2 = classifier()
    run(clf2, [person(0.3)] * 3)
    states = run(clf2, [person(0.8), person(0.8), person(0.3), person(0.8), person(0.8)])
    assert all(s.mode == "recognise" for s in states)


def test_no_data_reasons():
    clf = classifier()
    s = clf.update(None)
    assert (s.mode, s.held, s.side, s.distance, s.threshold) == ("none", "none", None, None, None)
    s = clf.update(person(conf={"torso": 0.2}))
    assert s.mode == "none" and "torso missing or below confidence 0.5" in s.reason
    s = clf.update(person(conf={"torso": 1.0, "right_hand": 0.1, "left_hand": 0.4}))
    assert s.mode == "none" and "no hand" in s.reason and s.threshold == pytest.approx(0.5)


def test_threshold_scales_with_user_distance():
    assert classifier().update(person(0.55, z=1.5)).threshold == pytest.approx(0.5)
    far = classifier(debounce_frames=1).update(person(0.55, z=3.0))  # 3.0 / 1.5 = 2, clamped to 1.2
    assert far.threshold == pytest.approx(0.6) and far.mode == "recognise"
    near = classifier(debounce_frames=1).update(person(0.45, z=1.0))  # 1.0 / 1.5 = 0.67, clamped to 0.8
    assert near.threshold == pytest.approx(0.4) and near.mode == "learn"
    mid = classifier(debounce_frames=1).update(person(0.3, z=1.65))
    assert mid.threshold == pytest.approx(0.55)
    flat = classifier(debounce_frames=1, reference_distance=0.0).update(person(0.3, z=3.0))
    assert flat.threshold == pytest.approx(0.5)


def test_straight_arm_rule():
    clf = classifier(rule="distance_and_straight", debounce_frames=1)
    assert clf.update(person(0.7)).mode == "learn"  # straight
    bent = person(0.3)
    bent.joints["right_hand"] = bent.joints["torso"] + (-0.6, -0.1, 0.0)  # 0.61 m out to the side...
    bent.joints["right_elbow"] = bent.joints["right_shoulder"] + (0.0, 0.3, -0.3)  # ...via an elbow bent 90°
    clf = classifier(rule="distance_and_straight", debounce_frames=1)
    s = clf.update(bent)
    assert s.mode == "recognise" and s.distance > 0.6
    assert classifier(debounce_frames=1).update(bent).mode == "learn"  # the distance-only rule would learn
    no_elbow = person(0.7, conf={"right_elbow": 0.0})
    s = classifier(rule="distance_and_straight", debounce_frames=1).update(no_elbow)
    assert s.mode == "none" and "straightness unknown" in s.reason


def test_config_validation():
    with pytest.raises(ValueError, match="learn_leave <= learn_enter"):
        GestureConfig(learn_leave=0.6)
    with pytest.raises(ValueError, match="debounce_frames must be >= 1"):
        GestureConfig(debounce_frames=0)
    with pytest.raises(ValueError, match="min_scale <= max_scale"):
        GestureConfig(min_scale=1.3)


# -- real skeletons: UTKinect-Action3D --------------------------------------------------------------------------

# Debounce for UTKinect: its skeleton rows come every 2-6 RGB frames (median 4, ~7.5 Hz), so 2 rows span
# >= 0.13-0.4 s, the closest match to the default 5 frames at the Kinect's 30 Hz (0.17 s).
UTK_DEBOUNCE = 2


@functools.lru_cache(maxsize=1)
def _load(root: Path) -> tuple[dict[str, list[Skeleton]], dict[str, dict[str, tuple[int, int]]]]:
    labels = read_action_labels(root / "actionLabel.txt")
    tracks = {sequence_name(f): read_utkinect(f) for f in sorted(root.glob("joints_s*_e*.txt"))}
    return tracks, labels


@functools.lru_cache(maxsize=8)
def _states(root: Path, debounce: int) -> dict[str, list[GestureState]]:
    tracks, _ = _load(root)
    cfg = GestureConfig(debounce_frames=debounce)
    return {name: run(GestureClassifier(cfg), track) for name, track in tracks.items()}


class Utk:
    """The real tracks, their labels, and (cached) classifier outputs per debounce setting."""

    def __init__(self, root: Path):
        self.root = root
        self.tracks, self.labels = _load(root)

    def states(self, debounce: int) -> dict[str, list[GestureState]]:
        return _states(self.root, debounce)


@pytest.fixture
def utk(shared_data) -> Utk:
    return Utk(shared_data.path("utkinect"))


def within(sk: Skeleton, interval: tuple[int, int]) -> bool:
    return interval[0] <= frame_index(sk) <= interval[1]


def entries(states: list[GestureState]) -> list[int]:
    """Frame positions where LEARN was entered."""
    return [i for i, s in enumerate(states) if s.changed and s.held == "learn"]


@pytest.mark.shared_data
def test_push_intervals_enter_learn(utk):
    learned = []
    for name, states in utk.states(UTK_DEBOUNCE).items():
        push = utk.labels[name]["push"]
        pairs = zip(utk.tracks[name], states, strict=True)
        learned.append(any(s.held == "learn" for sk, s in pairs if within(sk, push)))
    # Measured: 16 / 16. Floor 14 / 16: pushes last only 6-15 skeleton rows (1.2-2 s), and in two sequences the
    # hand reaches just 0.72-0.74 m from the torso against the 0.6 m threshold at the subjects' 1.8-2.7 m.
    assert len(learned) >= 10
    assert sum(learned) >= 0.85 * len(learned), f"LEARN in {sum(learned)} of {len(learned)} push intervals"


@pytest.mark.shared_data
def test_arms_down_actions_rarely_learn(utk):
    learn = total = 0
    for name, states in utk.states(UTK_DEBOUNCE).items():
        quiet = [utk.labels[name][a] for a in ("walk", "standUp", "carry") if a in utk.labels[name]]
        for sk, s in zip(utk.tracks[name], states, strict=True):
            if any(within(sk, iv) for iv in quiet):
                total += 1
                learn += s.held == "learn"
    # Measured: 36 of 1,740 frames = 2.1 % (walking, standing up, carrying a box: hands near the body).
    assert total > 1000 and learn / total < 0.08, (learn, total)


def with_spikes(track: list[Skeleton], positions: list[int]) -> list[Skeleton]:
    """A copy of ``track`` where both hands jump 0.8 m towards the camera on the given frames only."""
    out = list(track)
    for i in positions:
        sk = track[i]
        joints = dict(sk.joints)
        for side in ("left", "right"):
            joints[f"{side}_hand"] = sk.joints["torso"] + (0.0, -0.3, -0.8)
        out[i] = dataclasses.replace(sk, joints=joints)
    return out


def spike_positions(
    track: list[Skeleton], interval: tuple[int, int], debounced: list[GestureState], bare: list[GestureState]
) -> list[int]:
    """Frames in ``interval`` recognised with and without debounce whose neighbours are too; 3 apart at least.

    A spike put on such a frame is a true single-frame excursion.
    """
    calm = {
        i
        for i, (s, b) in enumerate(zip(debounced, bare, strict=True))
        if within(track[i], interval) and s.mode == b.mode == "recognise"
    }
    return sorted(i for i in calm if i - 1 in calm and i + 1 in calm)[::4]


@pytest.mark.shared_data
def test_single_frame_spikes_in_real_tracks_never_start_learn(utk):
    # the jump rule (max_hand_speed) off, so this measures what debounce alone does against a spike
    debounced = GestureConfig(debounce_frames=UTK_DEBOUNCE, max_hand_speed=100.0)
    spiked_frames = entered_debounced = entered_bare = learn_bare = jumps = 0
    for name, track in utk.tracks.items():
        walk = utk.labels[name]["walk"]
        plain = utk.states(UTK_DEBOUNCE)[name]
        spikes = spike_positions(track, walk, plain, utk.states(1)[name])
        if not spikes:
            continue
        spiked = with_spikes(track, spikes)[: spikes[-1] + 2]  # the track up to just after the last spike
        states = run(GestureClassifier(debounced), spiked)
        assert all(states[i].distance > states[i].threshold for i in spikes)  # each spike is past the threshold
        assert [s.held for s in states] == [s.held for s in plain[: len(states)]], name  # spikes changed nothing
        spiked_frames += len(spikes)
        entered_debounced += len(set(entries(states)) & set(spikes))
        bare = run(GestureClassifier(dataclasses.replace(debounced, debounce_frames=1)), spiked)
        entered_bare += len(set(entries(bare)) & set(spikes))
        learn_bare += sum(bare[i].held == "learn" for i in spikes)
        with_jump_rule = run(GestureClassifier(GestureConfig(debounce_frames=1)), spiked)  # no debounce either
        jumps += sum(with_jump_rule[i].distance is None and "jumped" in with_jump_rule[i].reason for i in spikes)
        assert not set(entries(with_jump_rule)) & {i for i in spikes if "jumped" in with_jump_rule[i].reason}
    assert spiked_frames >= 40
    assert entered_debounced == 0
    # Without debounce every spike frame is LEARN: measured 137 of 148 start an episode, the other 11 fall in an
    # episode an earlier spike started and hysteresis kept (real hand 0.48-0.6 m from the torso).
    assert learn_bare == spiked_frames and entered_bare >= 0.8 * spiked_frames
    # The default jump rule (10 m/s) alone rejects the spikes that come soon enough after the frame before (a 0.8 m
    # jump within 0.08 s; UTKinect rows are 0.07-0.2 s apart): measured 63 of 148.
    assert jumps >= 0.3 * spiked_frames, (jumps, spiked_frames)


def excursion(raw: list[GestureState], i: int) -> int:
    """Length of the run of consecutive undebounced LEARN frames around frame ``i``."""
    lo = hi = i
    while lo > 0 and raw[lo - 1].mode == "learn":
        lo -= 1
    while hi + 1 < len(raw) and raw[hi + 1].mode == "learn":
        hi += 1
    return hi - lo + 1 if raw[i].mode == "learn" else 0


@pytest.mark.shared_data
def test_debounce_reduces_learn_entries_on_whole_sequences(utk):
    counts = dict.fromkeys((1, UTK_DEBOUNCE, 3), 0)
    single = dict.fromkeys(counts, 0)
    raw = utk.states(1)  # undebounced (with hysteresis)
    for k in counts:
        for name, states in utk.states(k).items():
            for i in entries(states):
                counts[k] += 1
                single[k] += excursion(raw[name], i) == 1  # started by one frame past the threshold
    # Measured: 137 entries without debounce (3 from single-frame excursions), 117 with 2 frames, 106 with 3.
    assert counts[UTK_DEBOUNCE] < counts[1] and counts[3] < counts[UTK_DEBOUNCE], counts
    assert single[1] > 0 and single[UTK_DEBOUNCE] == 0 and single[3] == 0, single
