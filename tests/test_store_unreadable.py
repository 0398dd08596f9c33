"""A valid object file the system cannot read (EACCES: another user's file; EIO: a failing disk) is not garbage:
``ocular objects`` lists it apart, advises fixing the permissions or the disk, and deletes it only with --force
(before, it was listed as "not readable object files ... remove a skipped file with `ocular objects delete`" and
``delete milk`` destroyed it)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest

import ocular_skill.cli as cli
import ocular_skill.store as store_module
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors


@pytest.fixture(autouse=True)
def _only_objects(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))


def _view(rng: np.random.Generator) -> ViewDescriptors:
    colour = np.zeros(128, np.float32)
    colour[:10] = 0.1
    return ViewDescriptors(orb=rng.integers(0, 256, (30, 32), dtype=np.uint8), colour=colour,
                           shape=rng.random((5, 33)).astype(np.float32), shape_kind="fpfh", n_points=50, stamp=1.0)


@pytest.fixture(params=[errno.EACCES, errno.EIO], ids=["EACCES", "EIO"])
def denied(request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, bytes]:
    """A store with milk (unreadable to this process: the read raises ``request.param``) and cup; milk's path and
    bytes. Monkeypatched, as the tests run as root, which reads a mode-000 file."""
    rng = np.random.default_rng(1)
    d = tmp_path / "objects"
    s = ObjectStore(d)
    s.commit(ObjectModel("milk", views=[_view(rng), _view(rng)]))
    s.commit(ObjectModel("cup", views=[_view(rng)]))
    milk = d / "milk.npz"
    real = store_module.read_model
    code = request.param

    def read_model(path: str | Path) -> ObjectModel:
        if Path(path) == milk:
            raise OSError(code, os.strerror(code), str(path))
        return real(path)

    monkeypatch.setattr(store_module, "read_model", read_model)
    return milk, milk.read_bytes()


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_says_it_may_be_valid_and_how_to_get_it_back(capsys: pytest.CaptureFixture[str],
                                                         denied: tuple[Path, bytes]) -> None:
    milk, _ = denied
    code, out, _ = _run(capsys, "objects", "list", "--store", str(milk.parent))
    assert code == 0 and "cup" in out
    assert "not readable object files" not in out and "remove a skipped file" not in out
    assert "could not read (permissions, an I/O error): they may be valid objects" in out
    assert f"{milk}: could not be read: [Errno " in out
    assert "fix their permissions or the disk" in out and "--force" in out


def test_delete_refuses_without_force_and_keeps_the_file(capsys: pytest.CaptureFixture[str],
                                                          denied: tuple[Path, bytes]) -> None:
    milk, data = denied
    for name in ("milk", "milk.npz"):
        code, out, err = _run(capsys, "objects", "delete", name, "--store", str(milk.parent))
        assert code == 2 and out == "", name
        assert err.startswith(f"ocular: not deleted: {milk} could not be read: ") and "may be a valid object" in err
        assert "fix its permissions or the disk" in err and f"--store {milk.parent} --force" in err
        assert milk.read_bytes() == data
    code, _, err = _run(capsys, "objects", "show", "milk", "--store", str(milk.parent))
    assert code == 2 and "may be a valid object" in err and "could not be read: could not" not in err
    code, out, _ = _run(capsys, "objects", "delete", "milk", "--store", str(milk.parent), "--force")
    assert code == 0 and "deleted unreadable object file" in out and not milk.exists()


def test_the_store_refuses_to_remove_it_without_force(denied: tuple[Path, bytes]) -> None:
    milk, data = denied
    store = ObjectStore(milk.parent)
    assert store.unreadable == {milk} and store.names() == ["cup"]
    with pytest.raises(PermissionError, match="may be a valid object"):
        store.remove_skipped("milk.npz")
    assert milk.read_bytes() == data
    with pytest.raises(FileExistsError, match="fix its permissions or the disk"):
        store.commit(ObjectModel("milk", views=[]))  # writing over it would destroy it, and deleting it too
    assert store.remove_skipped("milk.npz", force=True)[0] == milk and not milk.exists()


def test_a_format_error_is_still_deleted_without_force(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = tmp_path / "objects"
    d.mkdir()
    (d / "broken.npz").write_bytes(b"garbage")
    assert ObjectStore(d).unreadable == frozenset()
    code, out, _ = _run(capsys, "objects", "delete", "broken", "--store", str(d))
    assert code == 0 and "deleted unreadable object file" in out and not (d / "broken.npz").exists()
