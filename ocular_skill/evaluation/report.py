"""The end-of-session report: a plain-words text summary (printed by ``ocular demo``) and report files.

:func:`format_report` turns an :class:`~ocular_skill.evaluation.scoring.Evaluation` into text; :func:`write_report`
writes ``timeline.json``, ``evaluation.json``, ``confusion.png`` (every system's confusion matrix) and
``timeline.png`` (what was held, what the skill did and answered, frame by frame) into a directory.
Plots are drawn on matplotlib Figures with the Agg canvas, without pyplot (no display, no global state).
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TypeVar

from ocular_skill.evaluation.scoring import SYSTEMS, Evaluation, SystemScores, classify_frames
from ocular_skill.evaluation.timeline import Timeline
from ocular_skill.types import UNKNOWN

REPORT_FILES = ("timeline.json", "evaluation.json", "confusion.png", "timeline.png")
"""What :func:`write_report` writes, in this order."""

WIDTH = 110
"""Prose in the text report is wrapped to this many characters."""

MAX_INTERVAL_ROWS = 20
"""Recognise intervals listed one by one in the text; the rest are in evaluation.json."""

GESTURE_COLOURS = {"learn": "#f0a030", "recognise": "#3a9a50", "none": "#d0d0d0"}


def _f(x: float | None, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _s(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f} s"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], indent: str = "  ") -> list[str]:
    """Aligned columns two spaces apart: text columns left-aligned, number columns right-aligned."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    numeric = [bool(rows) and all(_numeric(str(r[i])) for r in rows) for i in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        parts = [str(c).rjust(widths[i]) if numeric[i] else str(c).ljust(widths[i]) for i, c in enumerate(cells)]
        return (indent + "  ".join(parts)).rstrip()

    return [line(header), *(line(r) for r in rows)]


def _numeric(cell: str) -> bool:
    try:
        float(cell.rstrip("*"))
    except ValueError:
        return cell in ("n/a", "never", "-")
    return True


def _wrap(text: str) -> list[str]:
    return textwrap.wrap(text, width=WIDTH, break_on_hyphens=False)


def _names(items: Sequence[str]) -> str:
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def _learned_sentence(ev: Evaluation) -> str:
    if not ev.learning:
        return "The skill learned nothing in this session."
    parts = []
    for obj in ev.learning:
        shown = obj.cls if obj.cls == obj.name else f"{obj.cls} (named {obj.name!r} by the skill)"
        parts.append(f"{shown}: {obj.views} view{'s' if obj.views != 1 else ''} in {obj.seconds:.2f} s")
    n = len(ev.learning)
    return f"The skill learned {n} object{'s' if n != 1 else ''}: " + "; ".join(parts) + "."


def format_confusion(scores: SystemScores) -> list[str]:
    """The confusion matrix as an aligned table: rows = true class, columns = answer, plus row totals."""
    header = ["true \\ answer", *scores.classes, "frames"]
    rows = [[c, *(str(v) for v in row), str(sum(row))] for c, row in zip(scores.classes, scores.matrix, strict=True)]
    return _table(header, rows)


def format_report(evaluation: Evaluation, *, report_dir: Path | None) -> str:
    """The text a newcomer reads at the end of a session (see the module doc)."""
    ev = evaluation
    fused = ev.fused
    out: list[str] = ["Session report", "=============="]
    intro = [_learned_sentence(ev)]
    n_iv = len(ev.intervals)
    if ev.scored_frames:
        intro.append(
            f"It was scored on {ev.scored_frames} of {ev.frames} frames: those in which the person showed an object "
            f"near the body or an empty hand ({n_iv} recognise interval{'s' if n_iv != 1 else ''}). An empty hand "
            f"or an object that was never learned should be answered '{UNKNOWN}'."
        )
    else:
        intro.append(f"Nothing was scored: {ev.notes[0] if ev.notes else 'no recognise frames'}.")
    if ev.published:
        counts = ", ".join(f"{name} x{n}" for name, n in sorted(ev.published.items(), key=lambda kv: (-kv[1], kv[0])))
        total = sum(ev.published.values())
        intro.append(f"It published {total} answer{'s' if total != 1 else ''}: {counts}.")
    else:
        intro.append("It published no answer.")
    if ev.gesture_agreement is not None:
        intro.append(f"The skill's gesture mode agreed with the true gesture on {100 * ev.gesture_agreement:.0f}% "
                     f"of the {ev.truth_frames} frames with ground truth.")
    out.extend(_wrap(" ".join(intro)))
    out.append("")
    out.append("Fused decision (the vote over ORB, colour and 3D), mean F1 over the learned objects:")
    out.append(f"macro F1 = {_f(fused.macro_f1)}")
    if ev.scored_frames:
        out.append("")
        out.append("Each system on the same frames (macro F1 over learned objects; with 'unknown' as a class too):")
        rows = [[s.label, _f(s.macro_f1), _f(s.macro_f1_with_unknown), _f(s.accuracy)]
                for s in (ev.systems[name] for name in SYSTEMS)]
        out.extend(_table(["system", "macro F1", "incl. unknown", "accuracy"], rows))
        out.append("")
        out.append("Fused confusion matrix (frames; rows = what was held, columns = what the skill answered):")
        out.extend(format_confusion(fused))
        out.append("")
        out.append("Per object (fused):")
        flagged = False
        prows = []
        for c in fused.classes:
            sc = fused.per_class[c]
            p = _f(sc.precision) + ("*" if sc.precision_undefined else "")
            r = _f(sc.recall) + ("*" if sc.recall_undefined else "")
            f1 = _f(sc.f1) + ("*" if sc.f1_undefined else "")
            flagged |= sc.precision_undefined or sc.recall_undefined
            prows.append([c, p, r, f1, str(sc.support), str(sc.predicted)])
        out.extend(_table(["object", "precision", "recall", "F1", "shown", "answered"], prows))
        if flagged:
            out.append("  * 0/0 (never answered, or never shown), counted as 0; an F1 marked * is not in macro F1.")

    lat = ev.latency
    out.append("")
    if lat.intervals:
        src = "the first correct published answer"
        if lat.from_fused:
            src += f" (the fused decision in {lat.from_fused} interval{'s' if lat.from_fused != 1 else ''} where "
            src += "nothing was published)"
        out.extend(_wrap(f"Latency, from the start of each recognise interval of a learned object to {src}:"))
        answered = lat.intervals - lat.never
        out.append(f"  mean {_s(lat.mean)}, median {_s(lat.median)}, max {_s(lat.max)} over {answered} of "
                   f"{lat.intervals} intervals; never correct in {lat.never}.")
        timed = [iv for iv in ev.intervals if iv.timed]
        lrows = [[f"{iv.start:.2f}", iv.true, "never" if iv.latency is None else f"{iv.latency:.2f}",
                  iv.source or "", ", ".join(iv.published) or "-"] for iv in timed[:MAX_INTERVAL_ROWS]]
        out.extend(_table(["start (s)", "object", "latency (s)", "timed on", "published"], lrows))
        if len(timed) > MAX_INTERVAL_ROWS:
            out.append(f"  ... {len(timed) - MAX_INTERVAL_ROWS} more in evaluation.json")
    else:
        out.append("Latency: no recognise interval of a learned object to time.")

    notes = ev.notes[1:] if not ev.scored_frames else ev.notes
    if notes:
        out.append("")
        out.append("Notes:")
        for n in notes:
            out.extend(textwrap.wrap(n, width=WIDTH, initial_indent="  - ", subsequent_indent="    "))
    out.append("")
    if report_dir is None:
        out.append("No report directory was given, so no report files were written.")
    else:
        out.append(f"Report files in {report_dir}: {', '.join(REPORT_FILES)}")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------------------------
# Files


def write_report(evaluation: Evaluation, timeline: Timeline, report_dir: Path) -> list[Path]:
    """Write :data:`REPORT_FILES` into ``report_dir`` (created if needed); returns their paths in that order."""
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    paths = [report_dir / name for name in REPORT_FILES]
    timeline.save_json(paths[0])
    paths[1].write_text(json.dumps(evaluation.to_dict(), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    plot_confusions(evaluation, paths[2])
    plot_timeline(evaluation, timeline, paths[3])
    return paths


def _figure(**kw):
    """A matplotlib Figure drawn with Agg, without pyplot (no global state, no display)."""
    from matplotlib.figure import Figure

    return Figure(**kw)


def plot_confusions(evaluation: Evaluation, path: Path) -> Path:
    """Every system's confusion matrix as a 2x2 grid: colour = share of the row, numbers = frame counts."""
    n = len(evaluation.classes)
    side = max(4.0, 1.5 + 0.55 * n)
    fig = _figure(figsize=(2 * side + 1.0, 2 * side))
    axes = fig.subplots(2, 2, squeeze=False)
    for ax, name in zip(axes.flat, SYSTEMS, strict=True):
        _confusion_axes(ax, evaluation.systems[name])
    fig.suptitle(f"Confusion matrices over {evaluation.scored_frames} recognise frames "
                 "(colour: share of the row = recall; numbers: frames)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=100)
    return path


def _confusion_axes(ax, scores: SystemScores) -> None:
    import numpy as np

    m = np.asarray(scores.matrix, dtype=float).reshape(len(scores.classes), len(scores.classes))
    rows = m.sum(axis=1, keepdims=True)
    share = np.divide(m, rows, out=np.zeros_like(m), where=rows > 0)
    ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0)
    k = len(scores.classes)
    ax.set_xticks(range(k), scores.classes, rotation=35, ha="right")
    ax.set_yticks(range(k), scores.classes)
    ax.set_xlabel("answer")
    ax.set_ylabel("true object")
    for i in range(k):
        for j in range(k):
            colour = "white" if share[i, j] > 0.55 else "black"
            ax.text(j, i, str(int(m[i, j])), ha="center", va="center", color=colour, fontsize=10)
    ax.set_title(f"{scores.label}: macro F1 = {_f(scores.macro_f1)}", fontsize=10)


_T = TypeVar("_T")


def _runs(values: Sequence[_T]) -> list[tuple[int, int, _T]]:
    """(first index, last index, value) of every run of equal consecutive values."""
    out: list[tuple[int, int, _T]] = []
    for i, v in enumerate(values):
        if out and out[-1][2] == v:
            out[-1] = (out[-1][0], i, v)
        else:
            out.append((i, i, v))
    return out


def plot_timeline(evaluation: Evaluation, timeline: Timeline, path: Path) -> Path:
    """Frame by frame: true class (grey band), fused answer (green right / red wrong / blue not scored; no
    decision counts as unknown on scored frames and is not drawn elsewhere),
    published answers (stars), learn intervals shaded; below, the true gesture and the skill's mode."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    recs = timeline.records
    frames = classify_frames(timeline, name_map=evaluation.name_map)
    t = [r.t for r in recs]
    dt = (t[-1] - t[0]) / (len(t) - 1) if len(t) > 1 and t[-1] > t[0] else 1 / 30
    ends = [*t[1:], t[-1] + dt] if t else []
    span = (ends[-1] - t[0]) if t else 1.0

    rows = list(evaluation.classes)
    for f in frames:
        for label in (f.predicted["fused"], f.published):
            if label is not None and label not in rows:
                rows.insert(len(rows) - 1, label)
    y = {c: i for i, c in enumerate(reversed(rows))}

    fig = _figure(figsize=(12, 2.2 + 0.45 * len(rows)))
    ax, axg = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [max(2, len(rows)), 1.3]})
    has_truth = any(r.truth_gesture is not None for r in recs)
    learn_flags = [r.truth_gesture == "learn" for r in recs] if has_truth else [r.mode == "learn" for r in recs]
    for a, b, on in _runs(learn_flags):
        if on:
            for axis in (ax, axg):
                axis.axvspan(t[a], ends[b], color=GESTURE_COLOURS["learn"], alpha=0.15, lw=0)
    for a, b, name in _runs([r.learning for r in recs]):
        if name is not None:
            cls = evaluation.name_map.get(str(name), str(name))
            label = str(name) if cls == name else f"{name} = {cls}"
            ax.text(t[a] + 0.005 * span, len(rows) - 0.1, f"learning {label}\n({recs[b].views} views)", fontsize=8,
                    va="top", ha="left", color="#a06000")

    # truth: a wide grey band on the true class's row, labelled where the true class hides what was held
    for a, b, key in _runs([(f.true, f.truth_object) for f in frames]):
        true, obj = key
        if true is None:
            continue
        ax.broken_barh([(t[a], ends[b] - t[a])], (y[true] - 0.4, 0.8), color="#cccccc", lw=0)
        if true == UNKNOWN and frames[a].scored:
            ax.text(t[a], y[true] + 0.42, "empty hand" if obj is None else f"{obj} (not learned)", fontsize=7,
                    va="bottom", ha="left", color="#555555")
    # fused answer: a thin band coloured by correctness on scored frames
    def state(f) -> str:
        if not f.scored:
            return "#6a8caf"
        return "#2e9e44" if f.predicted["fused"] == f.true else "#d62728"

    drawn = [None if (r.fused is None and not f.scored) else (f.predicted["fused"], state(f))
             for r, f in zip(recs, frames, strict=True)]
    for a, b, answer in _runs(drawn):
        if answer is None:  # no decision outside the scored frames: nothing to draw
            continue
        label, colour = answer
        ax.broken_barh([(t[a], ends[b] - t[a])], (y[label] - 0.15, 0.3), color=colour, lw=0)
    pub = [(f.t, y[f.published]) for f in frames if f.published is not None]
    if pub:
        ax.scatter([p[0] for p in pub], [p[1] for p in pub], marker="*", s=160, color="gold", edgecolor="black",
                   zorder=5, linewidths=0.8)
    ax.set_yticks(range(len(rows)), list(reversed(rows)))
    ax.set_ylim(-0.6, len(rows) + 0.1)  # room at the top for the learning labels
    ax.set_ylabel("object")
    if evaluation.scored_frames:
        title = (f"Session timeline: fused macro F1 = {_f(evaluation.fused.macro_f1)} over "
                 f"{evaluation.scored_frames} recognise frames")
    else:
        title = f"Session timeline (nothing scored: {evaluation.notes[0] if evaluation.notes else 'no truth'})"
    ax.set_title(title, fontsize=11)
    ax.grid(axis="x", alpha=0.3)
    handles = [
        Patch(color="#cccccc", label="truth (true class)"),
        Patch(color="#2e9e44", label="fused answer, right"),
        Patch(color="#d62728", label="fused answer, wrong"),
        Patch(color="#6a8caf", label="fused answer, not scored"),
        Line2D([], [], marker="*", ls="", color="gold", markeredgecolor="black", markersize=12,
               label="published answer"),
        Patch(color=GESTURE_COLOURS["learn"], alpha=0.3, label="learn interval"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False)

    lanes: list[tuple[str, list[str | None]]] = [("skill mode", [r.mode for r in recs])]
    if has_truth:
        lanes.insert(0, ("true gesture", [r.truth_gesture for r in recs]))
    for k, (_, values) in enumerate(lanes):
        for a, b, g in _runs(values):
            if g is not None:
                axg.broken_barh([(t[a], ends[b] - t[a])], (len(lanes) - 1 - k - 0.35, 0.7),
                                color=GESTURE_COLOURS[str(g)], lw=0)
    axg.set_yticks(range(len(lanes)), [name for name, _ in reversed(lanes)])
    axg.set_ylim(-0.6, len(lanes) - 0.4)
    axg.set_xlabel("time since session start (s)")
    axg.legend(handles=[Patch(color=c, label=g) for g, c in GESTURE_COLOURS.items()], loc="upper left",
               bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False, title="gesture", title_fontsize=8)
    if t:
        ax.set_xlim(t[0], ends[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path
