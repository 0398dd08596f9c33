"""Two processes changing one object store (review_cli #2, session r20): a change never undoes another process's
change made since the load. Each write or delete checks, under an advisory lock on the directory, that the
object's file is still the one loaded, and otherwise raises StoreChangedError, changing nothing."""

from __future__ import annotations

import multiprocessing
import os

import numpy as np
import pytest

import ocular_skill.cli as cli
from ocular_skill import storeio
from ocular_skill.store import ObjectModel, ObjectStore, StoreChangedError
from ocular_skill.types import ViewDescriptors


def _view(seed: int = 0) -> ViewDescriptors:
    rng = np.random.default_rng(seed)
    return ViewDescriptors(orb=rng.integers(0, 256, (20, 32), dtype=np.uint8), colour=np.full(128, 1 / 128, np.float32),
                           shape=rng.random((10, 33)).astype(np.float32), shape_kind="fpfh", n_points=200, stamp=1.0)


@pytest.fixture
def d(tmp_path):
    d = tmp_path / "objects"
    s = ObjectStore(d)
    s.commit(ObjectModel("cup", views=[_view(0), _view(1)]))
    s.commit(ObjectModel("my box", views=[_view(2), _view(3)]))
    return d


def _two(d) -> tuple[ObjectStore, ObjectStore]:
    a, b = ObjectStore(d), ObjectStore(d)
    a.load_all(), b.load_all()
    return a, b


CHANGES = {
    "delete_view": lambda s: s.delete_view("cup", 0),
    "add_view": lambda s: s.add_view("cup", _view(9)),
    "commit": lambda s: s.commit(ObjectModel("cup", views=[_view(8)])),
    "delete": lambda s: s.delete("cup"),
    "check_writable": lambda s: s.check_writable("cup"),
}


@pytest.mark.parametrize("second", sorted(CHANGES))
@pytest.mark.parametrize("first", ["delete_view", "commit"])
def test_a_change_after_another_stores_change_of_that_object_is_refused(d, first, second):
    a, b = _two(d)
    CHANGES[first](a)
    on_disk = (d / "cup.npz").read_bytes()
    with pytest.raises(StoreChangedError, match=r"object 'cup' not (written|deleted): .*cup\.npz was changed by "
                                                r"another process since the store was loaded.*run the command again"):
        CHANGES[second](b)
    assert (d / "cup.npz").read_bytes() == on_disk  # nothing changed
    assert b.get("cup").n_views == 2  # nor in memory
    b.load_all()
    CHANGES[second](b)  # after a reload: what is there now
    assert isinstance(StoreChangedError("x"), FileExistsError)  # what the learning cycle and commit callers catch


@pytest.mark.parametrize("second", ["delete_view", "add_view", "commit", "check_writable"])
def test_a_write_does_not_bring_back_an_object_another_store_deleted(d, second):
    a, b = _two(d)
    a.delete("cup")
    with pytest.raises(StoreChangedError, match=r"cup\.npz was deleted by another process"):
        CHANGES[second](b)
    assert not (d / "cup.npz").exists()


def test_deleting_what_another_store_deleted_is_done_and_other_objects_are_free(d):
    a, b = _two(d)
    a.delete("cup")
    b.delete("cup")  # gone already: the goal is reached
    a.delete_view("my box", 0)
    a.delete_view("my box", 0)  # its own writes do not make it stale
    assert ObjectStore(d).get("my box").n_views == 0
    b.commit(ObjectModel("new", views=[_view(5)]))  # an object neither changed
    assert sorted(os.listdir(d)) == ["my box.npz", "new.npz"]  # no lock or temp file left


def test_a_skipped_file_rewritten_since_the_load_is_not_deleted(d):
    (d / "junk.npz").write_bytes(b"not an object")
    _, b = _two(d)
    good = ObjectStore(d.parent / "other")  # another process replaces the skipped file by a readable object
    good.commit(ObjectModel("junk", views=[_view(4)]))
    os.replace(d.parent / "other" / "junk.npz", d / "junk.npz")
    with pytest.raises(StoreChangedError, match=r"junk\.npz was changed"):
        b.remove_skipped("junk.npz")
    assert ObjectStore(d).get("junk").n_views == 1


def test_a_change_waits_for_another_processs_change_and_then_gives_up(d, monkeypatch):
    a = ObjectStore(d)
    a.load_all()
    before = (d / "cup.npz").read_bytes()
    monkeypatch.setattr(storeio, "LOCK_TIMEOUT", 0.2)
    with storeio.write_lock(d):  # another process's change in progress (a second open: flock conflicts)
        with pytest.raises(TimeoutError, match=r"object store .*objects is being changed by another process"):
            a.delete_view("cup", 0)
        with pytest.raises(TimeoutError):
            a.delete("cup")
    assert (d / "cup.npz").read_bytes() == before and a.get("cup").n_views == 2
    a.delete_view("cup", 0)  # released: goes through
    assert ObjectStore(d).get("cup").n_views == 1


def _load_wait_delete_view(d, barrier, results) -> None:
    s = ObjectStore(d)
    s.load_all()
    barrier.wait()
    try:
        s.delete_view("my box", 0)
        results.put("ok")
    except StoreChangedError as exc:
        results.put(f"refused: {exc}")


@pytest.mark.parametrize("attempt", range(3))
def test_two_processes_deleting_one_view_at_once_lose_nothing(d, attempt):
    """The review's `ocular objects delete-view "my box" 0 & ... delete-view "my box" 0`: both said deleted,
    one view was left. Now one is refused, and what the file holds is what the other one wrote."""
    ctx = multiprocessing.get_context("fork")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_load_wait_delete_view, args=(d, barrier, results)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
    got = sorted(results.get(timeout=5) for _ in procs)
    assert got[0] == "ok" and got[1].startswith("refused: object 'my box' not written"), got
    assert ObjectStore(d).get("my box").n_views == 1


# -- the command line ----------------------------------------------------------------------------------------
def test_objects_commands_refuse_a_stale_change_with_one_line(d, capsys, monkeypatch):
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("objects",))
    real = ObjectStore.load_all

    def load_then_another_process_deletes_a_view(self):
        skipped = real(self)
        other = ObjectStore(self.directory)
        real(other)
        other.delete_view("cup", 0)
        return skipped

    monkeypatch.setattr(ObjectStore, "load_all", load_then_another_process_deletes_a_view)
    for argv, verb in ((["delete-view", "cup", "0"], "written"), (["delete", "cup"], "deleted")):
        code = cli.main(["objects", *argv, "--store", str(d)])
        out, err = capsys.readouterr()
        assert code == 2 and out == ""
        assert err.startswith(f"ocular: object 'cup' not {verb}: {d / 'cup.npz'} was changed by another process")
        assert err.count("\n") == 1
