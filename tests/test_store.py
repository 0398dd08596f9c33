"""The object store: round trips, crash-safe writes, name checks, skipping bad files, versioning, deletes."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ocular_skill import store as store_mod
from ocular_skill.config import StoreConfig
from ocular_skill.store import (
    FORMAT_VERSION,
    ObjectModel,
    ObjectStore,
    StoreFormatError,
    compact_view,
    encode_model,
    file_name,
    read_model,
    sanitise_name,
)
from ocular_skill.types import Sighting, ViewDescriptors

PARAMS = {"orb": {"nfeatures": 500, "scale_factor": 1.2}, "roi": {"half_size": (0.1, 0.1, 0.05)}}


def make_view(rng: np.random.Generator, n_orb: int = 40, n_shape: int = 25, kind: str = "fpfh") -> ViewDescriptors:
    colour = rng.random(128).astype(np.float32)
    dims = 33 if kind == "fpfh" else 125
    return ViewDescriptors(
        orb=rng.integers(0, 256, size=(n_orb, 32), dtype=np.uint8),
        colour=colour / colour.sum(),
        shape=rng.random((n_shape, dims)).astype(np.float32),
        shape_kind=kind,
        n_points=int(rng.integers(50, 2000)),
        stamp=float(rng.random() * 100),
    )


def assert_views_equal(a: list[ViewDescriptors], b: list[ViewDescriptors]) -> None:
    """``a`` (from the store) holds ``b``'s arrays and dtypes, its 3D descriptors as the store keeps them (float16)."""
    assert len(a) == len(b)
    for va, vb in zip(a, [compact_view(v) for v in b], strict=True):
        for attr in ("orb", "colour", "shape"):
            xa, xb = getattr(va, attr), getattr(vb, attr)
            assert xa.dtype == xb.dtype, attr
            assert xa.shape == xb.shape, attr
            np.testing.assert_array_equal(xa, xb)
        assert (va.shape_kind, va.n_points, va.stamp) == (vb.shape_kind, vb.n_points, vb.stamp)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.fixture
def good(ocular_store: ObjectStore, rng: np.random.Generator) -> ObjectStore:
    """A store with 'milk' (3 views) and 'cup' (1 view) written to disk."""
    s = ocular_store
    s.commit(ObjectModel("milk", views=[make_view(rng) for _ in range(3)], params=PARAMS))
    s.commit(ObjectModel("cup", views=[make_view(rng, n_orb=0)], params={}))
    return s


# -- round trip ----------------------------------------------------------------------------------------------
def test_round_trip_several_views_keeps_arrays_and_dtypes(tmp_path, rng):
    views = [make_view(rng), make_view(rng, n_orb=0), make_view(rng, n_shape=0), make_view(rng, kind="pfh")]
    views[1].colour = views[1].colour.astype(np.float64)  # a float64 histogram stays float64
    s = ObjectStore(tmp_path)
    stored = s.commit(ObjectModel("milk carton", views=views, params=PARAMS))
    assert stored.created and stored.updated

    back = ObjectStore(tmp_path).get("milk carton")
    assert_views_equal(back.views, views)
    assert back.views[1].orb.shape == (0, 32) and back.views[1].n_keypoints == 0
    assert back.views[2].shape.shape == (0, 33)
    assert back.views[1].colour.dtype == np.float64
    assert back.params == {"orb": {"nfeatures": 500, "scale_factor": 1.2}, "roi": {"half_size": [0.1, 0.1, 0.05]}}
    assert back.params == stored.params  # the in-memory model already holds the JSON form
    assert (back.created, back.updated) == (stored.created, stored.updated)
    assert back.mean_keypoints == pytest.approx(np.mean([v.n_keypoints for v in views]))


def test_file_format_is_plain_npz_with_json_meta(tmp_path, rng):
    s = ObjectStore(tmp_path)
    s.commit(ObjectModel("milk", views=[make_view(rng), make_view(rng)], params=PARAMS))
    with np.load(tmp_path / "milk.npz", allow_pickle=False) as z:
        assert sorted(z.files) == sorted(["format_version", "meta", "orb_0", "colour_0", "shape_0",
                                          "orb_1", "colour_1", "shape_1"])
        assert int(z["format_version"]) == FORMAT_VERSION
        meta = json.loads(z["meta"].tobytes().decode("utf-8"))
    assert meta["name"] == "milk" and len(meta["views"]) == 2
    assert set(meta["views"][0]) == {"shape_kind", "n_points", "stamp"}


def test_sightings_round_trip_and_change_with_the_views(tmp_path, rng):
    """An object learned from one view keeps its synthetic sightings (2D descriptors) in its file; a file without
    them is an object without; a malformed sightings entry is a StoreFormatError naming it; adding or deleting a
    view drops them (they described the one view the object had)."""
    seen = [Sighting(rng.integers(0, 256, (12, 32), dtype=np.uint8), rng.random(128).astype(np.float32)),
            Sighting(np.zeros((0, 32), np.uint8), np.zeros(128, np.float64))]
    s = ObjectStore(tmp_path)
    s.commit(ObjectModel("cup", views=[make_view(rng)], sightings=seen))
    s.commit(ObjectModel("milk", views=[make_view(rng)]))
    back = ObjectStore(tmp_path)
    cup = back.get("cup")
    assert len(cup.sightings) == 2 and back.get("milk").sightings == []
    for got, want in zip(cup.sightings, seen, strict=True):
        assert got.orb.dtype == want.orb.dtype and got.colour.dtype == want.colour.dtype
        np.testing.assert_array_equal(got.orb, want.orb)
        np.testing.assert_array_equal(got.colour, want.colour)
    with np.load(tmp_path / "milk.npz", allow_pickle=False) as z:
        assert not any(k.startswith("sighting") for k in z.files)  # as files written before sightings existed

    with pytest.raises(ValueError, match="sighting 0: orb must be"):
        s.commit(ObjectModel("bad", views=[make_view(rng)], sightings=[Sighting(np.zeros((3, 31), np.uint8),
                                                                                 np.zeros(128, np.float32))]))
    with np.load(tmp_path / "cup.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(arrays["meta"].tobytes().decode("utf-8"))
    for value, error in ((3, "missing arrays sighting_colour_2, sighting_orb_2"), (-1, "'sightings' must be")):
        meta["sightings"] = value
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
        bad = tmp_path / "broken" / "cup.npz"
        bad.parent.mkdir(exist_ok=True)
        bad.write_bytes(_npz_bytes(**arrays))
        with pytest.raises(StoreFormatError, match=error):
            read_model(bad)

    assert s.add_view("cup", make_view(rng)).sightings == []
    s.commit(ObjectModel("cup", views=[make_view(rng)], sightings=seen))
    s.commit(ObjectModel("cup", views=[make_view(rng), make_view(rng)], sightings=seen))
    assert s.delete_view("cup", 0).sightings == []


def test_mean_keypoints_and_empty_model():
    assert ObjectModel("x").mean_keypoints == 0.0
    v = [ViewDescriptors(np.zeros((n, 32), np.uint8), np.zeros(4, np.float32), np.zeros((0, 33), np.float32),
                         "fpfh", 0) for n in (10, 30)]
    assert ObjectModel("x", views=v).mean_keypoints == 20.0


def test_invalid_views_and_params_are_refused_before_writing(tmp_path, rng):
    s = ObjectStore(tmp_path)
    s.create("milk", PARAMS)
    before = (tmp_path / "milk.npz").read_bytes()
    bad_orb = make_view(rng)
    bad_orb.orb = bad_orb.orb.astype(np.int16)
    bad_kind = make_view(rng)
    bad_kind.shape_kind = "sift"
    bad_dims = make_view(rng)
    bad_dims.shape = np.zeros((3, 125), np.float32)  # fpfh has 33
    nan = make_view(rng)
    nan.colour[0] = np.nan
    for view, words in ((bad_orb, "orb"), (bad_kind, "shape_kind"), (bad_dims, "33"), (nan, "finite")):
        with pytest.raises(ValueError, match=words):
            s.add_view("milk", view)
    with pytest.raises(ValueError, match="JSON"):
        s.commit(ObjectModel("pan", params={"f": object()}))
    assert (tmp_path / "milk.npz").read_bytes() == before
    assert s.get("milk").n_views == 0 and "pan" not in s


# -- names ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["", "..", ".", "../x", "a/b", "a\\b", ".hidden", "nul\x00byte", "new\nline",
                                  " padded", "bidi\u202eflip", "x" * 101, 7])
def test_bad_names_are_rejected_naming_the_name(tmp_path, name):
    with pytest.raises(ValueError) as exc:
        sanitise_name(name)
    if name:
        assert repr(name) in str(exc.value) or "empty" in str(exc.value)
    s = ObjectStore(tmp_path)
    with pytest.raises(ValueError):
        s.create(name, {})
    assert list(tmp_path.iterdir()) == []  # nothing written anywhere


def test_file_names_escape_odd_characters_and_are_unique(tmp_path):
    assert file_name("milk") == "milk.npz"
    assert file_name("what?") == "what%3F.npz"
    assert file_name("what%3F") == "what%253F.npz"  # escaping is injective
    assert file_name("Müsli a..b") == "Müsli a..b.npz"
    assert sanitise_name("Mu\u0308sli") == "Müsli"  # NFC
    s = ObjectStore(tmp_path)
    s.create("what?", {})
    s.create("what%3F", {})
    assert ObjectStore(tmp_path).names() == ["what%3F", "what?"]


def test_names_differing_only_in_case_are_refused(tmp_path):
    s = ObjectStore(tmp_path)
    s.create("Milk", {})
    with pytest.raises(ValueError, match="only in case"):
        s.create("milk", {})
    assert s.names() == ["Milk"]


def test_next_free_name_skips_existing(tmp_path):
    s = ObjectStore(tmp_path)
    assert s.next_free_name() == "object_1"
    s.create("object_1", {})
    s.create("object_3", {})
    assert s.next_free_name() == "object_2"
    s.create("object_2", {})
    assert s.next_free_name() == "object_4"
    assert s.next_free_name("thing-") == "thing-1"


# -- crash safety --------------------------------------------------------------------------------------------
def _fail_half_written(monkeypatch):
    """Make the next write put half the bytes into the temp file, then die."""
    real = store_mod._write_all

    def half(fd, data):
        real(fd, data[: len(data) // 2])
        raise OSError("simulated crash mid-write")

    monkeypatch.setattr(store_mod, "_write_all", half)


def _fail_fsync(monkeypatch):
    def boom(fd):
        raise OSError("simulated crash in fsync")

    monkeypatch.setattr(store_mod.os, "fsync", boom)


def _fail_replace(monkeypatch):
    def boom(src, dst):
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(store_mod.os, "replace", boom)


@pytest.mark.parametrize("fail", [_fail_half_written, _fail_fsync, _fail_replace])
def test_failed_write_keeps_previous_file_and_memory(good, rng, monkeypatch, fail):
    path = good.directory / "milk.npz"
    before, version = path.read_bytes(), good.version
    fail(monkeypatch)
    with pytest.raises(OSError, match="simulated"):
        good.add_view("milk", make_view(rng))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert good.get("milk").n_views == 3 and good.version == version
    assert [p.name for p in good.directory.iterdir() if p.name.startswith(".")] == []  # temp cleaned up
    fresh = ObjectStore(good.directory)
    assert fresh.load_all() == []
    assert fresh.get("milk").n_views == 3


def test_process_killed_mid_write_leaves_the_previous_file(good):
    """A real crash: a child process dies (os._exit, no cleanup, no finally) half-way through a rewrite."""
    child = textwrap.dedent(f"""
        import os, numpy as np
        from ocular_skill import store as s
        real = s._write_all
        def die(fd, data):
            real(fd, data[: len(data) // 2])
            os._exit(17)
        s._write_all = die
        st = s.ObjectStore({str(good.directory)!r})
        st.delete_view("milk", 0)
    """)
    before = (good.directory / "milk.npz").read_bytes()
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 17, proc.stderr
    leftovers = [p for p in good.directory.iterdir() if p.name.startswith(".milk.npz.")]
    assert len(leftovers) == 1 and 0 < leftovers[0].stat().st_size < len(before)  # the crash's half temp file
    assert (good.directory / "milk.npz").read_bytes() == before
    fresh = ObjectStore(good.directory)
    assert fresh.load_all() == [] and fresh.get("milk").n_views == 3


def test_temp_file_left_by_a_hard_crash_is_ignored_and_cleaned(good, rng):
    full = encode_model(ObjectModel("milk", views=[make_view(rng)] * 5))
    stale = good.directory / ".milk.npz.abc123.tmp"
    stale.write_bytes(full[: len(full) // 3])
    recent = good.directory / ".cup.npz.def456.tmp"
    recent.write_bytes(b"being written by another process")
    old = time.time() - store_mod.STALE_TEMP_SECONDS - 10
    os.utime(stale, (old, old))
    fresh = ObjectStore(good.directory)
    assert fresh.load_all() == []
    assert fresh.get("milk").n_views == 3
    assert not stale.exists()
    assert recent.exists()  # too young to be a crash's leftover: left alone


def test_writes_go_through_a_temp_file_and_os_replace(good, rng, monkeypatch):
    calls = []
    real = os.replace

    def spy(src, dst):
        calls.append((Path(src), Path(dst)))
        assert Path(src).parent == Path(dst).parent
        with np.load(src, allow_pickle=False) as z:  # the temp file is complete before the rename
            assert len(z["meta"]) > 0
        real(src, dst)

    monkeypatch.setattr(store_mod.os, "replace", spy)
    good.add_view("cup", make_view(rng))
    assert calls and calls[0][1] == good.directory / "cup.npz" and calls[0][0].name.startswith(".cup.npz.")


# -- skipping bad files --------------------------------------------------------------------------------------
def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_bad_files_are_skipped_with_their_path_while_good_ones_load(good, rng):
    d = good.directory
    milk = (d / "milk.npz").read_bytes()
    bad = {
        "truncated.npz": milk[: len(milk) // 2],
        "randombytes.npz": rng.integers(0, 256, 4096, dtype=np.uint8).tobytes(),
        "empty.npz": b"",
        "pickled.npz": _npz_bytes(format_version=np.array(1), meta=np.array([{"evil": 1}], dtype=object)),
        "foreign.npz": _npz_bytes(weights=np.zeros((3, 3))),
        "future.npz": _npz_bytes(format_version=np.array(99), meta=np.zeros(3, np.uint8)),
        "renamed.npz": milk,  # stored name 'milk' disagrees with the file name
        "plain.npz": (lambda b: (np.save(b, np.zeros(3)), b.getvalue())[1])(io.BytesIO()),
    }
    # an object file with one array missing
    pan = encode_model(ObjectModel("pan", views=[make_view(rng) for _ in range(3)]))
    with zipfile.ZipFile(io.BytesIO(pan)) as src:
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w") as dst:
            for info in src.infolist():
                if info.filename != "shape_2.npy":
                    dst.writestr(info, src.read(info))
    bad["pan.npz"] = out.getvalue()
    for fname, data in bad.items():
        (d / fname).write_bytes(data)
    (d / "adir.npz").mkdir()
    (d / "notes.txt").write_text("not an object")  # not *.npz: not even looked at

    fresh = ObjectStore(d)
    skipped = dict(fresh.load_all())
    assert fresh.names() == ["cup", "milk"]
    assert set(skipped) == {d / f for f in bad} | {d / "adir.npz"}
    assert "version 99" in skipped[d / "future.npz"]
    assert "format_version" in skipped[d / "foreign.npz"]
    assert "milk" in skipped[d / "renamed.npz"]
    assert "shape_2" in skipped[d / "pan.npz"]
    assert "zip signature" in skipped[d / "randombytes.npz"] and "zip signature" in skipped[d / "plain.npz"]
    assert "pickle" in skipped[d / "pickled.npz"].lower() or "object" in skipped[d / "pickled.npz"].lower()
    assert fresh.skipped == list(skipped.items())


def test_read_model_refuses_object_arrays_without_unpickling(tmp_path, monkeypatch):
    import pickle

    def forbidden(*a, **k):
        raise AssertionError("unpickling attempted")

    path = tmp_path / "evil.npz"
    path.write_bytes(_npz_bytes(format_version=np.array(1), meta=np.array([1, "x"], dtype=object)))
    monkeypatch.setattr(pickle, "load", forbidden)
    monkeypatch.setattr(pickle, "loads", forbidden)
    with pytest.raises(store_mod.StoreFormatError):
        read_model(path)


def test_missing_directory_is_empty_and_created_on_first_write(tmp_path, rng):
    d = tmp_path / "a" / "b"
    s = ObjectStore(d)
    assert len(s) == 0 and s.names() == [] and s.load_all() == [] and not d.exists()
    s.create("milk", {})
    assert (d / "milk.npz").is_file()


def test_a_file_as_directory_is_a_clear_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(NotADirectoryError, match="not a directory"):
        ObjectStore(f).names()


def test_default_directory_and_tilde_expansion(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert ObjectStore().directory == Path(StoreConfig().directory).expanduser()
    assert ObjectStore("~/objs").directory == tmp_path / "objs"


# -- versions, views, deletes --------------------------------------------------------------------------------
def test_version_increments_on_every_change(tmp_path, rng):
    s = ObjectStore(tmp_path)
    seen = [s.version]
    s.create("milk", PARAMS)
    seen.append(s.version)
    s.add_view("milk", make_view(rng))
    seen.append(s.version)
    s.commit(ObjectModel("cup", views=[make_view(rng)]))
    seen.append(s.version)
    s.delete_view("milk", 0)
    seen.append(s.version)
    s.delete("cup")
    seen.append(s.version)
    s.load_all()
    seen.append(s.version)
    assert seen == sorted(set(seen)), seen  # strictly increasing
    v = s.version
    _ = (s.names(), s.items(), s.get("milk"), len(s), "milk" in s)  # reads do not change the version
    assert s.version == v


def test_add_and_delete_views_persist(good, rng):
    views = list(good.get("milk").views)
    extra = make_view(rng)
    good.add_view("milk", extra)
    left = good.delete_view("milk", 1)
    assert_views_equal(left.views, [views[0], views[2], extra])
    assert_views_equal(ObjectStore(good.directory).get("milk").views, [views[0], views[2], extra])
    for _ in range(3):
        good.delete_view("milk", 0)
    assert ObjectStore(good.directory).get("milk").n_views == 0


def test_view_index_and_unknown_object_errors_name_the_range(good):
    with pytest.raises(IndexError, match=r"'milk' has 3 view.*0\.\.2"):
        good.delete_view("milk", 3)
    with pytest.raises(IndexError, match=r"0\.\.2"):
        good.delete_view("milk", -1)
    with pytest.raises(KeyError, match=r"'pan'.*cup, milk"):
        good.get("pan")
    with pytest.raises(KeyError, match="pan"):
        good.add_view("pan", None)
    with pytest.raises(KeyError, match="pan"):
        good.delete("pan")
    with pytest.raises(ValueError, match="already exists"):
        good.create("milk", {})


def test_delete_removes_the_file(good):
    deleted = good.delete("milk")
    assert deleted.n_views == 3 and "milk" not in good
    assert not (good.directory / "milk.npz").exists()
    assert ObjectStore(good.directory).names() == ["cup"]


def test_commit_replaces_and_keeps_created(tmp_path, rng):
    stamps = iter(["2024-01-01T00:00:00+00:00", "2024-02-01T00:00:00+00:00"])
    s = ObjectStore(tmp_path, now=lambda: next(stamps))
    s.commit(ObjectModel("milk", views=[make_view(rng)]))
    again = s.commit(ObjectModel("milk", views=[make_view(rng), make_view(rng)]))
    assert (again.created, again.updated) == ("2024-01-01T00:00:00+00:00", "2024-02-01T00:00:00+00:00")
    back = ObjectStore(tmp_path).get("milk")
    assert back.n_views == 2 and back.created == "2024-01-01T00:00:00+00:00"


def test_load_all_is_idempotent_and_sees_other_writers(good, rng):
    other = ObjectStore(good.directory)
    other.create("pan", {})
    assert "pan" not in good  # loaded before the other writer
    assert good.load_all() == [] and good.load_all() == []
    assert good.names() == ["cup", "milk", "pan"]
