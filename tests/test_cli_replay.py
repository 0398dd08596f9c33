"""End to end: `ocular demo`, `ocular synth` + `ocular replay` on bags the writer made and on real data."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ocular_skill.bag.reader import bag_info
from ocular_skill.cli import main
from ocular_skill.evaluation.datasets.realbag import build_real_bag
from ocular_skill.evaluation.timeline import Timeline

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> tuple[str, Path]:
    """The README's first command on the built-in default session (3 objects, 5 views each; about a minute)."""
    import contextlib
    import io

    report = tmp_path_factory.mktemp("demo") / "report"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["demo", "--report", str(report), "--quiet"])
    assert code == 0
    return out.getvalue(), report


def test_demo_learns_every_object_and_prints_a_truthful_report(demo_run):
    text, report = demo_run
    evaluation = json.loads((report / "evaluation.json").read_text())
    learned = [o["truth_object"] for o in evaluation["learning"]]
    assert learned == ["red_box", "striped_can", "blue_ball"]
    assert all(o["views"] == 5 for o in evaluation["learning"])
    fused = evaluation["systems"]["fused"]["macro_f1"]
    printed = float(re.search(r"^macro F1 = ([0-9.]+)$", text, re.M).group(1))
    assert printed == pytest.approx(fused, abs=0.005)
    for name in ("timeline.json", "evaluation.json", "confusion.png", "timeline.png"):
        assert (report / name).stat().st_size > 0
    assert "learning started" in text and "answer:" in text


def test_demo_recognises_the_synthetic_session(demo_run):
    """The issue's bar: macro F1 >= 0.9 of the fused answer on the synthetic session."""
    _, report = demo_run
    evaluation = json.loads((report / "evaluation.json").read_text())
    assert evaluation["systems"]["fused"]["macro_f1"] >= 0.9


def test_synth_then_replay_a_bag_made_by_the_writer(tmp_path, capsys):
    bag = tmp_path / "session.mcap"
    assert main(["synth", str(bag), "--objects", "1", "--views", "2", "--seed", "3"]) == 0
    info = bag_info(bag)
    assert info["has_truth"] and info["duration"] > 10
    report = tmp_path / "report"
    store = tmp_path / "store"
    config = tmp_path / "two_views.yaml"
    # the session's learn stretch has room for 2 views; with a single learned object the ratio tests between
    # objects are void, so the empty hand and the unknown mug are rejected only by the 3D cue's open-set limit
    # (documented in match3d.py, off by default)
    config.write_text("learning:\n  views: 2\nmatching:\n  shape_max_distance: 0.18\n  shape_min_score: 0.35\n")
    capsys.readouterr()
    assert main(["replay", str(bag), "--config", str(config), "--store", str(store), "--report", str(report),
                 "--labels", "my_box", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "learned 'my_box' with 2 views" in out
    assert (store / "my_box.npz").exists()
    timeline = Timeline.load_json(report / "timeline.json")
    assert timeline.learned == ["my_box"]
    evaluation = json.loads((report / "evaluation.json").read_text())
    assert [o["truth_object"] for o in evaluation["learning"]] == ["red_box"]
    assert evaluation["systems"]["fused"]["macro_f1"] >= 0.9  # answers scored against the bag's ground truth
    assert main(["replay", str(bag), "--labels", "../escape", "--quiet"]) == 2
    assert "--labels" in capsys.readouterr().err


def test_replay_errors_name_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a bag at all")
    assert main(["replay", str(bad), "--quiet"]) == 2
    assert "bad.mcap" in capsys.readouterr().err


@pytest.mark.shared_data
def test_replay_a_bag_built_from_real_data(tmp_path, shared_data, capsys):
    """Real UTKinect joints (a push) + real Kinect depth/colour frames: the push starts a learning cycle."""
    bag = build_real_bag(tmp_path / "real.mcap", shared_data.path())
    report = tmp_path / "report"
    assert main(["replay", str(bag), "--store", str(tmp_path / "store"), "--report", str(report), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "Replayed" in out
    timeline = Timeline.load_json(report / "timeline.json")
    assert any(r.mode == "learn" for r in timeline.records)
