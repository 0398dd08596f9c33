"""Scoring a replayed session against its ground truth: the thesis' Table 6.12 comparison, extended to three cues.

The replay driver records one :class:`TimelineRecord` per frame (ground truth, the skill's gesture mode, the
vote's decision, every cue's per-frame prediction, learning progress, published answers) into a
:class:`~ocular_skill.evaluation.timeline.Timeline`; :func:`evaluate` turns it into an :class:`Evaluation`.
Everything here is pure: no clock, no ROS, no files.

Definitions
    Scored frames
        Every frame whose ground-truth gesture is ``"recognise"``: the person holds an object near the body, or
        shows an empty hand. All of them count, from the first frame of each recognise interval on (the time
        the vote needs to settle is reported separately as latency, not cut out of the scores). The skill's own
        gesture mode does not matter: a frame the skill misread as "learn" or "none" usually has no decision and
        so counts as an answer of "unknown". Frames without ground truth (``truth_gesture`` None) never count.
    Recognise interval
        A maximal run of consecutive scored frames holding the same truth object (None = empty hand).
    Classes
        The learned objects (``Timeline.learned`` in learning order, translated by ``name_map``, duplicates
        removed), then any other object name a system answered (sorted; such a column only collects wrong
        answers, as its row is always empty), then :data:`~ocular_skill.types.UNKNOWN` last. The true class
        of a frame is its truth object if that object had been learned by then (after the first run of frames
        whose ``learning`` names it; from the start if the timeline never shows it being learned, e.g. a store
        filled beforehand), else UNKNOWN: an empty hand, an object never learned, or one not learned *yet*,
        which a correct skill can only answer with UNKNOWN.
    Names
        ``name_map`` maps the skill's names to truth names (e.g. ``{"object_1": "cup"}`` when the skill named
        objects itself); it is applied to learned names, decisions, cue predictions and published answers.
        Names it does not mention stay as they are. :func:`infer_name_map` builds one from the learn frames.
    Systems (:data:`SYSTEMS`), the predicted class per scored frame
        - ``fused``: the vote's decision at that frame; no decision (None) counts as UNKNOWN.
        - ``orb`` (the 2D cue of the thesis), ``colour`` (2D colour histogram) and ``shape`` (the 3D cue): the
          cue's own per-frame prediction. A cue that did not run at a frame (None; 3D runs at a lower rate, and
          no cue runs without a hand ROI) repeats its latest prediction made earlier *in the same recognise
          interval*, or UNKNOWN if it made none there yet, so an answer never leaks from the previous object.
    Confusion matrix ``M`` (the thesis' convention)
        ``M[i][j]`` = scored frames of true class ``i`` answered as class ``j`` (rows true, columns predicted).
    Per class ``j``
        ``precision = M[j][j] / sum_i M[i][j]`` (column), ``recall = M[j][j] / sum_k M[j][k]`` (row),
        ``F1 = 2 M[j][j] / (row sum + column sum)``, which equals ``2PR / (P + R)`` whenever both are defined.
        0/0 gives 0 and sets the matching ``*_undefined`` flag: precision of a class never answered, recall of
        a class never shown, F1 of a class neither shown nor answered.
    Macro F1
        ``macro_f1`` = mean F1 over the *learned objects only* (UNKNOWN excluded: it measures recognition of
        what was taught). ``macro_f1_with_unknown`` = mean over the learned objects and UNKNOWN (it also
        rewards rejecting the empty hand and never-learned objects). A class whose F1 is undefined (neither
        shown nor answered) is left out of both means; other answered names are in neither. None when nothing
        is left.
    Accuracy
        ``trace(M) / scored frames`` (None without scored frames).
    Latency
        For every recognise interval of a learned object: seconds from the interval's first frame to the first
        frame in it whose answer equals the true object. The answer is the published one (``published``) if
        the skill published anything during that interval, else the vote's decision (``fused``); the source
        used is recorded per interval. None ("never") when no frame of the interval was correct. Mean, median
        and max are over the intervals that were answered correctly; ``never`` counts the others.
    Learning summary
        Per learned name: the frames whose ``learning`` names it (its learn frames), the most views seen on
        them (``views`` counts the views of the object being learned), the learning time (sum over its
        contiguous runs of learn frames of last ``t`` - first ``t``), and the truth object held most often
        on its learn frames (None without ground truth there).
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ocular_skill.evaluation.timeline import Timeline, TimelineRecord, check_order
from ocular_skill.types import UNKNOWN

SYSTEMS = ("fused", "orb", "colour", "shape")
"""The compared systems: the vote's decision and each cue alone."""

SYSTEM_LABELS = {
    "fused": "fused (vote)",
    "orb": "ORB only (2D)",
    "colour": "colour only (2D)",
    "shape": "3D only (shape)",
}
"""How the report names each system."""


# --------------------------------------------------------------------------------------------------------------
# Per-frame classes


@dataclass(frozen=True)
class FrameClasses:
    """One frame as scored: ``true`` class (None without ground truth), each system's ``predicted`` class,
    the ``published`` answer (translated, None if none), and the recognise ``interval`` index (None = not scored).
    """

    index: int
    t: float
    truth_object: str | None
    true: str | None
    predicted: dict[str, str]
    published: str | None
    interval: int | None

    @property
    def scored(self) -> bool:
        return self.interval is not None


def _translate(label: str | None, name_map: Mapping[str, str]) -> str | None:
    return None if label is None else name_map.get(label, label)


def learned_classes(timeline: Timeline, name_map: Mapping[str, str] | None = None) -> list[str]:
    """The learned objects under ``name_map``, in learning order, duplicates removed."""
    nm = dict(name_map or {})
    return list(dict.fromkeys(nm.get(n, n) for n in timeline.learned))


def classify_frames(timeline: Timeline, *, name_map: Mapping[str, str] | None = None) -> list[FrameClasses]:
    """Every frame's true and predicted classes, with the rules of the module doc (hold rule for cues)."""
    nm = _check_name_map(name_map)
    learned = set(learned_classes(timeline, nm))
    if UNKNOWN in learned:
        raise ValueError(f"a learned object is called {UNKNOWN!r}, which is the name of the unknown class")
    learned_after: dict[str, float] = {}  # truth name -> end of its first run of learn frames
    done: set[str] = set()
    previous: str | None = None
    for r in timeline.records:
        name = _translate(r.learning, nm)
        if previous is not None and name != previous:
            done.add(previous)  # a later re-learning does not make it unknown again
        if name in learned and name not in done:
            learned_after[name] = r.t
        previous = name
    out: list[FrameClasses] = []
    held: dict[str, str] = {}
    interval = -1
    prev: TimelineRecord | None = None
    for i, r in enumerate(timeline.records):
        scored = r.truth_gesture == "recognise"
        if scored and not (prev is not None and prev.truth_gesture == "recognise"
                           and prev.truth_object == r.truth_object):
            interval += 1
            held = {}
        true: str | None = None
        if r.truth_gesture is not None:
            known = r.truth_object in learned and r.t > learned_after.get(r.truth_object, -math.inf)
            true = r.truth_object if known else UNKNOWN
        predicted = {"fused": _translate(r.fused, nm) or UNKNOWN}
        for cue in SYSTEMS[1:]:
            label = _translate(getattr(r, cue), nm)
            if label is not None:
                held[cue] = label
            predicted[cue] = held.get(cue, UNKNOWN)
        out.append(FrameClasses(i, r.t, r.truth_object, true, predicted, _translate(r.published, nm),
                                interval if scored else None))
        prev = r
    return out


def _check_name_map(name_map: Mapping[str, str] | None) -> dict[str, str]:
    if name_map is None:
        return {}
    if not isinstance(name_map, Mapping):
        raise ValueError(f"name_map must map skill names to truth names, got {type(name_map).__name__}")
    for k, v in name_map.items():
        if not isinstance(k, str) or not isinstance(v, str) or not k or not v:
            raise ValueError(f"name_map entries must be non-empty strings, got {k!r}: {v!r}")
    return dict(name_map)


def infer_name_map(timeline: Timeline) -> dict[str, str]:
    """Skill name -> the truth object held most often on the frames where the skill was learning that name.

    Only frames with a truth object count (empty-hand frames do not vote); ties go to the object seen first.
    A learned name with no such frame is left out (it stays as it is when the map is applied).
    """
    votes: dict[str, Counter[str]] = {}
    for r in timeline.records:
        if r.learning is not None and r.truth_gesture is not None and r.truth_object is not None:
            votes.setdefault(r.learning, Counter())[r.truth_object] += 1
    out: dict[str, str] = {}
    for name in timeline.learned:
        counter = votes.get(name)
        if counter:
            out[name] = counter.most_common(1)[0][0]  # most_common keeps first-seen order among equal counts
    return out


# --------------------------------------------------------------------------------------------------------------
# Scores


@dataclass(frozen=True)
class ClassScores:
    """One class of one system: ``support`` = frames truly of it (row sum), ``predicted`` = frames answered as
    it (column sum), ``tp`` = both; precision / recall / F1 with 0/0 -> 0 and the matching flag set."""

    tp: int
    support: int
    predicted: int
    precision: float
    recall: float
    f1: float
    precision_undefined: bool
    recall_undefined: bool
    f1_undefined: bool


@dataclass(frozen=True)
class SystemScores:
    """One system's confusion matrix (``matrix[i][j]``: true ``classes[i]`` answered ``classes[j]``) and scores."""

    system: str
    label: str
    classes: list[str]
    matrix: list[list[int]]
    per_class: dict[str, ClassScores]
    accuracy: float | None
    macro_f1: float | None
    macro_f1_with_unknown: float | None

    @property
    def frames(self) -> int:
        return sum(map(sum, self.matrix))


def confusion_matrix(true: Iterable[str], predicted: Iterable[str], classes: list[str]) -> np.ndarray:
    """Counts ``M[i][j]`` of true ``classes[i]`` answered ``classes[j]``; a label not in ``classes`` is an error."""
    index = {c: i for i, c in enumerate(classes)}
    m = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for t, p in zip(true, predicted, strict=True):
        if t not in index or p not in index:
            raise ValueError(f"confusion matrix: label {t if t not in index else p!r} is not one of {classes}")
        m[index[t], index[p]] += 1
    return m


def class_scores(matrix: np.ndarray, classes: list[str]) -> dict[str, ClassScores]:
    """Precision (column), recall (row) and F1 of every class, 0/0 -> 0 with a flag (see the module doc)."""
    m = np.asarray(matrix)
    out: dict[str, ClassScores] = {}
    for j, c in enumerate(classes):
        tp, support, predicted = int(m[j, j]), int(m[j, :].sum()), int(m[:, j].sum())
        out[c] = ClassScores(
            tp=tp,
            support=support,
            predicted=predicted,
            precision=tp / predicted if predicted else 0.0,
            recall=tp / support if support else 0.0,
            f1=2 * tp / (support + predicted) if support + predicted else 0.0,
            precision_undefined=predicted == 0,
            recall_undefined=support == 0,
            f1_undefined=support + predicted == 0,
        )
    return out


def _mean_f1(per_class: Mapping[str, ClassScores], names: Iterable[str]) -> float | None:
    values = [per_class[n].f1 for n in names if n in per_class and not per_class[n].f1_undefined]
    return sum(values) / len(values) if values else None


def score_system(system: str, true: list[str], predicted: list[str], classes: list[str],
                 learned: list[str]) -> SystemScores:
    """Confusion matrix and scores of one system over the scored frames."""
    m = confusion_matrix(true, predicted, classes)
    per_class = class_scores(m, classes)
    n = int(m.sum())
    return SystemScores(
        system=system,
        label=SYSTEM_LABELS.get(system, system),
        classes=list(classes),
        matrix=m.tolist(),
        per_class=per_class,
        accuracy=float(np.trace(m)) / n if n else None,
        macro_f1=_mean_f1(per_class, learned),
        macro_f1_with_unknown=_mean_f1(per_class, [*learned, UNKNOWN]),
    )


@dataclass(frozen=True)
class RecogniseInterval:
    """One recognise interval: its frames' time span, what was held, and how fast the right answer came.

    ``latency`` is None when never correct, and also for intervals whose true class is UNKNOWN (not timed).
    ``source``: "published" or "fused" (which answer was timed; None when not timed). ``published``: the
    (translated) answers published during the interval, in order.
    """

    index: int
    start: float
    end: float
    frames: int
    truth_object: str | None
    true: str
    latency: float | None
    source: str | None
    published: list[str]

    @property
    def timed(self) -> bool:
        return self.source is not None


@dataclass(frozen=True)
class LatencySummary:
    """Over the timed intervals (those of learned objects): ``intervals`` timed, ``never`` never correct, and
    mean / median / max seconds over the correct ones (None when none was)."""

    intervals: int
    never: int
    mean: float | None
    median: float | None
    max: float | None
    from_fused: int


@dataclass(frozen=True)
class LearnedObject:
    """One learned name: its class after the name map, the truth object held while learning it, its views and
    learning time (see the module doc)."""

    name: str
    cls: str
    truth_object: str | None
    views: int
    seconds: float
    start: float | None
    runs: int


@dataclass(frozen=True)
class Evaluation:
    """The whole result of :func:`evaluate`; :meth:`to_dict` is what ``evaluation.json`` holds.

    ``learned``: learned classes (after the name map). ``frames``: all frames; ``truth_frames``: frames with
    ground truth; ``scored_frames``: frames scored. ``gesture_agreement``: share of truth frames where the
    skill's mode equalled the truth gesture (None without truth). ``published``: how often each (translated)
    answer was published, over all frames. ``notes``: caveats in words; when nothing was scored the first says
    why.
    """

    learned: list[str]
    name_map: dict[str, str]
    classes: list[str]
    frames: int
    truth_frames: int
    scored_frames: int
    systems: dict[str, SystemScores]
    intervals: list[RecogniseInterval]
    latency: LatencySummary
    learning: list[LearnedObject]
    gesture_agreement: float | None
    published: dict[str, int]
    notes: list[str]

    @property
    def fused(self) -> SystemScores:
        return self.systems["fused"]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _intervals(frames: list[FrameClasses], learned: set[str]) -> list[RecogniseInterval]:
    groups: dict[int, list[FrameClasses]] = {}
    for f in frames:
        if f.interval is not None:
            groups.setdefault(f.interval, []).append(f)
    out = []
    for k, group in groups.items():
        first = group[0]
        published = [f.published for f in group if f.published is not None]
        latency: float | None = None
        source: str | None = None
        if first.true in learned:
            source = "published" if published else "fused"
            for f in group:
                answer = f.published if source == "published" else f.predicted["fused"]
                if answer == first.true:
                    latency = f.t - first.t
                    break
        out.append(RecogniseInterval(k, first.t, group[-1].t, len(group), first.truth_object, first.true or UNKNOWN,
                                     latency, source, published))
    return out


def _latency(intervals: list[RecogniseInterval]) -> LatencySummary:
    timed = [iv for iv in intervals if iv.timed]
    ok = [iv.latency for iv in timed if iv.latency is not None]
    return LatencySummary(
        intervals=len(timed),
        never=len(timed) - len(ok),
        mean=sum(ok) / len(ok) if ok else None,
        median=float(statistics.median(ok)) if ok else None,
        max=max(ok) if ok else None,
        from_fused=sum(iv.source == "fused" for iv in timed),
    )


def _learning(timeline: Timeline, name_map: Mapping[str, str]) -> list[LearnedObject]:
    inferred = infer_name_map(timeline)
    out = []
    for name in dict.fromkeys(timeline.learned):
        idx = [i for i, r in enumerate(timeline.records) if r.learning == name]
        runs: list[list[int]] = []
        for i in idx:
            if runs and runs[-1][-1] == i - 1:
                runs[-1].append(i)
            else:
                runs.append([i])
        recs = timeline.records
        seconds = sum(recs[run[-1]].t - recs[run[0]].t for run in runs)
        out.append(LearnedObject(
            name=name,
            cls=name_map.get(name, name),
            truth_object=inferred.get(name),
            views=max((recs[i].views for i in idx), default=0),
            seconds=seconds,
            start=recs[idx[0]].t if idx else None,
            runs=len(runs),
        ))
    return out


def evaluate(timeline: Timeline, *, name_map: Mapping[str, str] | None = None) -> Evaluation:
    """Score ``timeline`` (see the module doc for every definition); ``name_map`` translates skill names."""
    if not isinstance(timeline, Timeline):
        raise TypeError(f"evaluate needs a Timeline, got {type(timeline).__name__}")
    check_order(timeline)
    nm = _check_name_map(name_map)
    learned = learned_classes(timeline, nm)
    if any(r.truth_object == UNKNOWN for r in timeline.records):
        raise ValueError(f"a truth object is called {UNKNOWN!r}, which is the name of the unknown class")
    frames = classify_frames(timeline, name_map=nm)
    scored = [f for f in frames if f.scored]
    answered = {f.predicted[s] for f in scored for s in SYSTEMS}
    extra = sorted(answered - set(learned) - {UNKNOWN})
    classes = [*learned, *extra, UNKNOWN]
    true = [f.true or UNKNOWN for f in scored]
    systems = {s: score_system(s, true, [f.predicted[s] for f in scored], classes, learned) for s in SYSTEMS}

    truth = [(r.mode, r.truth_gesture) for r in timeline.records if r.truth_gesture is not None]
    agreement = sum(m == g for m, g in truth) / len(truth) if truth else None
    intervals = _intervals(frames, set(learned))
    learning = _learning(timeline, nm)

    notes = []
    if not truth:
        notes.append("the session has no ground truth (no frame has a truth gesture)")
    elif not scored:
        notes.append("no frame has the ground-truth gesture 'recognise'")
    if not learned:
        notes.append("the skill learned nothing: every true class is 'unknown' and macro F1 over objects is undefined")
    if extra:
        notes.append(f"answers naming objects that were not learned: {', '.join(extra)}")
    for obj in learning:
        if obj.truth_object is not None and obj.truth_object != obj.cls:
            notes.append(f"{obj.name!r} is scored as {obj.cls!r} but was learned while {obj.truth_object!r} was held")
    for c in learned if scored else ():
        if systems["fused"].per_class[c].support == 0:
            notes.append(f"{c!r} was learned but never shown in a recognise interval")
    dup = [c for c, n in Counter(nm.get(n, n) for n in dict.fromkeys(timeline.learned)).items() if n > 1]
    if dup:
        notes.append(f"several learned names map to the same object: {', '.join(dup)}")

    return Evaluation(
        learned=learned,
        name_map=nm,
        classes=classes,
        frames=len(frames),
        truth_frames=len(truth),
        scored_frames=len(scored),
        systems=systems,
        intervals=intervals,
        latency=_latency(intervals),
        learning=learning,
        gesture_agreement=agreement,
        published=dict(Counter(f.published for f in frames if f.published is not None)),
        notes=notes,
    )
