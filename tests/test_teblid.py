"""``orb.descriptor: teblid``: OpenCV contrib's TEBLID-256 on ORB's keypoints (the cross-session profile).

The skill depends on OpenCV's contrib build (setup.py), so these tests need no set-up of their own; where OpenCV's
plain build stands in its place, the first two fail saying what to install, and the last two check that message."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.behaviours.descriptors import Descriptors2D
from ocular_skill.config import OcularConfig, OrbConfig, load_config
from ocular_skill.perception import features2d
from ocular_skill.perception.features2d import TEBLID_MISSING, extract_orb

ROOT = Path(__file__).resolve().parents[1]


def texture(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = (rng.random((16, 16, 3)) * 255).astype(np.uint8)
    return cv2.resize(small, (128, 128), interpolation=cv2.INTER_NEAREST)


def test_teblid_describes_the_orb_keypoints_in_32_bytes():
    """The same keypoints as ORB's detector, other 32-byte descriptors; a slightly rotated view of a crop finds its
    nearest descriptors in that crop more than in another (the descriptors carry the crop's appearance)."""
    assert hasattr(getattr(cv2, "xfeatures2d", None), "TEBLID_create"), f"{cv2.__file__}: {TEBLID_MISSING}"
    base = OrbConfig(nfeatures=300)
    crop = texture(0)
    orb = extract_orb(crop, None, base)
    teb = extract_orb(crop, None, dataclasses.replace(base, descriptor="teblid"))
    assert teb.descriptors.dtype == np.uint8 and teb.descriptors.shape[1] == 32 and len(teb) > 50
    assert set(map(tuple, teb.keypoints.tolist())) <= set(map(tuple, orb.keypoints.tolist()))
    assert not np.array_equal(teb.descriptors[:10], orb.descriptors[:10])
    turn = cv2.warpAffine(crop, cv2.getRotationMatrix2D((64, 64), 8, 1.0), (128, 128), borderMode=cv2.BORDER_REFLECT)
    cfg = dataclasses.replace(base, descriptor="teblid")
    query = extract_orb(turn, None, cfg).descriptors
    same, other = teb.descriptors, extract_orb(texture(1), None, cfg).descriptors
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    near = [m.distance for m in matcher.match(query, same)]
    far = [m.distance for m in matcher.match(query, other)]
    assert np.median(near) < np.median(far), (np.median(near), np.median(far))


def test_the_cross_session_profile_sets_up_a_descriptors2d_and_describes_a_crop():
    cfg = load_config(ROOT / "config" / "cross_session.yaml")
    assert cfg.orb.descriptor == "teblid" and cfg.orb.object_side == 160 and cfg.vote.fusion == "confidence"
    Descriptors2D(context=OcularContext(config=cfg, namespace="/contrib")).setup()
    mask = np.zeros((128, 128), np.uint8)
    mask[44:84, 44:84] = 255  # a 40 px object: ORB detects on the crop upscaled 3x, reports crop pixels
    got = extract_orb(texture(2), mask, cfg.orb)
    assert len(got) > 20 and got.keypoints.min() >= 44 - 1 and got.keypoints.max() <= 84 + 1


def test_teblid_without_the_contrib_build_says_what_to_install(monkeypatch):
    monkeypatch.delattr(cv2, "xfeatures2d", raising=False)
    monkeypatch.delattr(features2d._ORB_CACHE, "teblid", raising=False)
    with pytest.raises(RuntimeError, match="opencv-contrib-python-headless"):
        extract_orb(features2d_crop(), None, OrbConfig(descriptor="teblid"))


def test_descriptors2d_with_teblid_fails_at_setup_without_the_contrib_build(monkeypatch):
    """A broken installation shows at setup(), before the first tick, not as a FAILURE on every frame."""
    monkeypatch.delattr(cv2, "xfeatures2d", raising=False)
    monkeypatch.delattr(features2d._ORB_CACHE, "teblid", raising=False)
    cfg = OcularConfig(orb=OrbConfig(descriptor="teblid"))
    node = Descriptors2D(name="teblid_missing", context=OcularContext(config=cfg, namespace="/teblid_missing"))
    with pytest.raises(RuntimeError, match=r"orb\.descriptor: teblid needs OpenCV's contrib modules"):
        node.setup()
    Descriptors2D(name="orb_plain", context=OcularContext(namespace="/orb_plain")).setup()  # ORB needs no contrib


def features2d_crop() -> np.ndarray:
    return (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
