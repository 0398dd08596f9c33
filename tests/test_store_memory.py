"""The store keeps 3D descriptors as float16 (issue 12, peak RSS): in memory, on disk and when loading files
written before (float32, float64), which still load; values beyond float16's range are kept as they were."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from ocular_skill.config import MatchingConfig
from ocular_skill.perception.match3d import ShapeIndex
from ocular_skill.store import (
    FORMAT,
    FORMAT_VERSION,
    SHAPE_DTYPE,
    ObjectModel,
    ObjectStore,
    compact_view,
    encode_model,
    read_model,
)
from ocular_skill.types import ViewDescriptors


def _view(rng: np.random.Generator, dtype: type = np.float32, n: int = 30, scale: float = 200.0) -> ViewDescriptors:
    colour = np.full(64, 1 / 64, np.float32)
    return ViewDescriptors(orb=rng.integers(0, 256, (12, 32), dtype=np.uint8), colour=colour,
                           shape=(rng.random((n, 33)) * scale).astype(dtype), shape_kind="fpfh", n_points=300,
                           stamp=1.5)


def _old_file(path, views: list[ViewDescriptors], name: str) -> None:
    """An object file as format version 1 wrote it before the store kept float16: the arrays as given."""
    meta = {"format": FORMAT, "name": name, "created": "2025-01-01T00:00:00+00:00",
            "updated": "2025-01-01T00:00:00+00:00", "params": {},
            "views": [{"shape_kind": v.shape_kind, "n_points": v.n_points, "stamp": v.stamp} for v in views]}
    arrays = {"format_version": np.array(FORMAT_VERSION, np.int64),
              "meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)}
    for i, v in enumerate(views):
        arrays.update({f"orb_{i}": v.orb, f"colour_{i}": v.colour, f"shape_{i}": v.shape})
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    path.write_bytes(buf.getvalue())


def test_committed_views_are_float16_in_memory_and_on_disk(tmp_path):
    rng = np.random.default_rng(1)
    views = [_view(rng), _view(rng, n=0)]
    stored = ObjectStore(tmp_path).commit(ObjectModel("box", views=views))
    assert [v.shape.dtype for v in stored.views] == [SHAPE_DTYPE, SHAPE_DTYPE]
    assert views[0].shape.dtype == np.float32  # the caller's view is not changed
    with np.load(tmp_path / "box.npz", allow_pickle=False) as z:
        assert z["shape_0"].dtype == SHAPE_DTYPE and z["colour_0"].dtype == np.float32
    back = ObjectStore(tmp_path).get("box")
    np.testing.assert_array_equal(back.views[0].shape, stored.views[0].shape)
    np.testing.assert_allclose(back.views[0].shape, views[0].shape, rtol=2**-11, atol=0)  # float16 rounding
    assert back.views[1].shape.shape == (0, 33)
    assert stored.views[0].shape.nbytes * 2 == views[0].shape.nbytes


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_files_written_before_still_load_and_are_kept_as_float16(tmp_path, dtype):
    rng = np.random.default_rng(2)
    views = [_view(rng, dtype), _view(rng, dtype)]
    _old_file(tmp_path / "can.npz", views, "can")
    store = ObjectStore(tmp_path)
    assert store.skipped == []
    model = store.get("can")
    assert [v.shape.dtype for v in model.views] == [SHAPE_DTYPE, SHAPE_DTYPE]
    for got, want in zip(model.views, views, strict=True):
        np.testing.assert_allclose(got.shape, want.shape, rtol=2**-11, atol=0)
        assert got.orb is not None and np.array_equal(got.orb, want.orb) and got.colour.dtype == np.float32
    assert read_model(tmp_path / "can.npz").views[0].shape.dtype == SHAPE_DTYPE


def test_values_beyond_float16_keep_their_dtype(tmp_path):
    rng = np.random.default_rng(3)
    big = _view(rng, np.float64, scale=1e6)  # not a PFH/FPFH range, but a valid file: must not turn into inf
    assert compact_view(big) is big
    _old_file(tmp_path / "odd.npz", [big], "odd")
    model = ObjectStore(tmp_path).get("odd")
    assert model.views[0].shape.dtype == np.float64
    np.testing.assert_array_equal(model.views[0].shape, big.shape)


def test_new_files_read_as_the_format_always_did():
    """A float16 file is a plain version-1 file: any float dtype was always accepted for shape_i."""
    rng = np.random.default_rng(4)
    data = encode_model(ObjectModel("cup", views=[compact_view(_view(rng))]))
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        assert int(z["format_version"]) == FORMAT_VERSION == 1 and z["shape_0"].dtype == np.float16


def test_the_3d_index_over_a_float16_store_stays_float16_and_agrees(tmp_path):
    rng = np.random.default_rng(5)
    centres = [rng.dirichlet(np.full(33, 0.5)) * 200 for _ in range(6)]

    def hists(c: np.ndarray, n: int) -> np.ndarray:
        h = np.abs(c[None, :] + rng.normal(0, 0.03 * c.max(), (n, 33)))
        return (600.0 * h / h.sum(axis=1, keepdims=True)).astype(np.float32)

    store = ObjectStore(tmp_path)
    originals = {}
    for i, c in enumerate(centres):
        views = [ViewDescriptors(np.zeros((0, 32), np.uint8), np.full(8, 0.125, np.float32), hists(c, 200),
                                 "fpfh", 400, float(k)) for k in range(2)]
        originals[f"o{i}"] = [v.shape for v in views]
        store.commit(ObjectModel(f"o{i}", views=views))
    half = ShapeIndex.build({n: [v.shape for v in m.views] for n, m in store.items()}, MatchingConfig())
    full = ShapeIndex.build(originals, MatchingConfig())
    assert half._base is not None and half._base.raw.dtype == np.float16  # as stored: no wider copy
    for i, c in enumerate(centres):
        q = hists(c, 80)
        assert half.rank(q).label == full.rank(q).label == f"o{i}"
        np.testing.assert_allclose(half.scores(q), full.scores(q), atol=0.05)

