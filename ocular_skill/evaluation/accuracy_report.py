"""What one ``ocular bench accuracy`` run measured, and its output: the JSON, the text report and the plots."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ocular_skill.evaluation.datasets.samples import Skipped
from ocular_skill.types import UNKNOWN


# --------------------------------------------------------------------------------------------------- report
def _line_order(s: Skipped) -> tuple[str, int]:
    """Where a skipped row is, as (file, line) for sorting (line 0 when ``where`` has no line number)."""
    path, _, line = s.where.rpartition(":")
    return (path, int(line)) if path and line.isdigit() else (s.where, 0)


@dataclass
class AccuracyReport:
    """Everything one ``ocular bench accuracy`` run measured (:meth:`to_json` is the issue's JSON)."""

    dataset: str
    root: str
    protocol: str
    window: int
    foreground: str
    results: list[dict[str, Any]]
    skipped: list[Skipped]
    clipped: int
    n_samples: int
    objects: list[str]
    has_depth: bool
    config: dict[str, Any]
    calibrations: dict[int, list[dict[str, Any]]]
    describe_seconds: float
    no_queries: dict[int, str] = field(default_factory=dict)
    """Views settings that left no view to query, with the reason (their figures are all None)."""
    columns: dict[str, Any] = field(default_factory=dict)
    """What the samples carry (:meth:`Dataset.columns <ocular_skill.evaluation.datasets.samples.Dataset.columns>`:
    how many have a mask, a box, depth; the ignored columns); {}: not known."""

    def __post_init__(self) -> None:
        self.skipped = sorted(self.skipped, key=_line_order)  # read- and describe-time skips: one list in file order

    def to_json(self) -> dict[str, Any]:
        return {
            "dataset": self.dataset,
            "root": self.root,
            "protocol": self.protocol,
            "window": self.window,
            "foreground": self.foreground,
            "samples": self.n_samples,
            "objects": self.objects,
            "has_depth": self.has_depth,
            "skipped": [{"where": s.where, "reason": s.reason} for s in self.skipped],
            "clipped": self.clipped,
            "columns": self.columns,
            "config": self.config,
            "results": self.results,
            "calibration": {str(k): v for k, v in self.calibrations.items()},
            "no_queries": {str(k): v for k, v in self.no_queries.items()},
        }



# --------------------------------------------------------------------------------------------------- output
def _f(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _column_lines(report: AccuracyReport) -> list[str]:
    """How many samples had a mask, a box, depth, and the columns not used: a misspelled ``mask`` column shows
    as ``0 with a mask`` and ``ignored column(s): msk (did you mean 'mask'?)``, not only as worse figures."""
    c = report.columns
    if not c:
        return []
    n = report.n_samples
    line = f"  {c['with_mask']} of {n} with a mask, {c['with_box']} with a box, {c['with_depth']} with depth"
    if c["foreground_masked"]:
        line += f"; {c['foreground_masked']} masked by --foreground {report.foreground}"
    out = [line]
    if c["depth_without_intrinsics"]:
        out.append(f"  {c['depth_without_intrinsics']} with depth without fx, fy, cx, cy: no 3D")
    if c["ignored"]:
        out.append("  ignored column(s): " + ", ".join(
            i["column"] + (f" (did you mean '{i['did_you_mean']}'?)" if i["did_you_mean"] else "")
            for i in c["ignored"]))
    return out


def format_report(report: AccuracyReport) -> str:
    """The report as text: what was read, the skipped rows, one table per number of views, per-object F1."""
    lines = [
        f"ocular bench accuracy: {report.dataset} ({report.root}), protocol {report.protocol}, "
        f"vote window {report.window}",
        f"{report.n_samples} samples of {len(report.objects)} objects, {'with' if report.has_depth else 'no'} "
        f"depth; {len(report.skipped)} rows skipped, {report.clipped} boxes clipped to the image"
        + ("" if report.has_depth else "; fused = 2d (no 3D without depth)"),
    ]
    lines += _column_lines(report)
    for s in report.skipped[:20]:
        lines.append(f"  skipped {s}")
    if len(report.skipped) > 20:
        lines.append(f"  ... and {len(report.skipped) - 20} more (all in --json)")
    open_set = report.protocol == "open" or any(r.get("unseen_unknown") is not None for r in report.results)
    for n in sorted({r["views"] for r in report.results}):
        rows = [r for r in report.results if r["views"] == n]
        lines.append("")
        if n in report.no_queries:
            lines.append(f"{n} learned view(s) per object: no views left to query ({report.no_queries[n]}); "
                         "nothing measured")
            continue
        lines.append(f"{n} learned view(s) per object, {rows[0]['n_queries']} queries:")
        head = "  modality  macro F1  incl. unknown  top-1  unknown"
        if open_set:
            head += "  unseen->unknown  known rejected"
        lines.append(head + "  ms/query")
        for r in rows:
            line = (f"  {r['modality']:8s}  {_f(r['macro_f1']):>8s}  {_f(r['macro_f1_with_unknown']):>13s}  "
                    f"{_f(r['top1']):>5s}  {_f(r['unknown_rate']):>7s}")
            if open_set:
                line += f"  {_f(r['unseen_unknown']):>15s}  {_f(r['known_rejected']):>14s}"
            lines.append(line + f"  {_f(r['ms_per_query'], 1):>8s}")
            spread = r.get("spread") or {}
            if spread.get("macro_f1"):
                sp = spread["macro_f1"]
                extra = ""
                if spread.get("unseen_unknown"):
                    u, k = spread["unseen_unknown"], spread.get("known_rejected") or {}
                    extra = (f", unseen->unknown {u['mean']:.2f} +- {u['std']:.2f}, known rejected "
                             f"{_f(k.get('mean'))} +- {_f(k.get('std'))}")
                lines.append(f"            over {len(r['splits'])} splits: macro F1 {sp['mean']:.2f} +- "
                             f"{sp['std']:.2f} (min {sp['min']:.2f}){extra}")
    fused = [r for r in report.results if r["modality"] == "fused" and r["views"] not in report.no_queries]
    if fused:
        names = [x for x in fused[0]["labels"] if x != UNKNOWN]
        lines.append("")
        lines.append("Per object F1 (fused): " + ", ".join(f"{r['views']} view(s)" for r in fused))
        for name in names:
            vals = [r["per_object"].get(name, {}).get("f1") for r in fused]
            lines.append(f"  {name:14s} " + "  ".join(f"{_f(v):>5s}" for v in vals))
    return "\n".join(lines)


def write_plots(report: AccuracyReport, directory: Path) -> list[Path]:
    """Per number of views, every modality's confusion matrix (one PNG); and macro F1 against views."""
    from matplotlib.figure import Figure

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for n in sorted({r["views"] for r in report.results} - set(report.no_queries)):  # no queries: no matrix
        rows = [r for r in report.results if r["views"] == n]
        k = len(rows[0]["labels"])
        side = max(3.5, 1.2 + 0.35 * k)
        fig = Figure(figsize=(side * len(rows), side + 0.6))
        for ax, r in zip(fig.subplots(1, len(rows), squeeze=False)[0], rows, strict=True):
            m = np.asarray(r["confusion"], float)
            share = np.divide(m, m.sum(1, keepdims=True), out=np.zeros_like(m), where=m.sum(1, keepdims=True) > 0)
            ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
            ax.set_xticks(range(k), r["labels"], rotation=60, ha="right", fontsize=7)
            ax.set_yticks(range(k), r["labels"], fontsize=7)
            if k <= 12:
                for i in range(k):
                    for j in range(k):
                        ax.text(j, i, str(int(m[i, j])), ha="center", va="center", fontsize=7,
                                color="white" if share[i, j] > 0.55 else "black")
            ax.set_title(f"{r['modality']}: macro F1 {_f(r['macro_f1'])}", fontsize=9)
        fig.suptitle(f"{report.dataset}, {report.protocol}, {n} view(s): rows true, columns answered", fontsize=10)
        fig.tight_layout()
        path = directory / f"confusion_{report.protocol}_{n}views.png"
        fig.savefig(path, dpi=90)
        paths.append(path)
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for mod in dict.fromkeys(r["modality"] for r in report.results):
        pts = [(r["views"], r["macro_f1"]) for r in report.results
               if r["modality"] == mod and r["macro_f1"] is not None]
        if pts:
            ax.plot(*zip(*pts, strict=True), marker="o", label=mod)
    ax.set_xlabel("learned views per object")
    ax.set_ylabel("macro F1")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"{report.dataset}, {report.protocol}, window {report.window}")
    fig.tight_layout()
    path = directory / f"macro_f1_{report.protocol}.png"
    fig.savefig(path, dpi=90)
    paths.append(path)
    return paths
