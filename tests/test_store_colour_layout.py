"""A store learned with other colour settings (or another ORB descriptor) than the configuration's: a clear error at
setup, naming the object, its file and the keys, instead of a ValueError on every recognising frame (or matches at
chance); nothing in the store changes."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from ocular_skill.config import OcularConfig
from ocular_skill.perception.pipeline import StoreIndex, descriptor_params
from ocular_skill.store import ObjectStore
from tests.test_store import make_view


def _learned(tmp_path, cfg: OcularConfig) -> ObjectStore:
    """A store holding one object learned under ``cfg`` (128-bin colour histograms: the default layout)."""
    store = ObjectStore(tmp_path / "store")
    model = store.create("red_box", params=descriptor_params(cfg))
    rng = np.random.default_rng(0)
    store.commit(dataclasses.replace(model, views=[make_view(rng) for _ in range(3)]))
    return store


def test_other_colour_bins_are_an_error_naming_the_object_its_file_and_the_key(tmp_path):
    store = _learned(tmp_path, OcularConfig())
    before = store.path_for("red_box").read_bytes()
    cfg = OcularConfig()
    other = dataclasses.replace(cfg, colour=dataclasses.replace(cfg.colour, saturation_bins=4))
    with pytest.raises(ValueError) as err:
        StoreIndex(other).refresh(ObjectStore(store.directory))
    message = str(err.value)
    assert "'red_box'" in message and str(store.path_for("red_box")) in message
    assert "colour.saturation_bins: learned 8, configured 4" in message
    assert "128 bins" in message and "have 64" in message
    # the refused tree cannot learn it again: the advice says to delete it first, with the command to do so
    assert "or learn it again" not in message
    assert f"or delete it (`ocular objects delete red_box --store {store.directory}`) and learn it again" in message
    assert store.path_for("red_box").read_bytes() == before  # nothing learned is lost


def test_another_colour_space_of_the_same_length_is_an_error_too(tmp_path):
    cfg = OcularConfig()
    lab = dataclasses.replace(cfg, colour=dataclasses.replace(cfg.colour, space="lab", lightness_bins=2))
    assert lab.colour.lightness_bins * lab.colour.chroma_bins ** 2 == 128  # the same length as the default's
    store = _learned(tmp_path, cfg)
    with pytest.raises(ValueError, match=re.escape("colour.space: learned 'hsv', configured 'lab'")):
        StoreIndex(lab).refresh(store)


def test_settings_that_keep_the_layout_are_accepted(tmp_path):
    cfg = OcularConfig()
    store = _learned(tmp_path, cfg)
    darker = dataclasses.replace(cfg, colour=dataclasses.replace(cfg.colour, min_value=10))
    index = StoreIndex(darker)
    assert index.refresh(store) and index.names == ["red_box"]


def test_after_setup_only_new_or_changed_objects_are_checked_and_a_bad_one_still_fails(tmp_path, monkeypatch):
    from ocular_skill.perception import store_index

    cfg = OcularConfig()
    store = _learned(tmp_path, cfg)
    index = StoreIndex(cfg)
    index.refresh(store)
    seen: list[list[str]] = []
    check = store_index.check_colour_layout
    monkeypatch.setattr(store_index, "check_colour_layout",
                        lambda models, *a: (seen.append([n for n, _ in models]), check(models, *a))[1])
    rng = np.random.default_rng(1)
    odd = dataclasses.replace(make_view(rng), colour=np.full(64, 1 / 64, np.float32))  # another layout
    model = store.create("blue_ball", params=descriptor_params(cfg))
    store.commit(dataclasses.replace(model, views=[odd]))
    with pytest.raises(ValueError, match="'blue_ball'"):
        index.refresh(store)
    assert seen == [["blue_ball"]]  # red_box, unchanged since setup, was not checked again


def test_a_commit_lists_only_the_new_objects_views_and_the_indexes_are_those_built_afresh(tmp_path):
    """Issue 12: the refresh after a commit reuses the views it listed of every model the store still holds (the
    very lists the indexes saw) and the indexes it updates answer as a recogniser built on the store afresh."""
    from ocular_skill.perception.store_index import Features2D, Features3D

    cfg = OcularConfig()
    store = _learned(tmp_path, cfg)
    rng = np.random.default_rng(2)
    for name in ("green_can", "blue_ball"):
        store.commit(dataclasses.replace(store.create(name, params=descriptor_params(cfg)),
                                         views=[make_view(rng) for _ in range(2)]))
    index = StoreIndex(cfg)
    index.refresh(store)
    before = dict(index._described)
    store.commit(dataclasses.replace(store.create("amber_jar", params=descriptor_params(cfg)),
                                     views=[make_view(rng, kind="pfh"), make_view(rng)]))
    assert index.refresh(store) and index.names == ["amber_jar", "blue_ball", "green_can", "red_box"]
    assert all(index._described[n] is d for n, d in before.items())  # not listed again
    assert index.skipped_3d == ["amber_jar"] and index.texture == {n: m.mean_keypoints for n, m in store.items()}
    afresh = StoreIndex(cfg)
    afresh.refresh(ObjectStore(store.directory))
    for view in (make_view(rng), store.get("green_can").views[1]):
        f2d = Features2D(None, view.colour)
        assert index.colour_index.rank(f2d.colour) == afresh.colour_index.rank(f2d.colour)
        assert index.orb_index.rank(view.orb) == afresh.orb_index.rank(view.orb)
        assert index.rank_3d(Features3D(view.shape, "fpfh", 25)) == afresh.rank_3d(Features3D(view.shape, "fpfh", 25))


def test_another_orb_descriptor_is_an_error_naming_the_object_its_file_and_the_key(tmp_path):
    """ORB's and TEBLID's descriptors are both 32 bytes: mixed, they would match at chance without an error."""
    cfg = OcularConfig()
    teblid = dataclasses.replace(cfg, orb=dataclasses.replace(cfg.orb, descriptor="teblid"))
    store = _learned(tmp_path, cfg)
    before = store.path_for("red_box").read_bytes()
    with pytest.raises(ValueError) as err:
        StoreIndex(teblid).refresh(ObjectStore(store.directory))
    message = str(err.value)
    assert "'red_box'" in message and str(store.path_for("red_box")) in message
    assert "orb.descriptor: learned 'orb', configured 'teblid'" in message
    assert f"or delete it (`ocular objects delete red_box --store {store.directory}`) and learn it again" in message
    assert store.path_for("red_box").read_bytes() == before
    other = _learned(tmp_path / "t", teblid)  # learned with TEBLID, run with the default
    with pytest.raises(ValueError, match="learned 'teblid', configured 'orb'"):
        StoreIndex(cfg).refresh(other)
    assert StoreIndex(teblid).refresh(other)


def test_an_object_saved_before_orb_descriptor_existed_was_learned_with_orb(tmp_path):
    cfg = OcularConfig()
    params = descriptor_params(cfg)
    del params["orb"]["descriptor"]
    store = ObjectStore(tmp_path / "store")
    model = store.create("old_box", params=params)
    store.commit(dataclasses.replace(model, views=[make_view(np.random.default_rng(1))]))
    assert StoreIndex(cfg).refresh(store)
    teblid = dataclasses.replace(cfg, orb=dataclasses.replace(cfg.orb, descriptor="teblid"))
    with pytest.raises(ValueError, match="learned 'orb', configured 'teblid'"):
        StoreIndex(teblid).refresh(store)
