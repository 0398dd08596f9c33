"""Scoring a timeline: a hand-worked confusion matrix, name-map inference, latency, 0/0 handling, JSON files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ocular_skill.evaluation.scoring import SYSTEMS, class_scores, classify_frames, evaluate, infer_name_map
from ocular_skill.evaluation.timeline import Timeline, TimelineError, TimelineRecord
from ocular_skill.types import UNKNOWN

U = UNKNOWN
DT = 0.25  # exactly representable, so latencies are exact


def rec(i: int, truth: str | None, gesture: str | None, fused: str | None = None, **kw: object) -> TimelineRecord:
    mode = kw.pop("mode", gesture or "none")
    return TimelineRecord(t=i * DT, truth_object=truth, truth_gesture=gesture, mode=mode, fused=fused, **kw)


def worked_timeline() -> Timeline:
    """Learn cup (as object_1) and box (as object_2), then 13 recognise frames in 5 intervals (see the test)."""
    rows: list[tuple] = [
        # learn frames (never scored); object_1 is learned while cup, cup, box are held -> cup
        ("cup", "learn", None, {"learning": "object_1", "views": 1}),
        ("cup", "learn", None, {"learning": "object_1", "views": 2}),
        ("box", "learn", None, {"learning": "object_1", "views": 3}),
        (None, "learn", None, {"learning": "object_2", "views": 1}),  # empty hand does not vote
        ("box", "learn", None, {"learning": "object_2", "views": 2}),
        # A: cup, 4 frames; published right at its 3rd frame
        ("cup", "recognise", None, {}),
        ("cup", "recognise", U, {}),
        ("cup", "recognise", "object_1", {"published": "object_1"}),
        ("cup", "recognise", "object_1", {}),
        # a "none" frame with a wrong answer: not scored
        ("cup", "none", "object_2", {}),
        # B: box, 3 frames; nothing published -> timed on fused, right at its 2nd frame
        ("box", "recognise", "object_1", {}),
        ("box", "recognise", "object_2", {}),
        ("box", "recognise", "object_2", {}),
        # C: empty hand, 2 frames
        (None, "recognise", U, {}),
        (None, "recognise", "object_2", {}),
        # D: spoon, never learned, 2 frames
        ("spoon", "recognise", "object_1", {}),
        ("spoon", "recognise", U, {}),
        # E: cup again, 2 frames; "unknown" published, never right
        ("cup", "recognise", U, {"published": U}),
        ("cup", "recognise", U, {}),
    ]
    records = []
    for i, (truth, gesture, fused, kw) in enumerate(rows):
        kw = dict(kw)
        if gesture == "recognise":
            kw.setdefault("orb", "object_1")  # ORB always says object_1: box and unknown are never answered
        records.append(rec(i, truth, gesture, fused, **kw))
    return Timeline(records, ["object_1", "object_2"])


NAMES = {"object_1": "cup", "object_2": "box"}


def test_a_timeline_is_the_sequence_of_its_records() -> None:
    """``result.timeline`` reads as every frame's record (the README's testing API): iterate, index, slice."""
    tl = Timeline([rec(i, "cup", "recognise", "object_1") for i in range(3)], ["object_1"])
    assert [r.t for r in tl] == [0.0, DT, 2 * DT] and len(tl) == 3
    assert tl[-1] is tl.records[-1] and tl[0:2] == tl.records[0:2]
    with pytest.raises(IndexError):
        tl[3]


def test_worked_example_fused() -> None:
    """13 scored frames; fused answers translated by {object_1: cup, object_2: box}, None -> unknown:

      A cup:   unknown unknown cup cup      B box: cup box box
      C empty: unknown box                  D spoon (never learned, true class unknown): cup unknown
      E cup:   unknown unknown              (the "none" frame between A and B is not scored)

    M (rows true, columns answer: cup, box, unknown):
      cup     [2, 0, 4]   row 6
      box     [1, 2, 0]   row 3
      unknown [1, 1, 2]   row 4
      columns  4  3  6

    precision = M_jj / column: cup 2/4 = 0.5, box 2/3, unknown 2/6 = 1/3
    recall    = M_ii / row:    cup 2/6 = 1/3, box 2/3, unknown 2/4 = 0.5
    F1 = 2PR/(P+R):            cup 0.4,       box 2/3, unknown 0.4
    macro F1 (learned objects) = (0.4 + 2/3) / 2 = 0.5333;  with unknown = (0.4 + 2/3 + 0.4) / 3 = 0.4889
    accuracy = (2 + 2 + 2) / 13 = 0.4615
    """
    ev = evaluate(worked_timeline(), name_map=NAMES)
    fused = ev.fused
    assert ev.classes == ["cup", "box", U]
    assert ev.scored_frames == 13
    assert fused.matrix == [[2, 0, 4], [1, 2, 0], [1, 1, 2]]
    pc = fused.per_class
    assert pc["cup"].precision == pytest.approx(0.5)
    assert pc["box"].precision == pytest.approx(2 / 3)
    assert pc[U].precision == pytest.approx(1 / 3)
    assert pc["cup"].recall == pytest.approx(1 / 3)
    assert pc["box"].recall == pytest.approx(2 / 3)
    assert pc[U].recall == pytest.approx(0.5)
    assert pc["cup"].f1 == pytest.approx(0.4)
    assert pc["box"].f1 == pytest.approx(2 / 3)
    assert pc[U].f1 == pytest.approx(0.4)
    assert fused.macro_f1 == pytest.approx((0.4 + 2 / 3) / 2)
    assert fused.macro_f1_with_unknown == pytest.approx((0.4 + 2 / 3 + 0.4) / 3)
    assert fused.accuracy == pytest.approx(6 / 13)
    assert not any(c.precision_undefined or c.recall_undefined for c in pc.values())


def test_worked_example_orb_never_answers_box_or_unknown() -> None:
    """ORB says object_1 (cup) on all 13 frames: column cup = 13, the other columns are empty.

    cup: P = 6/13, R = 6/6 = 1, F1 = 2*6 / (6 + 13) = 12/19
    box: P = 0/0 -> 0 (flagged), R = 0/3 = 0, F1 = 0 (defined: box was shown)
    unknown: P = 0/0 -> 0 (flagged), R = 0/4 = 0
    macro F1 = (12/19 + 0) / 2 = 6/19 = 0.3158
    """
    orb = evaluate(worked_timeline(), name_map=NAMES).systems["orb"]
    assert orb.matrix == [[6, 0, 0], [3, 0, 0], [4, 0, 0]]
    box = orb.per_class["box"]
    assert (box.precision, box.recall, box.f1) == (0.0, 0.0, 0.0)
    assert box.precision_undefined and not box.recall_undefined and not box.f1_undefined
    assert orb.per_class[U].precision_undefined
    assert orb.per_class["cup"].f1 == pytest.approx(12 / 19)
    assert orb.macro_f1 == pytest.approx(6 / 19)


def test_cues_that_did_not_run_count_as_unknown_in_the_worked_example() -> None:
    """Colour and shape never ran: every frame is answered unknown, so only the unknown row is right."""
    ev = evaluate(worked_timeline(), name_map=NAMES)
    for cue in ("colour", "shape"):
        assert ev.systems[cue].matrix == [[0, 0, 6], [0, 0, 3], [0, 0, 4]]
        assert ev.systems[cue].macro_f1 == 0.0
    assert set(ev.systems) == set(SYSTEMS)


def test_without_name_map_skill_names_are_the_classes() -> None:
    """No name map: the classes are object_1 / object_2, and cup / box in the hand are "never learned"."""
    ev = evaluate(worked_timeline())
    assert ev.classes == ["object_1", "object_2", U]
    assert ev.fused.matrix[0] == [0, 0, 0]  # nobody held "object_1"
    assert sum(ev.fused.matrix[2]) == 13


def test_infer_name_map_majority_of_learn_frames() -> None:
    """object_1: cup, cup, box -> cup; object_2: (empty hand does not vote), box -> box; object_3: no frames."""
    tl = worked_timeline()
    tl.learned.append("object_3")
    assert infer_name_map(tl) == {"object_1": "cup", "object_2": "box"}
    ev = evaluate(tl, name_map=infer_name_map(tl))
    assert ev.classes == ["cup", "box", "object_3", U]


def test_infer_name_map_tie_goes_to_the_object_seen_first() -> None:
    tl = Timeline([rec(0, "mug", "learn", learning="a"), rec(1, "pen", "learn", learning="a")], ["a"])
    assert infer_name_map(tl) == {"a": "mug"}


def test_latency_per_interval_and_summary() -> None:
    """A: published cup at its 3rd frame -> 2 * 0.25 = 0.5 s. B: nothing published, fused right at its 2nd frame
    -> 0.25 s. E: only "unknown" published -> never (None). C and D (true class unknown) are not timed."""
    ev = evaluate(worked_timeline(), name_map=NAMES)
    timed = [iv for iv in ev.intervals if iv.timed]
    assert [(iv.true, iv.latency, iv.source) for iv in timed] == [
        ("cup", 0.5, "published"),
        ("box", 0.25, "fused"),
        ("cup", None, "published"),
    ]
    assert [iv.frames for iv in ev.intervals] == [4, 3, 2, 2, 2]
    assert [iv.truth_object for iv in ev.intervals] == ["cup", "box", None, "spoon", "cup"]
    lat = ev.latency
    assert (lat.intervals, lat.never, lat.from_fused) == (3, 1, 1)
    assert lat.mean == pytest.approx(0.375)
    assert lat.median == pytest.approx(0.375)
    assert lat.max == pytest.approx(0.5)


def test_latency_never_correct_gives_none() -> None:
    tl = Timeline([rec(i, "cup", "recognise", "object_2") for i in range(5)], ["object_1", "object_2"])
    ev = evaluate(tl, name_map=NAMES)
    assert ev.intervals[0].latency is None
    assert (ev.latency.never, ev.latency.mean, ev.latency.median, ev.latency.max) == (1, None, None, None)


def test_learning_summary() -> None:
    ev = evaluate(worked_timeline(), name_map=NAMES)
    first, second = ev.learning
    assert (first.name, first.cls, first.truth_object, first.views, first.runs) == ("object_1", "cup", "cup", 3, 1)
    assert first.seconds == pytest.approx(2 * DT)  # frames 0..2
    assert first.start == 0.0
    assert (second.name, second.truth_object, second.views) == ("object_2", "box", 2)
    assert second.seconds == pytest.approx(DT)


def test_shape_holds_its_last_prediction_within_an_interval_only() -> None:
    """3D ran at frames 0 and 3 of the first interval; frames 1-2 repeat frame 0's answer. The next interval
    starts without a 3D answer: unknown, not the previous object's."""
    shapes = ["object_1", None, None, "object_2", None, None]
    truths = ["cup", "cup", "cup", "cup", "box", "box"]
    tl = Timeline([rec(i, truths[i], "recognise", shape=shapes[i]) for i in range(6)], ["object_1", "object_2"])
    got = [f.predicted["shape"] for f in classify_frames(tl, name_map=NAMES)]
    assert got == ["cup", "cup", "cup", "box", U, U]


def test_zero_over_zero_is_zero_and_flagged() -> None:
    """Class b never shown and never answered: P, R, F1 all 0/0 -> 0, flagged, and left out of macro F1."""
    m = np.array([[3, 0, 1], [0, 0, 0], [1, 0, 2]])
    sc = class_scores(m, ["a", "b", U])
    b = sc["b"]
    assert (b.precision, b.recall, b.f1) == (0.0, 0.0, 0.0)
    assert b.precision_undefined and b.recall_undefined and b.f1_undefined
    assert not sc["a"].precision_undefined

    tl = worked_timeline()
    tl.learned.append("object_3")  # learned, never shown, never answered
    ev = evaluate(tl, name_map={**NAMES, "object_3": "mug"})
    mug = ev.fused.per_class["mug"]
    assert mug.f1_undefined and mug.precision_undefined and mug.recall_undefined
    assert ev.fused.macro_f1 == pytest.approx((0.4 + 2 / 3) / 2)  # unchanged: mug is not averaged
    assert any("'mug' was learned but never shown" in n for n in ev.notes)


def test_no_ground_truth_scores_nothing() -> None:
    tl = Timeline([rec(i, None, None, "object_1", mode="recognise") for i in range(4)], ["object_1"])
    ev = evaluate(tl)
    assert ev.scored_frames == 0 and ev.truth_frames == 0
    assert ev.fused.macro_f1 is None and ev.fused.accuracy is None
    assert ev.gesture_agreement is None
    assert "no ground truth" in ev.notes[0]


def test_answers_naming_unlearned_objects_get_their_own_column() -> None:
    tl = Timeline([rec(0, "cup", "recognise", "ghost"), rec(1, "cup", "recognise", "object_1")], ["object_1"])
    ev = evaluate(tl, name_map=NAMES)
    assert ev.classes == ["cup", "ghost", U]
    assert ev.fused.matrix == [[1, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert ev.fused.macro_f1 == pytest.approx(2 / 3)  # cup: P 1/1, R 1/2 -> F1 2/3; ghost is not averaged


def test_gesture_agreement() -> None:
    tl = Timeline([rec(0, None, "learn", mode="learn"), rec(1, None, "learn", mode="none"),
                   rec(2, None, "recognise", mode="recognise"), rec(3, None, "none", mode="none")], [])
    assert evaluate(tl).gesture_agreement == pytest.approx(0.75)


def test_evaluate_rejects_bad_input() -> None:
    with pytest.raises(TimelineError, match=r"records\[1\]\.t = 0\.0 is earlier"):
        evaluate(Timeline([rec(1, None, "none"), rec(0, None, "none")]))
    with pytest.raises(ValueError, match="truth object is called 'unknown'"):
        evaluate(Timeline([rec(0, U, "recognise")]))
    with pytest.raises(ValueError, match="learned object is called 'unknown'"):
        evaluate(Timeline([rec(0, None, "recognise")], ["object_1"]), name_map={"object_1": U})
    with pytest.raises(ValueError, match="name_map entries"):
        evaluate(Timeline(), name_map={"object_1": ""})
    with pytest.raises(TypeError, match="needs a Timeline"):
        evaluate([])  # type: ignore[arg-type]


def test_record_validation() -> None:
    with pytest.raises(TimelineError, match="mode must be one of"):
        TimelineRecord(0.0, None, None, "walk")
    with pytest.raises(TimelineError, match="truth_gesture must be one of"):
        TimelineRecord(0.0, None, "wave", "none")
    with pytest.raises(TimelineError, match="t must be a finite number"):
        TimelineRecord(float("nan"), None, None, "none")
    with pytest.raises(TimelineError, match="views must be an integer"):
        TimelineRecord(0.0, None, None, "none", views=-1)
    with pytest.raises(TimelineError, match="fused must be a non-empty string"):
        TimelineRecord(0.0, None, None, "none", fused="")
    with pytest.raises(TimelineError, match="confidence must be a finite number or null"):
        TimelineRecord(0.0, None, None, "none", confidence=float("inf"))


def test_json_round_trip(tmp_path) -> None:
    tl = worked_timeline()
    tl.records[7].confidence = 0.75
    path = tl.save_json(tmp_path / "timeline.json")
    back = Timeline.load_json(path)
    assert back == tl
    assert json.loads(path.read_text())["learned"] == ["object_1", "object_2"]
    empty = Timeline.load_json(Timeline().save_json(tmp_path / "empty.json"))
    assert empty == Timeline()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": [', r"not valid JSON at line 1"),
        ('[1, 2]', r"must be a JSON object, got list"),
        ('{"format": "other", "version": 1}', r"not an ocular timeline"),
        ('{"format": "ocular_skill.timeline", "version": 7, "learned": [], "records": []}', r"version 7"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [3], "records": []}', r"learned\[0\]"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": {}}',
         r"'records' must be a list"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": [{"t": 0, "truth_object": null, '
         '"truth_gesture": null, "mode": "none"}, {"t": "x", "truth_object": null, "truth_gesture": null, '
         '"mode": "none"}]}', r"records\[1\]\.t must be a finite number, got 'x'"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": [{"t": 0, "truth_object": null, '
         '"truth_gesture": null, "mode": "none", "fuzed": "a"}]}', r"records\[0\]: unknown field\(s\) 'fuzed'"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": [{"t": 0, "mode": "none"}]}',
         r"records\[0\]: missing field\(s\) truth_object, truth_gesture"),
        ('{"format": "ocular_skill.timeline", "version": 1, "learned": [], "records": [{"t": 1, "truth_object": null, '
         '"truth_gesture": null, "mode": "none"}, {"t": 0, "truth_object": null, "truth_gesture": null, '
         '"mode": "none"}]}', r"records must be in time order"),
    ],
)
def test_malformed_timeline_files(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(TimelineError, match=message) as info:
        Timeline.load_json(path)
    assert str(path) in str(info.value)


def test_missing_timeline_file(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="timeline file not found"):
        Timeline.load_json(tmp_path / "nope.json")


def test_an_object_shown_before_it_is_learned_counts_as_unknown():
    """Shown at frames 0-1 before being learned (frames 2-3): a correct skill answers unknown there."""
    records = [
        rec(0, "cup", "recognise", U),
        rec(1, "cup", "recognise", U),
        rec(2, "cup", "learn", learning="cup", views=1),
        rec(3, "cup", "learn", learning="cup", views=2),
        rec(4, "cup", "recognise", "cup"),
        rec(5, "cup", "recognise", "cup"),
    ]
    frames = classify_frames(Timeline(records=records, learned=["cup"]))
    assert [f.true for f in frames if f.scored] == [U, U, "cup", "cup"]
    ev = evaluate(Timeline(records=records, learned=["cup"]))
    assert ev.fused.accuracy == 1.0 and ev.fused.macro_f1 == 1.0
    assert [iv.true for iv in ev.intervals] == [U, "cup"]
