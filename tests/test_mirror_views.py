"""``orb.mirror_views``: a learned view also keeps the ORB features of its crop mirrored left-right
(``pipeline.describe_mirrored``), in the tree's views, the benchmark's and its descriptor cache alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.config import OcularConfig, OrbConfig, load_config
from ocular_skill.evaluation.accuracy_describe import Described, _pack, _unpack
from ocular_skill.paths import share_dir
from ocular_skill.perception.features2d import extract_orb
from ocular_skill.perception.pipeline import Features3D, describe_2d, describe_mirrored, make_view
from ocular_skill.perception.roi import Roi
from ocular_skill.yamlsupport import YamlError

MIRROR = dataclasses.replace(OcularConfig(), orb=OrbConfig(mirror_views=True))


def _crop(h: int = 96, w: int = 128, seed: int = 0) -> np.ndarray:
    small = np.random.default_rng(seed).integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.repeat(np.repeat(small, 8, axis=0), 8, axis=1))


def _roi(crop: np.ndarray, mask: np.ndarray | None) -> Roi:
    return Roi(points=np.zeros((0, 3), np.float32), colors=np.zeros((0, 3), np.uint8), n_points_raw=0,
               box_min=np.zeros(3), box_max=np.ones(3), bbox=(0, 0, crop.shape[1], crop.shape[0]), crop=crop,
               mask=mask, scale=1.0, valid=True, has_crop=True)


def test_off_by_default_and_then_nothing_is_added():
    roi = _roi(_crop(), None)
    assert OrbConfig().mirror_views is False and describe_mirrored(roi, OcularConfig()) is None
    f2d = describe_2d(roi, OcularConfig())
    view = make_view(f2d, Features3D(np.zeros((1, 33), np.float32), "fpfh", 1), 0.0, None)
    assert np.array_equal(view.orb, f2d.require_orb().descriptors)


def test_the_mirrored_features_are_orbs_of_the_flipped_crop_and_mask_with_keypoints_in_the_crops_frame():
    crop = _crop()
    mask = np.zeros(crop.shape[:2], np.uint8)
    mask[10:80, 20:100] = 255  # off-centre: the flipped mask must go with the flipped crop
    mirrored = describe_mirrored(_roi(crop, mask), MIRROR)
    flipped = extract_orb(np.ascontiguousarray(crop[:, ::-1]), np.ascontiguousarray(mask[:, ::-1]), MIRROR.orb)
    assert mirrored is not None and len(mirrored) == len(flipped) > 20
    assert np.array_equal(mirrored.descriptors, flipped.descriptors)
    assert np.allclose(mirrored.keypoints[:, 0], crop.shape[1] - 1 - flipped.keypoints[:, 0])
    assert np.array_equal(mirrored.keypoints[:, 1], flipped.keypoints[:, 1])
    x, y = mirrored.keypoints[:, 0].round().astype(int), mirrored.keypoints[:, 1].round().astype(int)
    assert (mask[np.clip(y, 0, 95), np.clip(x, 0, 127)] > 0).mean() > 0.9  # on the object, in the crop's frame
    own = describe_2d(_roi(crop, mask), MIRROR).require_orb()
    assert not np.array_equal(own.descriptors[: len(mirrored)], mirrored.descriptors[: len(own)])


def test_make_view_appends_the_mirrored_descriptors_after_the_views_own():
    roi = _roi(_crop(), None)
    f2d, mirrored = describe_2d(roi, MIRROR), describe_mirrored(roi, MIRROR)
    assert mirrored is not None
    view = make_view(f2d, Features3D(np.zeros((1, 33), np.float32), "fpfh", 1), 0.0, mirrored)
    own = f2d.require_orb().descriptors
    assert view.orb.shape == (len(own) + len(mirrored), 32) and view.orb.flags.c_contiguous
    assert np.array_equal(view.orb[: len(own)], own) and np.array_equal(view.orb[len(own):], mirrored.descriptors)


def test_the_benchmarks_cached_description_keeps_the_mirrored_features():
    roi = _roi(_crop(), None)
    d = Described(describe_2d(roi, MIRROR), None, describe_mirrored(roi, MIRROR))
    back = _unpack(_pack(d))
    assert back.mirrored is not None and d.mirrored is not None
    assert np.array_equal(back.mirrored.descriptors, d.mirrored.descriptors)
    assert np.array_equal(back.mirrored.keypoints, d.mirrored.keypoints)
    assert _unpack(_pack(Described(d.f2d, None))).mirrored is None


def test_the_cross_session_profile_turns_it_on_and_a_non_boolean_is_refused(tmp_path):
    assert load_config(share_dir() / "config" / "cross_session.yaml").orb.mirror_views is True
    bad = tmp_path / "bad.yaml"
    bad.write_text("orb:\n  mirror_views: sometimes\n")
    with pytest.raises(YamlError, match="mirror_views"):
        load_config(bad)
