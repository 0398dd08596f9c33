"""The end-of-session text and report files, on the hand-worked timeline of test_evaluation."""

from __future__ import annotations

import json
import re

from test_evaluation import NAMES, rec, worked_timeline

from ocular_skill.evaluation.report import REPORT_FILES, format_confusion, format_report, write_report
from ocular_skill.evaluation.scoring import evaluate
from ocular_skill.evaluation.timeline import Timeline

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_format_report_numbers(tmp_path) -> None:
    """Fused macro F1 = (0.4 + 2/3) / 2 = 0.533 and ORB-only 6/19 = 0.316 (worked out in test_evaluation)."""
    ev = evaluate(worked_timeline(), name_map=NAMES)
    text = format_report(ev, report_dir=tmp_path)
    lines = text.splitlines()
    assert re.findall(r"^macro F1 = .*$", text, flags=re.M) == ["macro F1 = 0.53"]
    orb = next(line for line in lines if line.strip().startswith("ORB only (2D)"))
    # macro F1 6/19; incl. unknown (12/19 + 0 + 0) / 3 = 0.21 (unknown never answered); accuracy 6/13
    assert orb.split()[3:] == ["0.32", "0.21", "0.46"]
    fused = next(line for line in lines if line.strip().startswith("fused (vote)"))
    assert fused.split()[2:] == ["0.53", "0.49", "0.46"]
    assert "The skill learned 2 objects: cup (named 'object_1' by the skill): 3 views" in " ".join(lines)
    assert "scored on 13 of 19 frames" in text
    assert "mean 0.38 s, median 0.38 s, max 0.50 s over 2 of 3 intervals; never correct in 1." in text
    assert str(tmp_path) in lines[-1]


def test_confusion_table_is_aligned() -> None:
    ev = evaluate(worked_timeline(), name_map=NAMES)
    table = format_confusion(ev.fused)
    assert [line.split() for line in table] == [
        ["true", "\\", "answer", "cup", "box", "unknown", "frames"],
        ["cup", "2", "0", "4", "6"],
        ["box", "1", "2", "0", "3"],
        ["unknown", "1", "1", "2", "4"],
    ]
    ends = {len(line) for line in table}
    assert len(ends) == 1  # right-aligned numbers: every row ends in the same column


def test_per_object_table_flags_zero_over_zero() -> None:
    tl = worked_timeline()
    for r in tl.records:  # the vote never answers box
        if r.fused == "object_2":
            r.fused = "object_1"
    text = format_report(evaluate(tl, name_map=NAMES), report_dir=None)
    box = next(line for line in text.splitlines() if line.strip().startswith("box ") and "*" in line)
    assert box.split()[1] == "0.00*"
    assert "0/0 (never answered, or never shown)" in text
    assert "no report files were written" in text


def test_report_without_ground_truth() -> None:
    tl = Timeline([rec(i, None, None, "object_1", mode="recognise", published="object_1" if i == 2 else None)
                   for i in range(4)], ["object_1"])
    text = format_report(evaluate(tl), report_dir=None)
    assert "Nothing was scored: the session has no ground truth" in text
    assert "macro F1 = n/a" in text.splitlines()
    assert "It published 1 answer: object_1 x1." in " ".join(text.splitlines())


def test_write_report_files(tmp_path) -> None:
    tl = worked_timeline()
    ev = evaluate(tl, name_map=NAMES)
    out = tmp_path / "report" / "run1"
    paths = write_report(ev, tl, out)
    assert paths == [out / name for name in REPORT_FILES]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 0, p
    for name in ("confusion.png", "timeline.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert Timeline.load_json(out / "timeline.json") == tl
    saved = json.loads((out / "evaluation.json").read_text())
    assert saved["systems"]["fused"]["matrix"] == [[2, 0, 4], [1, 2, 0], [1, 1, 2]]
    assert abs(saved["systems"]["fused"]["macro_f1"] - (0.4 + 2 / 3) / 2) < 1e-12
    assert saved["name_map"] == NAMES


def test_write_report_empty_and_truthless_timelines(tmp_path) -> None:
    for k, tl in enumerate([Timeline(), Timeline([rec(i, None, None, mode="learn") for i in range(3)], [])]):
        paths = write_report(evaluate(tl), tl, tmp_path / str(k))
        assert all(p.is_file() for p in paths)
        assert (tmp_path / str(k) / "timeline.png").read_bytes()[:8] == PNG_MAGIC
