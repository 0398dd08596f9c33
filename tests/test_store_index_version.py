"""StoreIndex.refresh labels its indexes with the store version of the objects it indexed, never a newer one: a
change from another thread while it reads the store (plugin mode, a host's callback forgetting an object) is indexed
on the next refresh (review r20 #6)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ocular_skill.config import OcularConfig
from ocular_skill.perception.store_index import StoreIndex
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors

CFG = dataclasses.replace(OcularConfig(), vote=dataclasses.replace(OcularConfig().vote, calibration_folds=0))


def _views(seed: int) -> list[ViewDescriptors]:
    rng = np.random.default_rng(seed)
    colour = np.full(128, 1 / 128, np.float32)
    return [ViewDescriptors(orb=rng.integers(0, 256, (50, 32), dtype=np.uint8), colour=colour,
                            shape=rng.random((20, 33)).astype(np.float32), shape_kind="fpfh", n_points=20,
                            stamp=float(k)) for k in range(2)]


def test_a_change_while_the_store_is_read_is_indexed_on_the_next_refresh(tmp_path, monkeypatch):
    store = ObjectStore(tmp_path / "objects")
    for k in (1, 2):
        store.commit(ObjectModel(f"object_{k}", views=_views(k)))
    index = StoreIndex(CFG)
    index.refresh(store)
    assert index.names == ["object_1", "object_2"]
    store.load_all()  # any change: the next refresh reads the store again
    real_items = store.items

    def items_then_forget():  # the other thread's forget lands just after the snapshot was taken
        snapshot = real_items()
        monkeypatch.setattr(store, "items", real_items)
        store.delete("object_1")
        return snapshot

    monkeypatch.setattr(store, "items", items_then_forget)
    assert index.refresh(store)
    assert index.names == ["object_1", "object_2"] and index.version != store.version  # the snapshot's, older
    assert index.refresh(store)  # the change is seen
    assert index.names == ["object_2"] and index.version == store.version
