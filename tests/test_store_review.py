"""Object-store defects from the store review (session r19): a skipped file is never overwritten, a directory
fsync the file system does not support, the files' mode, a stored name that is not NFC, a bounded load cost."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest

from ocular_skill import storefile
from ocular_skill.store import ObjectModel, ObjectStore, encode_model
from ocular_skill.types import ViewDescriptors


def _view(seed: int = 0) -> ViewDescriptors:
    rng = np.random.default_rng(seed)
    colour = np.full(128, 1 / 128, np.float32)
    return ViewDescriptors(orb=rng.integers(0, 256, (20, 32), dtype=np.uint8), colour=colour,
                           shape=rng.random((10, 33)).astype(np.float32), shape_kind="fpfh", n_points=200, stamp=1.0)


def _newer_version_file(path, monkeypatch, views: int = 3) -> bytes:
    """An object file as a newer ocular_skill (format version 2) would write it: this one skips it."""
    with monkeypatch.context() as m:
        m.setattr(storefile, "FORMAT_VERSION", 2)
        data = encode_model(ObjectModel(path.stem, views=[_view(i) for i in range(views)]))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


# -- 1: a file the load skipped is never overwritten -------------------------------------------------------------
def test_next_free_name_skips_a_name_whose_file_was_skipped(tmp_path, monkeypatch):
    d = tmp_path / "objects"
    _newer_version_file(d / "object_1.npz", monkeypatch)
    (d / "OBJECT_2.npz").write_bytes(b"PK\x03\x04 truncated")  # case-folded, as the case-clash checks compare
    store = ObjectStore(d)
    assert [p.name for p, _ in store.skipped] == ["OBJECT_2.npz", "object_1.npz"]
    assert store.next_free_name() == "object_3"


def test_commit_refuses_to_replace_a_skipped_file_and_writes_nothing(tmp_path, monkeypatch):
    d = tmp_path / "objects"
    before = _newer_version_file(d / "milk.npz", monkeypatch)
    store = ObjectStore(d)
    version = store.version
    with pytest.raises(FileExistsError, match=r"milk\.npz exists and is not that object \(skipped at load: "
                                              r"format version 2.*Nothing was written"):
        store.commit(ObjectModel("milk", views=[_view()]))
    with pytest.raises(FileExistsError, match=r"milk\.npz"):
        store.create("Milk")
    assert (d / "milk.npz").read_bytes() == before and sorted(p.name for p in d.iterdir()) == ["milk.npz"]
    assert store.names() == [] and store.version == version
    store.remove_skipped("milk.npz")  # once the user removed it, the name is free
    assert store.commit(ObjectModel("milk", views=[_view()])).n_views == 1


def test_commit_refuses_a_file_another_process_wrote_since_the_load(tmp_path):
    d = tmp_path / "objects"
    mine = ObjectStore(d)
    mine.commit(ObjectModel("cup", views=[_view()]))
    ObjectStore(d).commit(ObjectModel("pan", views=[_view(1), _view(2)]))
    with pytest.raises(FileExistsError, match="appeared after the store was loaded"):
        mine.commit(ObjectModel("pan", views=[_view(3)]))
    assert ObjectStore(d).get("pan").n_views == 2
    mine.commit(ObjectModel("cup", views=[_view(4), _view(5)]))  # its own file: replaced as before
    assert mine.load_all() == [] and mine.get("cup").n_views == 2


def test_a_learning_cycle_does_not_overwrite_a_skipped_file(tmp_path, monkeypatch):
    from test_learning import Bench, ticks

    d = tmp_path / "objects"
    before = _newer_version_file(d / "object_1.npz", monkeypatch, views=7)
    bench = Bench(tmp_path)
    bench.tick(0.0, held="recognise")
    for t in ticks(1.0, 4.0):
        bench.tick(t)
    assert [e["name"] for e in bench.events("learn_finished")] == ["object_2"]
    assert (d / "object_1.npz").read_bytes() == before


# -- 2: a directory fsync the file system does not support --------------------------------------------------------
def _directory_fsync_fails(monkeypatch, code: int) -> None:
    import os
    import stat

    real = os.fsync

    def fsync(fd: int) -> None:
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(code, os.strerror(code))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.parametrize("code", ["EINVAL", "ENOTSUP", "EOPNOTSUPP"])
def test_an_unsupported_directory_fsync_is_no_error(tmp_path, monkeypatch, code):
    import errno

    _directory_fsync_fails(monkeypatch, getattr(errno, code))
    d = tmp_path / "objects"  # not created yet: its parent is fsynced too
    store = ObjectStore(d)
    store.commit(ObjectModel("milk", views=[_view()]))
    store.commit(ObjectModel("cup", views=[_view(1)]))
    store.delete("cup")
    (d / "broken.npz").write_bytes(b"junk")
    store.load_all()
    store.remove_skipped("broken.npz")
    assert store.names() == ["milk"] and ObjectStore(d).names() == ["milk"]
    assert sorted(p.name for p in d.iterdir()) == ["milk.npz"]


def test_a_failing_directory_fsync_after_the_change_is_logged_not_raised(tmp_path, monkeypatch, caplog):
    import errno

    d = tmp_path / "objects"
    store = ObjectStore(d)
    store.commit(ObjectModel("cup", views=[_view(1)]))
    _directory_fsync_fails(monkeypatch, errno.EIO)
    store.commit(ObjectModel("milk", views=[_view()]))  # the file is in place: the caller must not hear otherwise
    store.delete("cup")
    assert store.names() == ["milk"] and ObjectStore(d).names() == ["milk"]
    assert "cannot fsync directory" in caplog.text and "change is made" in caplog.text


# -- 3: the files' mode --------------------------------------------------------------------------------------------
@pytest.mark.skipif(not hasattr(__import__("os"), "fchmod"), reason="POSIX file modes")
@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_store_files_get_the_mode_a_new_file_gets_and_keep_theirs(tmp_path, umask):
    import os
    import stat

    def mode(p) -> int:
        return stat.S_IMODE(p.stat().st_mode)

    old = os.umask(umask)
    try:
        store = ObjectStore(tmp_path)
        store.commit(ObjectModel("milk", views=[_view()]))
        plain = tmp_path / "plain"
        plain.touch()
        assert mode(tmp_path / "milk.npz") == mode(plain) == 0o666 & ~umask
        os.chmod(tmp_path / "milk.npz", 0o640)
        store.add_view("milk", _view(1))  # a replaced file keeps its permissions
        assert mode(tmp_path / "milk.npz") == 0o640
    finally:
        os.umask(old)


# -- 4: a stored name that is not NFC ------------------------------------------------------------------------------
def test_a_stored_name_in_nfd_loads_under_its_nfc_name(tmp_path, monkeypatch):
    import unicodedata

    from ocular_skill.store import file_name

    nfc, nfd = unicodedata.normalize("NFC", "café"), unicodedata.normalize("NFD", "café")
    with monkeypatch.context() as m:  # as another tool (or a copy of the metadata made on macOS) would store it
        m.setattr(storefile, "sanitise_name", lambda n: n)
        data = encode_model(ObjectModel(nfd, created="x", updated="x", views=[_view()]))
    (tmp_path / file_name(nfc)).write_bytes(data)
    store = ObjectStore(tmp_path)
    assert store.load_all() == [] and store.names() == [nfc]
    assert nfc in store and nfd in store and store.get(nfd).n_views == 1
    store.commit(ObjectModel(nfd, views=[_view(1), _view(2)]))
    assert store.names() == [nfc] and sorted(p.name for p in tmp_path.iterdir()) == [file_name(nfc)]
    assert ObjectStore(tmp_path).get(nfc).n_views == 2


# -- 5: a bounded load cost ------------------------------------------------------------------------------------------
def _meta_only_file(path, **meta) -> None:
    import io
    import json

    full = {"format": storefile.FORMAT, "name": path.stem, "created": "", "updated": "", "params": {}, "views": []}
    buf = io.BytesIO()
    np.savez_compressed(buf, format_version=np.array(storefile.FORMAT_VERSION),
                        meta=np.frombuffer(json.dumps(full | meta).encode(), np.uint8))
    path.write_bytes(buf.getvalue())


def _count_reads(monkeypatch) -> list[str]:
    """The archive members whose data is decompressed."""
    import zipfile

    opened: list[str] = []
    real = zipfile.ZipFile.open

    def spy(self, name, *args, **kwargs):
        opened.append(getattr(name, "filename", name))
        return real(self, name, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "open", spy)
    return opened


def test_metadata_claiming_huge_counts_is_refused_at_once(tmp_path):
    import time

    ObjectStore(tmp_path).commit(ObjectModel("milk", views=[_view()]))
    _meta_only_file(tmp_path / "evil.npz", sightings=3_000_000)
    _meta_only_file(tmp_path / "many.npz", views=[{}] * 200_000)
    t = time.perf_counter()
    store = ObjectStore(tmp_path)
    skipped = dict(store.load_all())
    assert time.perf_counter() - t < 5.0  # was 43 s and 1 GB for the first (review r7)
    assert store.names() == ["milk"]
    assert "claims 0 views and 3000000 sightings" in skipped[tmp_path / "evil.npz"]
    assert "claims 200000 views" in skipped[tmp_path / "many.npz"]
    assert all(len(reason) < 500 for reason in skipped.values())


def test_unexpected_and_oversized_members_are_refused_before_decompressing(tmp_path, monkeypatch):
    import io
    import zipfile

    path = tmp_path / "milk.npz"
    good = encode_model(ObjectModel("milk", views=[_view()]))
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        dst.writestr("junk.npy", bytes(2**20))
    path.write_bytes(out.getvalue())
    opened = _count_reads(monkeypatch)
    with pytest.raises(storefile.StoreFormatError, match="unexpected arrays junk"):
        storefile.read_model(path)
    assert opened == ["format_version.npy"]

    path.write_bytes(good)
    monkeypatch.setitem(storefile._MAX_MEMBER_BYTES, "shape", 1000)  # this file's shape_0 is 1448 bytes
    opened.clear()
    with pytest.raises(storefile.StoreFormatError, match=r"'shape_0' would decompress to \d+ bytes, more than any "
                                                         r"shape array can hold \(1000\)"):
        storefile.read_model(path)
    assert opened == ["format_version.npy"]


def _rewritten(good: bytes, path, replace: dict, method: int = 8) -> None:
    """``good``'s archive at ``path`` with the members in ``replace`` (name: bytes or None to drop) written anew."""
    import zipfile

    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename not in replace:
                dst.writestr(info.filename, src.read(info))
        for name, data in replace.items():
            if data is not None:
                dst.writestr(name, data, compress_type=method)


def test_a_zip_bomb_is_refused_before_decompressing_and_the_others_load(tmp_path, monkeypatch):
    import zipfile

    store = ObjectStore(tmp_path)
    store.commit(ObjectModel("milk", views=[_view()]))
    good = encode_model(ObjectModel("pan", views=[_view()]))
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (2**21 // 33, 33)})
    zeros, small = header.getvalue() + bytes(2**23), encode_model(ObjectModel("x"))[:100]
    bombs = {  # none is an object file's: an array beyond its kind's size, bzip2 (far beyond deflate's ~1000x),
        "pan.npz": ({"shape_0.npy": zeros}, zipfile.ZIP_DEFLATED),  # arrays of views not there
        "cup.npz": ({"shape_0.npy": small}, zipfile.ZIP_BZIP2),
        "box.npz": ({f"shape_{i}.npy": small for i in range(1, 200)}, zipfile.ZIP_DEFLATED),
        "jar.npz": ({"orb_0.npy": None, "colour_0.npy": None, "shape_0.npy": None, "shape_7.npy": small,
                     "orb_7.npy": small, "colour_7.npy": small}, zipfile.ZIP_DEFLATED),
    }
    for file, (replace, method) in bombs.items():
        _rewritten(good, tmp_path / file, replace, method)
    monkeypatch.setitem(storefile._MAX_MEMBER_BYTES, "shape", 2**22)  # pan's 8 MiB shape_0 is beyond
    opened = _count_reads(monkeypatch)
    skipped = dict(store.load_all())
    assert store.names() == ["milk"]
    assert "'shape_0' would decompress to 8388736 bytes, more than any shape array" in skipped[tmp_path / "pan.npz"]
    assert "'shape_0' uses zip compression method 12" in skipped[tmp_path / "cup.npz"]
    assert skipped[tmp_path / "box.npz"].startswith("missing arrays colour_1, colour_10, ")
    assert "views are numbered up to 7, but there are 1" in skipped[tmp_path / "jar.npz"]
    assert opened.count("shape_0.npy") == 1 and "shape_7.npy" not in opened  # milk's, none of the bombs'


# -- 6: the store writes only what it reads back --------------------------------------------------------------------
def test_a_sparse_lab_object_commits_and_loads_back(tmp_path):
    """Lab 256 x 64 x 64 histograms (4 MiB, nearly all zeros) compress ~200 times: 30 views and 30 sightings
    committed (1.2 MB) and were then refused at load as 'a zip bomb?' (final review, sparse2.py), the object lost."""
    from ocular_skill.config import ColourConfig
    from ocular_skill.perception.features2d import colour_histogram
    from ocular_skill.types import Sighting

    rng = np.random.default_rng(0)
    cfg = ColourConfig(space="lab", lightness_bins=256, chroma_bins=64)
    mask = np.ones((80, 80), bool)

    def histogram() -> np.ndarray:  # a plain red cup with camera noise
        crop = np.full((80, 80, 3), (40, 40, 200), np.float32) + rng.normal(0, 4, (80, 80, 3))
        return colour_histogram(np.clip(crop, 0, 255).astype(np.uint8), mask, cfg)

    views = [dataclasses.replace(_view(i), colour=histogram()) for i in range(30)]
    sightings = [Sighting(orb=rng.integers(0, 256, (300, 32), dtype=np.uint8), colour=histogram()) for _ in range(30)]
    store = ObjectStore(tmp_path)
    store.commit(ObjectModel("cup", views=views, sightings=sightings))
    assert views[0].colour.nbytes == 4 * 2**20
    fresh = ObjectStore(tmp_path)
    assert fresh.load_all() == [] and fresh.names() == ["cup"]
    cup = fresh.get("cup")
    assert cup.n_views == 30 and len(cup.sightings) == 30
    assert all(np.array_equal(a.colour, b.colour) for a, b in zip(cup.views, views, strict=True))


def test_commit_refuses_what_the_load_would_refuse_and_writes_nothing(tmp_path):
    store = ObjectStore(tmp_path)
    store.commit(ObjectModel("cup", views=[_view()]))
    before, version = (tmp_path / "cup.npz").read_bytes(), store.version
    big = np.zeros(storefile._MAX_MEMBER_BYTES["colour"] // 8, np.float64)  # beyond any config's histogram
    with pytest.raises(ValueError, match=r"object 'cup' cannot be stored, the store would not load it back: array "
                                         r"'colour_1' would decompress to \d+ bytes, more than any colour array"):
        store.commit(ObjectModel("cup", views=[_view(), dataclasses.replace(_view(1), colour=big)]))
    with pytest.raises(ValueError, match="object 'pan' cannot be stored"):
        store.commit(ObjectModel("pan", views=[dataclasses.replace(_view(1), colour=big)]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cup.npz"] and (tmp_path / "cup.npz").read_bytes() == before
    assert store.version == version and store.names() == ["cup"] and store.get("cup").n_views == 1
    assert ObjectStore(tmp_path).get("cup").n_views == 1


def test_a_long_skip_reason_is_cut(tmp_path):
    _meta_only_file(tmp_path / "x.npz", name="x" * 100_000)
    (reason,) = dict(ObjectStore(tmp_path).load_all()).values()
    assert reason.startswith("stored name is invalid") and len(reason) <= 403
