"""The generic ``MANIFEST.csv`` as spreadsheets save it (a BOM, spaces after commas, ``;``) and what a run says
about its columns (ignored ones, how many rows had a mask, a box, depth)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from ocular_skill import cli
from ocular_skill.evaluation.datasets import lmo
from ocular_skill.evaluation.datasets.manifest import open_dataset, read_generic


def _images(root: Path, n: int = 2) -> list[str]:
    """``n`` small grey images (with a mask each) in ``root``; their names."""
    names = []
    rng = np.random.default_rng(0)
    for k in range(n):
        cv2.imwrite(str(root / f"v{k}.png"), rng.integers(0, 255, (40, 40, 3), np.uint8))
        cv2.imwrite(str(root / f"m{k}.png"), np.full((40, 40), 255, np.uint8))
        names.append(f"v{k}.png")
    return names


def test_excel_bom_and_spaces_after_commas_are_read(tmp_path) -> None:
    """Excel's "CSV UTF-8" starts with a BOM, hand-written files put spaces after commas: both are the columns
    they look like, for every reader that opens a MANIFEST.csv."""
    _images(tmp_path)
    rows = "red,s1,0,v0.png,m0.png\nblue,s1,1,v1.png,m1.png\n"
    (tmp_path / "MANIFEST.csv").write_text("object,session,view,rgb,mask\n" + rows, encoding="utf-8-sig")
    ds = open_dataset(tmp_path)
    assert ds.kind == "manifest" and ds.objects == ["blue", "red"] and not ds.skipped
    assert all(s.mask is not None for s in ds.samples)
    (tmp_path / "MANIFEST.csv").write_text("object, session, view , rgb, mask\n"
                                           "red, s1, 0, v0.png, m0.png\nblue,s1,1,v1.png,m1.png\n")
    ds = read_generic(tmp_path)
    assert [(s.object, s.session, s.view) for s in ds.samples] == [("red", "s1", 0), ("blue", "s1", 1)]
    assert all(s.mask is not None for s in ds.samples) and not ds.skipped
    (tmp_path / "ape").mkdir()
    _images(tmp_path / "ape", 1)
    (tmp_path / "MANIFEST.csv").write_text("object,view,rgb_path,mask_path,view_azimuth_deg_objframe,visib_fract\n"
                                           "ape,8,ape/v0.png,ape/m0.png,10.0,0.9\n", encoding="utf-8-sig")
    ds = open_dataset(tmp_path)
    assert ds.kind == "lmo" and len(ds.samples) == 1
    assert [v.object for v in lmo.read_manifest(tmp_path)] == ["ape"]


@pytest.mark.parametrize(("sep", "name"), [(";", "';'"), ("\t", "tab")])
def test_a_semicolon_or_tab_separated_manifest_is_told_so(tmp_path, sep: str, name: str) -> None:
    _images(tmp_path, 1)
    (tmp_path / "MANIFEST.csv").write_text(sep.join(["object", "session", "view", "rgb"]) + "\n"
                                           + sep.join(["red", "s1", "0", "v0.png"]) + "\n")
    with pytest.raises(ValueError, match=rf"MANIFEST\.csv:1: the header is one column .*must be comma-separated, "
                                         rf"not {name}-separated"):
        open_dataset(tmp_path)


def test_unknown_columns_and_what_the_samples_carry_are_reported(tmp_path, capsys) -> None:
    """``msk`` for ``mask`` used to be ignored without a word (the masks fell back to GrabCut, the figures
    halved): the run names every column it does not use, with a did-you-mean, and counts the samples with a
    mask, a box, depth; depth without fx, fy, cx, cy says it gives no 3D."""
    names = _images(tmp_path, 4)
    cv2.imwrite(str(tmp_path / "d.png"), np.full((40, 40), 800, np.uint16))
    (tmp_path / "MANIFEST.csv").write_text(
        "object,session,view,rgb,msk,bbox,depth,notes\n"
        + "".join(f"{'ab'[k % 2]},s1,{k},{name},m{k}.png,{'2 2 30 30' if k == 0 else ''},d.png,x\n"
                  for k, name in enumerate(names)))
    ds = read_generic(tmp_path)
    assert ds.ignored_columns == {"msk": "mask", "notes": None}
    assert ds.columns() == {"with_mask": 0, "with_box": 1, "with_depth": 0, "depth_without_intrinsics": 4,
                            "foreground_masked": 4,
                            "ignored": [{"column": "msk", "did_you_mean": "mask"},
                                        {"column": "notes", "did_you_mean": None}]}
    out = tmp_path / "acc.json"
    assert cli.main(["bench", "accuracy", "--dataset", str(tmp_path), "--views", "1", "--json", str(out),
                     "--no-cache", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "  0 of 4 with a mask, 1 with a box, 0 with depth; 4 masked by --foreground grabcut\n" in text
    assert "  4 with depth without fx, fy, cx, cy: no 3D\n" in text
    assert "  ignored column(s): msk (did you mean 'mask'?), notes\n" in text
    assert json.loads(out.read_text())["columns"] == ds.columns()


def test_an_empty_mask_and_an_implausible_depth_scale_skip_the_row_saying_why(tmp_path) -> None:
    """A mask marking no pixel describes nothing (LM-O's cat view 648: 1.45 % visible, its rendered mask empty), and
    millimetre depth read with ``depth_scale`` 1 puts the object a kilometre away: the row is skipped with the
    reason instead of entering the figures as an empty view or one with nonsense 3D."""
    from ocular_skill.config import OcularConfig
    from ocular_skill.evaluation.datasets.samples import load_sample

    _images(tmp_path, 1)
    cv2.imwrite(str(tmp_path / "empty.png"), np.zeros((40, 40), np.uint8))
    cv2.imwrite(str(tmp_path / "d.png"), np.full((40, 40), 1200, np.uint16))  # 1.2 m in millimetres
    (tmp_path / "MANIFEST.csv").write_text(
        "object,session,view,rgb,mask,depth,depth_scale,fx,fy,cx,cy\n"
        "red,s1,0,v0.png,empty.png,,,,,,\n"
        "red,s1,1,v0.png,m0.png,d.png,1,50,50,20,20\n"
        "red,s1,2,v0.png,m0.png,d.png,0.001,50,50,20,20\n")
    empty, wrong_scale, right = read_generic(tmp_path).samples
    roi = OcularConfig().roi
    with pytest.raises(ValueError, match=r"empty\.png marks no pixel of the object"):
        load_sample(empty, roi)
    with pytest.raises(ValueError, match=r"median 1\.2e\+03 m with depth_scale 1, outside what an RGB-D camera sees "
                                         r"\(0\.1-20 m\): is depth_scale right \(0\.001 for millimetres\)\?"):
        load_sample(wrong_scale, roi)
    assert load_sample(right, roi).points is not None
