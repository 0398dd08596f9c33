"""``ocular bench accuracy``: dataset readers (rows clipped or skipped, never fatal), protocols, scoring, the CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from ocular_skill import cli
from ocular_skill.config import ColourConfig, OcularConfig
from ocular_skill.evaluation import accuracy as acc
from ocular_skill.evaluation.accuracy_describe import default_cache
from ocular_skill.evaluation.accuracy_scoring import score
from ocular_skill.evaluation.accuracy_splits import make_splits
from ocular_skill.evaluation.datasets import core50, lmo
from ocular_skill.evaluation.datasets.manifest import open_dataset, read_generic
from ocular_skill.evaluation.datasets.samples import clip_box, load_sample
from ocular_skill.perception.foreground import foreground_mask
from ocular_skill.types import UNKNOWN

# ---------------------------------------------------------------------------------------------- test data
COLOURS = {"red": (200, 30, 30), "green": (30, 180, 40), "blue": (40, 60, 210), "yellow": (220, 200, 30)}


def _object_image(rgb: tuple[int, int, int], k: int, size: int = 96) -> np.ndarray:
    """A textured patch of one colour on grey, turned a little with ``k`` (a different 'view')."""
    rng = np.random.default_rng(k)
    im = np.full((size, size, 3), 110, np.uint8)
    patch = np.clip(np.array(rgb) + rng.normal(0, 18, (size // 2, size // 2, 3)), 0, 255).astype(np.uint8)
    for _ in range(12):
        x, y = rng.integers(0, size // 2 - 8, 2)
        cv2.rectangle(patch, (int(x), int(y)), (int(x) + 6, int(y) + 6), (255, 255, 255), -1)
    centre = (size // 2, size // 2)
    rot = cv2.getRotationMatrix2D((size // 4, size // 4), 15.0 * k, 1.0)
    turned = cv2.warpAffine(patch, rot, (size // 2, size // 2), borderMode=cv2.BORDER_REFLECT)
    im[centre[1] - size // 4 : centre[1] + size // 4, centre[0] - size // 4 : centre[0] + size // 4] = turned
    return im


def _write(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _generic(root: Path, *, views: int = 4, sessions: tuple[str, ...] = ("s1",), bad_rows: bool = True) -> Path:
    """A generic MANIFEST.csv dataset of coloured objects; with ``bad_rows`` also one row of each bad kind."""
    rows = ["object,session,view,rgb,mask,bbox"]
    for name, colour in COLOURS.items():
        for s in sessions:
            for k in range(views):
                rel = f"{name}/{s}_{k}.png"
                _write(root / rel, _object_image(colour, k + 7 * sessions.index(s)))
                rows.append(f"{name},{s},{k},{rel},,")
    if bad_rows:
        _write(root / "red/off.png", _object_image(COLOURS["red"], 9))
        rows += [
            "red,s1,x,red/s1_0.png,,",  # bad view number
            "red,s1,5,red/missing.png,,",  # missing file
            "red,s1,6,red/off.png,,-10 -5 60 70",  # partly off the image: clipped
            "red,s1,7,red/off.png,,200 200 300 300",  # wholly off: skipped
        ]
    (root / "MANIFEST.csv").write_text("\n".join(rows) + "\n")
    return root


# ------------------------------------------------------------------------------------------------ readers
def test_clip_box() -> None:
    assert clip_box([-1, 4, 100, 80], 96, 96) == ((0, 4, 96, 80), True)
    assert clip_box([2, 3, 50, 60], 96, 96) == ((2, 3, 50, 60), False)
    with pytest.raises(ValueError, match="keeps less than"):
        clip_box([200, 200, 300, 300], 96, 96)
    with pytest.raises(ValueError, match="empty or inverted"):
        clip_box([50, 10, 20, 40], 96, 96)
    with pytest.raises(ValueError, match="4 finite numbers"):
        clip_box([1, 2, float("nan"), 4], 96, 96)


def test_generic_manifest_skips_bad_rows_with_file_and_line(tmp_path) -> None:
    ds = open_dataset(_generic(tmp_path))
    assert ds.kind == "manifest" and ds.objects == sorted(COLOURS)
    assert len(ds.samples) == 4 * 4 + 1 and ds.clipped == 1
    reasons = {s.where.rsplit(":", 1)[1]: s.reason for s in ds.skipped}
    manifest = str(tmp_path / "MANIFEST.csv")
    assert all(s.where.startswith(manifest + ":") for s in ds.skipped)
    assert set(reasons) == {"18", "19", "21"}
    assert reasons["18"] == "column 'view': 'x' is not an integer"
    assert "does not exist" in reasons["19"]
    assert "keeps less than" in reasons["21"]
    clipped = next(s for s in ds.samples if s.clipped)
    assert clipped.box == (0, 0, 60, 70)
    assert load_sample(clipped, OcularConfig().roi).crop.shape[:2] == (149, 128)  # 70x60 upscaled to 128 px
    (tmp_path / "MANIFEST.csv").write_text("object,view,rgb\nred,1,a.png\n")
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:1: missing column\(s\) session"):
        read_generic(tmp_path)


def test_skipped_rows_name_the_column_and_value_or_the_missing_fields(tmp_path) -> None:
    """A bad number names its column and value; a row shorter than the header says how many fields it has and
    which required column it lacks (one lacking only optional columns is read, them empty). Every reader."""
    _write(tmp_path / "a.png", _object_image(COLOURS["red"], 0))
    (tmp_path / "MANIFEST.csv").write_text(
        "object,session,view,rgb,mask,bbox\n"
        "red,s1,0,a.png,,\n"
        "red,s1,,a.png,,\n"  # empty view
        "red,s1\n"  # short: no view, no rgb
        "red,s1,3,a.png\n"  # short, but only of optional columns: read
        "red,s1,4,a.png,,1 2 x 4\n"
    )
    ds = read_generic(tmp_path)
    assert [s.view for s in ds.samples] == [0, 3]
    reasons = {s.where.rsplit(":", 1)[1]: s.reason for s in ds.skipped}
    assert reasons == {"3": "column 'view': '' is not an integer",
                       "4": "the row has 2 field(s), the header 6: no column 'view', 'rgb'",
                       "6": "column 'bbox': '1 2 x 4' is not 4 numbers x0 y0 x1 y1"}
    head = "object,view,rgb_path,mask_path,view_azimuth_deg_objframe,visib_fract\n"
    (tmp_path / "MANIFEST.csv").write_text(head + "ape,8,a.png,a.png,ten,0.9\n" "ape,9,a.png\n")
    assert [str(s).split(":", 1)[1] for s in lmo.read_dataset(tmp_path).skipped] == [
        "2: column 'view_azimuth_deg_objframe': 'ten' is not a number",
        "3: the row has 3 field(s), the header 6: no column 'mask_path', 'view_azimuth_deg_objframe', 'visib_fract'"]
    with pytest.raises(ValueError, match=r"MANIFEST\.csv:2: bad row \(column 'view_azimuth_deg_objframe': 'ten'"):
        lmo.read_manifest(tmp_path)
    (tmp_path / "objects.csv").write_text("object_id,name,category_id,category\n1,plug,1,plug_adapter\n")
    head = "path,session,object,frame,width,height,modality,bbox350_xmin,bbox350_ymin,bbox350_xmax,bbox350_ymax\n"
    (tmp_path / "MANIFEST.csv").write_text(head + "a.png,1,1,x,350,350,color,0,0,90,90\n" "a.png,1,1,0,350,350\n"
                                           "a.png,1,1,0,350,350,color,0,0\n" "a.png,1,1,0,350,350,depth\n")
    assert [s.reason for s in core50.read_dataset(tmp_path).skipped] == [
        "column 'frame': 'x' is not an integer", "the row has 6 field(s), the header 11: no column 'modality'",
        "the row has 9 field(s), the header 11: no column 'bbox350_xmax', 'bbox350_ymax'"]  # depth rows: not used


def test_generic_depth_gives_3d_points(tmp_path) -> None:
    """A flat square 1 m away in 16-bit millimetres: with intrinsics the sample gets 3D points (voxel-downsampled),
    without them none."""
    size = 96
    _write(tmp_path / "o.png", _object_image(COLOURS["red"], 0, size))
    depth = np.zeros((size, size), np.uint16)
    depth[24:72, 24:72] = 1000
    depth[0:10, :] = 2500  # background, outside the box around the centre's depth
    cv2.imwrite(str(tmp_path / "o_d.png"), depth)
    (tmp_path / "MANIFEST.csv").write_text(
        "object,session,view,rgb,depth,depth_scale,fx,fy,cx,cy\n"
        "red,s,0,o.png,o_d.png,0.001,500,500,48,48\n"
        "red,s,1,o.png,o_d.png,,,,,\n"
        "red,s,2,o.png,o_d.png,0.001,500,,48,48\n"
    )
    ds = read_generic(tmp_path)
    assert len(ds.samples) == 2 and "given together" in ds.skipped[0].reason
    loaded = load_sample(ds.samples[0], OcularConfig().roi)
    assert loaded.points is not None and loaded.n_points_raw == 48 * 48
    assert np.allclose(loaded.points[:, 2], 1.0, atol=1e-3)
    assert loaded.mask is not None and loaded.mask.max() == 255  # the depth band became the mask
    assert load_sample(ds.samples[1], OcularConfig().roi).points is None


def test_core50_box_starting_at_minus_one_is_clipped_not_fatal(tmp_path) -> None:
    """Real CORe50 tracker boxes run off the 350x350 frame: clipped; a box with nothing inside and an unknown
    object are skipped with their lines; the strict reader keeps reading too."""
    (tmp_path / "objects.csv").write_text("object_id,name,category_id,category\n1,plug,1,plug_adapter\n")
    frame = np.zeros((350, 350, 3), np.uint8)
    frame[100:200, 0:90] = (200, 40, 40)
    _write(tmp_path / "objects/01/01/C_01_01_000.png", frame)
    head = ("path,session,object,frame,has_depth,width,height,source_repo,source_path,source_commit,modality,"
            "has_color,png_mode,orig_format,bbox350_xmin,bbox350_ymin,bbox350_xmax,bbox350_ymax,duplicates\n")
    row = "objects/01/01/C_01_01_000.png,{s},{o},0,0,350,350,r,p,c,color,1,RGB,PNG,{box},\n"
    (tmp_path / "MANIFEST.csv").write_text(
        head + row.format(s=1, o=1, box="-1,90,126,217") + row.format(s=2, o=1, box="400,400,500,500")
        + row.format(s=3, o=9, box="0,0,100,100")
    )
    ds = core50.read_dataset(tmp_path)
    assert [s.box for s in ds.samples] == [(0, 90, 126, 217)] and ds.clipped == 1
    assert [s.where.rsplit(":", 1)[1] for s in ds.skipped] == ["3", "4"]
    assert "keeps less than" in ds.skipped[0].reason and "not in objects.csv" in ds.skipped[1].reason
    (tmp_path / "MANIFEST.csv").write_text(head + row.format(s=1, o=1, box="-1,90,126,217"))
    (frame_row,) = core50.read_manifest(tmp_path)
    assert frame_row.box == (0, 90, 126, 217)
    assert core50.load_crop(frame_row).shape == (127, 126, 3)
    assert open_dataset(tmp_path).kind == "core50"


def test_lmo_dataset_skips_rows_instead_of_aborting(tmp_path) -> None:
    head = "object,view,rgb_path,mask_path,view_azimuth_deg_objframe,visib_fract\n"
    _write(tmp_path / "ape/rgb/8.png", _object_image(COLOURS["green"], 0))
    (tmp_path / "ape/mask").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "ape/mask/8.png"), np.full((96, 96), 255, np.uint8))
    (tmp_path / "MANIFEST.csv").write_text(head + "ape,8,ape/rgb/8.png,ape/mask/8.png,10.0,0.9\n"
                                           "ape,x,ape/rgb/8.png,ape/mask/8.png,20.0,0.9\n"
                                           "ape,9,ape/rgb/9.png,ape/mask/9.png,20.0,0.9\n")
    ds = lmo.read_dataset(tmp_path)
    assert len(ds.samples) == 1 and ds.samples[0].order == 10.0
    assert [s.where.rsplit(":", 1)[1] for s in ds.skipped] == ["3", "4"]
    assert open_dataset(tmp_path).kind == "lmo"


# ---------------------------------------------------------------------------------------- protocols, score
def test_protocol_splits(tmp_path) -> None:
    ds = open_dataset(_generic(tmp_path, views=4, sessions=("s1", "s2"), bad_rows=False))
    usable = dict.fromkeys(range(len(ds.samples)))
    (same,) = make_splits(ds, usable, "same", 2)
    assert all(len(v) == 2 for v in same.learn.values()) and len(same.queries) == 4 * (8 - 2)
    assert not set(same.queries) & {i for v in same.learn.values() for i in v}
    cross = make_splits(ds, usable, "cross", 1)
    assert len(cross) == 2  # two sessions: each learns from one, queries the other
    for split in cross:
        for name, idx in split.learn.items():
            learned_session = ds.samples[idx[0]].session
            assert all(ds.samples[q].session != learned_session for q in split.queries if ds.samples[q].object == name)
    opened = make_splits(ds, usable, "open", 2, unseen=1, splits=3, seed=4)
    assert len(opened) == 3 and all(len(s.unseen) == 1 and len(s.learn) == 3 for s in opened)
    assert opened == make_splits(ds, usable, "open", 2, unseen=1, splits=3, seed=4)  # seeded
    for s in opened:
        (hidden,) = s.unseen
        assert sum(ds.samples[q].object == hidden for q in s.queries) == 8  # every view of the unseen object
    # the splits leave out different objects, all C(4, 2) = 6 sets when more are asked for
    for n, want in ((5, 5), (6, 6), (20, 6)):
        hidden_sets = [s.unseen for s in make_splits(ds, usable, "open", 2, unseen=2, splits=n, seed=0)]
        assert len(hidden_sets) == len(set(hidden_sets)) == want
    with pytest.raises(ValueError, match="unseen < objects"):
        make_splits(ds, usable, "open", 2, unseen=4)
    with pytest.raises(ValueError, match="protocol"):
        make_splits(ds, usable, "weird", 2)


def test_score_by_hand() -> None:
    true = ["a", "a", "b", "b", UNKNOWN, UNKNOWN]
    pred = ["a", UNKNOWN, "b", "a", UNKNOWN, "b"]
    top1 = ["a", "b", "b", "a", "a", "b"]
    s = score(true, pred, top1, ["a", "b"])
    assert s["labels"] == ["a", "b", UNKNOWN]
    assert s["confusion"] == [[1, 0, 1], [1, 1, 0], [0, 1, 1]]
    # a: tp 1, support 2, predicted 2 -> F1 0.5; b: tp 1, support 2, predicted 2 -> 0.5; unknown: 1, 2, 2 -> 0.5
    assert s["macro_f1"] == pytest.approx(0.5) and s["macro_f1_with_unknown"] == pytest.approx(0.5)
    assert s["top1"] == pytest.approx(0.5)  # known queries: a->a right, a->b wrong, b->b right, b->a wrong
    assert s["unknown_rate"] == pytest.approx(2 / 6)
    assert s["known_rejected"] == pytest.approx(1 / 4) and s["unseen_unknown"] == pytest.approx(1 / 2)
    assert s["per_object"]["a"]["precision"] == pytest.approx(0.5)
    # nothing to count is None, as the rates are, not a fabricated 0: a never answered, b never true, no queries
    s = score(["a", "a"], [UNKNOWN, UNKNOWN], ["a", "a"], ["a", "b"])
    assert s["per_object"]["a"] == {"precision": None, "recall": 0.0, "f1": 0.0, "support": 2}
    assert s["per_object"]["b"] == {"precision": None, "recall": None, "f1": None, "support": 0}
    s = score([], [], [], ["a"])
    assert s["n_queries"] == 0 and s["macro_f1"] is None and s["top1"] is None
    assert all(v is None for k in s["labels"] for f, v in s["per_object"][k].items() if f != "support")


def test_foreground_removes_background_border_and_skin() -> None:
    """A saturated blue object in the centre, a skin-coloured 'hand' beside it, a textured background: the mask
    keeps most of the object and little of the rest."""
    rng = np.random.default_rng(0)
    crop = rng.integers(90, 140, (128, 128, 3), dtype=np.uint8)
    crop[40:88, 40:88] = (30, 60, 200)
    crop[60:100, 90:125] = (224, 172, 140)  # skin
    mask = foreground_mask(crop)
    assert mask is not None and mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 255}
    obj = mask[40:88, 40:88] > 0
    assert obj.mean() > 0.8
    assert (mask[60:100, 90:125] > 0).mean() < 0.1
    assert (mask[:6] > 0).mean() == 0 and (mask[:, :6] > 0).mean() == 0
    assert foreground_mask(crop, "none") is None
    centre = foreground_mask(crop, "centre")
    assert centre is not None and centre[64, 64] == 255 and centre[2, 2] == 0
    with pytest.raises(ValueError, match="method"):
        foreground_mask(crop, "magic")  # type: ignore[arg-type]
    flat = np.full((64, 64, 3), 100, np.uint8)
    assert foreground_mask(flat) is not None  # degenerate colour models: still a mask (the centre prior)


@pytest.mark.shared_data
def test_foreground_gives_one_crop_the_same_mask_whatever_opencv_drew_before(shared_data) -> None:
    """GrabCut's k-means start draws from OpenCV's global RNG: unseeded, a learned view and the synthetic
    sightings of it (or a cached and a fresh run) got different masks of the same crop (on these real CORe50
    crops 6 to 43 pixels; synthetic test crops converged whatever the start)."""
    core = open_dataset(shared_data.path("core50"))
    for i in (6, 8, 10, 11, 18):
        crop = load_sample(core.samples[i], OcularConfig().roi).crop
        first = foreground_mask(crop)
        assert first is not None
        for state in (1, 12345):
            cv2.setRNGSeed(state)  # OpenCV's global RNG wherever other code left it
            again = foreground_mask(crop)
            assert again is not None and np.array_equal(again, first), f"sample {i}"


# ------------------------------------------------------------------------------------------------- command
def test_bench_accuracy_command_writes_the_issue_json(tmp_path, capsys) -> None:
    root = _generic(tmp_path / "data", views=4)
    out = tmp_path / "acc.json"
    code = cli.main(["bench", "accuracy", "--dataset", str(root), "--views", "1,3", "--json", str(out),
                     "--plots", str(tmp_path / "plots"), "--cache", str(tmp_path / "cache"), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "3 rows skipped, 1 boxes clipped" in text and "MANIFEST.csv:19" in text
    data = json.loads(out.read_text())
    assert data["dataset"] == "data" and data["protocol"] == "same"
    assert {(r["views"], r["modality"]) for r in data["results"]} == {
        (n, m) for n in (1, 3) for m in ("orb", "colour", "2d", "fused")}
    for r in data["results"]:
        assert {"views", "modality", "macro_f1", "top1", "unknown_rate", "per_object", "confusion",
                "labels"} <= set(r)
        assert r["labels"][-1] == UNKNOWN and len(r["confusion"]) == len(r["labels"])
        assert set(r["per_object"]["red"]) >= {"precision", "recall", "f1"}
    three = {r["modality"]: r for r in data["results"] if r["views"] == 3}
    assert three["colour"]["top1"] >= 0.9  # four distinct colours: colour ranks nearly every query right
    assert three["fused"]["macro_f1"] >= three["orb"]["macro_f1"]
    assert data["calibration"]["3"][0]["weights"]  # 3 views: calibrated from held-out views
    one = data["calibration"]["1"][0]  # 1 view: from 8 synthetic sightings of each object's learned crop
    assert one["weights"] and one["n_sightings"] == 4 * 8 and one["n_held_out"] == 0
    assert data["calibration"]["3"][0]["n_sightings"] == 0  # objects with real held-out views get none
    assert any("sightings" in p.name for p in (tmp_path / "cache").iterdir())  # cached like the descriptors
    assert (tmp_path / "plots" / "confusion_same_3views.png").is_file()
    assert list((tmp_path / "cache").iterdir())  # descriptors cached
    code = cli.main(["bench", "accuracy", "--dataset", str(root), "--views", "3", "--protocol", "open",
                     "--unseen", "1", "--splits", "2", "--window", "2", "--cache", str(tmp_path / "cache"),
                     "--quiet", "--set", "vote.fusion=labels"])
    assert code == 0
    text = capsys.readouterr().out
    assert "unseen->unknown" in text and "over 2 splits" in text
    assert cli.main(["bench", "accuracy", "--dataset", str(tmp_path / "nowhere"), "--quiet"]) == 2
    assert cli.main(["bench", "accuracy", "--dataset", str(root), "--set", "vote.nothing=1", "--quiet"]) == 2
    assert "known key" in capsys.readouterr().err


def test_a_describe_time_skip_names_its_row_once_in_line_order(tmp_path, capsys) -> None:
    """A row read fine but not loadable (its mask another size than its image) is skipped with its file:line
    once, in the report and the JSON alike, listed in line order with the rows skipped while reading."""
    root = _generic(tmp_path / "data", views=4)
    cv2.imwrite(str(root / "small.png"), np.full((20, 30), 255, np.uint8))
    lines = (root / "MANIFEST.csv").read_text().splitlines()
    lines.insert(1, "red,s1,8,red/s1_0.png,small.png,")  # line 2: the read-time skips move to 19, 20, 22
    (root / "MANIFEST.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "acc.json"
    assert cli.main(["bench", "accuracy", "--dataset", str(root), "--views", "1", "--json", str(out), "--quiet",
                     "--no-cache"]) == 0
    text = capsys.readouterr().out
    where = f"{root / 'MANIFEST.csv'}:2"
    assert f"  skipped {where}: mask {root / 'small.png'} is 30x20, image is 96x96\n" in text
    assert text.count(where + ":") == 1
    skipped = json.loads(out.read_text())["skipped"]
    assert [s["where"].rsplit(":", 1)[1] for s in skipped] == ["2", "19", "20", "22"]
    assert skipped[0]["reason"] == f"mask {root / 'small.png'} is 30x20, image is 96x96"
    assert [line.split(".csv:")[1].split(":")[0] for line in text.splitlines() if "  skipped " in line] == [
        "2", "19", "20", "22"]


def test_bench_accuracy_says_when_no_views_are_left_to_query(tmp_path, capsys) -> None:
    """More learned views than an object has, or cross on one session: the report says there was nothing to
    query and why, prints no figures for it (no per-object F1 of 0.00) and the JSON has null, not 0."""
    root = _generic(tmp_path / "data", views=4, bad_rows=False)
    out = tmp_path / "acc.json"
    common = ["--dataset", str(root), "--cache", str(tmp_path / "cache"), "--foreground", "none", "--quiet"]
    assert cli.main(["bench", "accuracy", *common, "--views", "2,50", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert ("50 learned view(s) per object: no views left to query (each object has only 4 usable view(s), all "
            "learned with 50 per object)") in text
    assert "Per object F1 (fused): 2 view(s)\n" in text  # no column for 50 views
    rows = [line.split() for line in text.split("Per object F1 (fused): 2 view(s)\n")[1].splitlines()
            if line.startswith("  ")]
    assert rows and all(len(row) == 2 for row in rows)  # a name and the 2-view F1 (whatever the sightings made it)
    data = json.loads(out.read_text())
    assert data["no_queries"] == {"50": "each object has only 4 usable view(s), all learned with 50 per object"}
    empty = [r for r in data["results"] if r["views"] == 50]
    assert len(empty) == 4 and all(r["n_queries"] == 0 and r["macro_f1"] is None for r in empty)
    assert all(v[f] is None for r in empty for v in r["per_object"].values() for f in ("precision", "recall", "f1"))
    assert all(r["n_queries"] == 8 and r["macro_f1"] is not None for r in data["results"] if r["views"] == 2)
    assert cli.main(["bench", "accuracy", *common, "--views", "2", "--protocol", "cross"]) == 0
    text = capsys.readouterr().out
    assert "2 learned view(s) per object: no views left to query (every object was seen in one session only" in text
    assert "Per object F1" not in text and "macro F1" not in text


@pytest.mark.shared_data
def test_bench_accuracy_on_lmo_and_core50(shared_data, tmp_path) -> None:
    """Both shared datasets are read as they are (LM-O: 700 views of 8 objects; CORe50: 79 colour frames of 35
    objects, nothing skipped) and run end to end; LM-O with 5 views: fused 2D ranks at least 0.9 of the queries
    right (measured 0.95) and is not below colour alone; CORe50 with one view across sessions: the fusion beats
    ORB, its best cue, by at least 0.03 top-1, with the weights the sightings give (ORB above the configured 0.6),
    and ``colour.space: lab`` lifts colour by at least 0.08 top-1 without losing fused."""
    lmo_root, core_root = shared_data.path("lmo"), shared_data.path("core50")
    ds = open_dataset(lmo_root)
    assert (ds.kind, len(ds.samples), len(ds.objects), len(ds.skipped)) == ("lmo", 700, 8, 0)
    report = acc.run_accuracy(ds, OcularConfig(), views=[5], cache=default_cache())
    rows = {r["modality"]: r for r in report.results}
    assert set(rows) == {"orb", "colour", "2d", "fused"}
    assert rows["fused"]["top1"] >= 0.9 and rows["fused"]["macro_f1"] >= rows["colour"]["macro_f1"]
    core = open_dataset(core_root)
    assert (core.kind, len(core.samples), len(core.objects), len(core.skipped)) == ("core50", 79, 35, 0)
    report = acc.run_accuracy(core, OcularConfig(), views=[1], protocol="cross", foreground="centre",
                              cache=tmp_path)
    assert report.results[0]["n_queries"] > 100
    # one view across sessions (GrabCut foreground): the synthetic sightings' weights make the fusion beat ORB,
    # its best cue (measured 0.24 vs 0.17; with the configured weights colour's larger scores decided: 0.12)
    report = acc.run_accuracy(core, OcularConfig(), views=[1], protocol="cross", cache=default_cache())
    top1 = {r["modality"]: r["top1"] for r in report.results}
    assert top1["fused"] >= top1["orb"] + 0.03 and top1["orb"] > top1["colour"]
    assert all(c["weights"]["orb"] > 0.6 for c in report.calibrations[1])
    # colour.space lab: the coarse lightness x a* x b* grid survives the new light and background (measured colour
    # 0.24 vs 0.10, fused 0.28 vs 0.24)
    lab = dataclasses.replace(OcularConfig(), colour=ColourConfig(space="lab"))
    report = acc.run_accuracy(core, lab, views=[1], protocol="cross", cache=default_cache())
    lab_top1 = {r["modality"]: r["top1"] for r in report.results}
    assert lab_top1["colour"] >= top1["colour"] + 0.08 and lab_top1["fused"] >= top1["fused"]


def test_sightings_are_seeded_by_pixels_not_by_how_the_path_is_spelled(tmp_path, monkeypatch) -> None:
    """The calibration's synthetic sightings of a sample are the same whether the dataset is named by an absolute
    or a relative path (they were seeded by the sample's key, which holds the path as typed, so one dataset gave
    slightly different figures under two spellings), and differ for a different image."""
    from ocular_skill.evaluation.accuracy_describe import pixel_seed, sample_sightings

    root = _generic(tmp_path / "data", views=2, bad_rows=False)
    monkeypatch.chdir(tmp_path)
    cfg = OcularConfig()
    absolute, relative = open_dataset(root), open_dataset(Path("data"))
    assert absolute.samples[0].key != relative.samples[0].key  # the spellings differ where the seed used to
    for a, r in zip(absolute.samples[:3], relative.samples[:3], strict=True):
        sa, sr = sample_sightings(a, cfg, "none"), sample_sightings(r, cfg, "none")
        assert len(sa) == cfg.vote.calibration_sightings > 0
        assert all(np.array_equal(x.colour, y.colour) and np.array_equal(x.orb, y.orb)
                   for x, y in zip(sa, sr, strict=True))
    first, second = (load_sample(s, cfg.roi).crop for s in absolute.samples[:2])
    assert pixel_seed(first, None) == pixel_seed(first.copy(), None)
    assert pixel_seed(first, None) != pixel_seed(second, None)
    assert pixel_seed(first, None) != pixel_seed(first, np.zeros(first.shape[:2], np.uint8))
