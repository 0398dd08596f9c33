"""Object-store defects from the bad-input probe (issue 8): Unicode normalisation of file names, a store path
under a file, deleting an unreadable file, skipped files reported once."""

from __future__ import annotations

import logging
import unicodedata

import numpy as np
import pytest

import ocular_skill.cli as cli
from ocular_skill.store import ObjectModel, ObjectStore, encode_model
from ocular_skill.types import ViewDescriptors

NFC = unicodedata.normalize("NFC", "café")
NFD = unicodedata.normalize("NFD", "café")


@pytest.fixture(autouse=True)
def _only_objects(monkeypatch):
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))


def _view(seed: int = 0) -> ViewDescriptors:
    rng = np.random.default_rng(seed)
    colour = np.full(128, 1 / 128, np.float32)
    return ViewDescriptors(orb=rng.integers(0, 256, (20, 32), dtype=np.uint8), colour=colour,
                           shape=rng.random((10, 33)).astype(np.float32), shape_kind="fpfh", n_points=200, stamp=1.0)


def _copied_from_macos(d, views: int = 1):
    """An object file as a macOS copy leaves it: the stored name NFC, the file name NFD."""
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{NFD}.npz"
    path.write_bytes(encode_model(ObjectModel(NFC, views=[_view(i) for i in range(views)])))
    return path


def _files(d) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# -- item 6: one canonical form on disk and on lookup ----------------------------------------------------------
def test_delete_of_an_nfd_named_file_removes_it(tmp_path):
    d = tmp_path / "objects"
    _copied_from_macos(d)
    store = ObjectStore(d)
    assert NFC in store and NFD in store
    store.delete(NFD)
    assert _files(d) == []
    assert len(ObjectStore(d)) == 0


def test_a_commit_after_loading_an_nfd_file_leaves_one_file(tmp_path):
    d = tmp_path / "objects"
    _copied_from_macos(d)
    store = ObjectStore(d)
    store.commit(ObjectModel(NFD, views=[_view(1), _view(2)]))
    assert _files(d) == [f"{NFC}.npz"]
    again = ObjectStore(d)
    assert again.names() == [NFC] and again.get(NFC).n_views == 2 and again.skipped == []


def test_an_nfd_file_is_renamed_to_nfc_on_load(tmp_path):
    d = tmp_path / "objects"
    _copied_from_macos(d)
    ObjectStore(d).load_all()
    assert _files(d) == [f"{NFC}.npz"]


def test_both_forms_on_disk_load_one_and_skip_the_other(tmp_path):
    d = tmp_path / "objects"
    ObjectStore(d).commit(ObjectModel(NFC, views=[_view(0)]))
    _copied_from_macos(d, views=3)
    store = ObjectStore(d)
    assert store.names() == [NFC]
    (path, reason), = store.skipped
    assert unicodedata.is_normalized("NFD", path.name) and "normalisation" in reason
    assert sorted(_files(d)) == sorted([f"{NFC}.npz", f"{NFD}.npz"])  # nothing overwritten


def test_a_read_only_store_uses_the_nfd_file_where_it_is(tmp_path, monkeypatch):
    import os

    d = tmp_path / "objects"
    _copied_from_macos(d)

    def refuse(*_: object) -> None:
        raise PermissionError("read-only file system")

    monkeypatch.setattr(os, "rename", refuse)
    store = ObjectStore(d)
    assert store.names() == [NFC] and _files(d) == [f"{NFD}.npz"]
    monkeypatch.undo()
    store.delete(NFC)
    assert _files(d) == []


def test_cli_delete_of_an_nfd_file(tmp_path, capsys):
    d = tmp_path / "objects"
    _copied_from_macos(d)
    code, _, err = _run(capsys, "objects", "delete", NFC, "--store", d)
    assert code == 0, err
    assert _files(d) == []


# -- a store under a file --------------------------------------------------------------------------------------
def test_a_store_under_a_file_is_an_error_not_a_store_to_be_created(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("not a directory")
    with pytest.raises(NotADirectoryError, match="afile is a file"):
        ObjectStore(blocker / "objects").load_all()
    code, out, err = _run(capsys, "objects", "list", "--store", blocker / "objects" / "deeper")
    assert code == 2 and "will be created" not in out + err and "is a file" in err
    assert "does not exist yet" not in out


# -- deleting an unreadable file -------------------------------------------------------------------------------
def test_cli_deletes_an_unreadable_object_file_by_name_or_file_name(tmp_path, capsys):
    d = tmp_path / "objects"
    ObjectStore(d).commit(ObjectModel("milk", views=[_view()]))
    (d / "broken.npz").write_bytes(b"PK\x03\x04 truncated")
    (d / "other.npz").write_bytes(b"junk")
    code, out, _ = _run(capsys, "objects", "list", "--store", d)
    assert code == 0 and "broken.npz" in out and "objects delete FILE.npz" in out
    code, out, err = _run(capsys, "objects", "show", "broken", "--store", d)
    assert code == 2 and "objects delete broken.npz" in err
    code, out, err = _run(capsys, "objects", "delete", "broken", "--store", d)
    assert code == 0 and "deleted unreadable object file" in out and str(d / "broken.npz") in out, err
    code, out, err = _run(capsys, "objects", "delete", "other.npz", "--store", d)
    assert code == 0, err
    assert _files(d) == ["milk.npz"]
    code, out, err = _run(capsys, "objects", "delete", "nothing", "--store", d)
    assert code == 2 and "no object 'nothing'" in err


def test_remove_skipped_refuses_a_file_that_was_not_skipped(tmp_path):
    d = tmp_path / "objects"
    ObjectStore(d).commit(ObjectModel("milk", views=[_view()]))
    with pytest.raises(KeyError, match="not a file the store skipped"):
        ObjectStore(d).remove_skipped(d / "milk.npz")
    assert _files(d) == ["milk.npz"]


# -- skipped files reported once ---------------------------------------------------------------------------------
def test_cli_prints_each_skipped_file_once(tmp_path):
    """In a real process (pytest's log capture would hide the store's warning on stderr)."""
    import subprocess
    import sys

    d = tmp_path / "objects"
    d.mkdir()
    (d / "bad.npz").write_bytes(b"junk")
    for action in ("list", "show"):
        args = [sys.executable, "-c", "import sys; from ocular_skill.cli import main; sys.exit(main(sys.argv[1:]))",
                "objects", action, *(["bad"] if action == "show" else []),
                "--store", str(d)]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert (done.stdout + done.stderr).count("no zip signature") == 1, done.stdout + done.stderr


def test_reloading_the_store_logs_a_skipped_file_once(tmp_path, caplog):
    """Every behaviour that needs the store reloads it at setup; the same bad file is one warning."""
    d = tmp_path / "objects"
    d.mkdir()
    (d / "bad.npz").write_bytes(b"junk")
    store = ObjectStore(d)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.store"):
        store.load_all()
        store.load_all()
        store.load_all()
    assert sum("bad.npz" in r.getMessage() for r in caplog.records) == 1
    assert len(store.skipped) == 1  # still reported to whoever asks
