"""A write error the system reports without a file name (disk full, an I/O error) names the object file it was
writing: before, a learning cycle's commit failed with "OSError: [Errno 28] No space left on device" and no path."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

import ocular_skill.store as store_mod
from ocular_skill.store import ObjectModel, ObjectStore
from tests.test_store import make_view


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EIO], ids=["ENOSPC", "EIO"])
@pytest.mark.parametrize("where", ["write", "fsync"])
def test_a_write_error_names_the_file_and_changes_nothing(tmp_path, monkeypatch, code, where):
    rng = np.random.default_rng(0)
    store = ObjectStore(tmp_path / "objects")
    store.commit(ObjectModel("milk", views=[make_view(rng)]))
    before = store.path_for("milk").read_bytes()

    def fail(*args):
        raise OSError(code, os.strerror(code))  # as the kernel reports it: no file name

    if where == "write":
        monkeypatch.setattr(store_mod, "_write_all", fail)
    else:
        monkeypatch.setattr(store_mod.os, "fsync", fail)
    for name in ("milk", "cup"):  # a relearn and a new object
        with pytest.raises(OSError) as err:
            store.commit(ObjectModel(name, views=[make_view(rng)] * 2))
        path = store.path_for(name)
        assert err.value.errno == code and err.value.filename == str(path)
        assert str(err.value).startswith(f"[Errno {code}] {os.strerror(code)} (writing the object file")
        assert str(path) in str(err.value)
    monkeypatch.undo()
    assert store.path_for("milk").read_bytes() == before and not store.path_for("cup").exists()
    assert sorted(p.name for p in store.directory.iterdir()) == ["milk.npz"]  # no temp file left
    assert store.names() == ["milk"] and store.get("milk").n_views == 1


def test_an_error_naming_its_file_is_kept_as_it_is(tmp_path, monkeypatch):
    store = ObjectStore(tmp_path / "objects")

    def fail(src, dst):
        raise PermissionError(errno.EACCES, "Permission denied", src, None, dst)

    monkeypatch.setattr(store_mod.os, "replace", fail)
    with pytest.raises(PermissionError) as err:
        store.commit(ObjectModel("milk", views=[make_view(np.random.default_rng(1))]))
    assert str(err.value.filename2) == str(store.path_for("milk")) and "writing the object file" not in str(err.value)
