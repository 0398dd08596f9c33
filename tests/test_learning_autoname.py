"""Two processes sharing a store both name their next object ``object_<n>`` at the start of a cycle: the one that
commits second stores its capture under the next free name instead of losing every view (before: "commit
failed: FileExistsError ..." and the cycle aborted)."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.behaviours.learning import AUTO_NAME_TRIES
from ocular_skill.store import ObjectModel, ObjectStore
from ocular_skill.types import ViewDescriptors
from tests.test_learning_cycle_edges import LEARN, RECOGNISE, Skill

pytest.importorskip("ocular_skill.perception.pipeline", reason="perception (match2d/match3d) not available")


def _other_process_commits(store_dir, name: str) -> None:
    """What another process (its own ObjectStore of the directory) committing ``name`` leaves on disk."""
    rng = np.random.default_rng(9)
    colour = np.full(128, 1 / 128, np.float32)
    view = ViewDescriptors(orb=rng.integers(0, 256, (40, 32), dtype=np.uint8), colour=colour,
                           shape=np.zeros((0, 33), np.float32), shape_kind="fpfh", n_points=0, stamp=1.0)
    ObjectStore(store_dir).commit(ObjectModel(name, views=[view]))


def _start_cycle(s: Skill) -> None:
    for _ in range(10):
        s.tick(RECOGNISE)
    while not s.cycle.core.capturing:
        s.tick(LEARN)


def _finish(s: Skill) -> None:
    ended = len(s.events("learn_finished")) + len(s.events("learn_aborted"))
    for _ in range(120):
        s.tick(LEARN)
        if len(s.events("learn_finished")) + len(s.events("learn_aborted")) > ended:
            return


def test_an_automatic_name_taken_meanwhile_is_replaced_by_the_next_free_one(tmp_path) -> None:
    s = Skill(tmp_path / "objects", views=3, interval=0.1)
    _start_cycle(s)
    assert s.cycle.core.name == "object_1"
    _other_process_commits(tmp_path / "objects", "object_1")  # the other process's cycle finishes first
    _finish(s)
    assert not s.events("learn_aborted")
    finished = s.events("learn_finished")[-1]
    assert finished["name"] == "object_2" and finished["views"] == 3 and finished["renamed_from"] == "object_1"
    assert "'object_1' taken meanwhile" in finished["warning"] and "stored as 'object_2'" in finished["warning"]
    assert "stored as 'object_2'" in s.cycle.feedback_message
    assert sorted(ObjectStore(tmp_path / "objects").names()) == ["object_1", "object_2"]
    assert ObjectStore(tmp_path / "objects").get("object_2").n_views == 3  # this capture, not the other's


def test_the_retries_are_bounded(tmp_path, monkeypatch) -> None:
    """A store where every name this cycle tries is taken just before its commit: it gives up after
    AUTO_NAME_TRIES more names, writing nothing of its own."""
    s = Skill(tmp_path / "objects", views=3, interval=0.1)
    tried: list[str] = []
    commit = s.store.commit

    def lose_the_race(model: ObjectModel) -> ObjectModel:
        tried.append(model.name)
        (tmp_path / "objects").mkdir(exist_ok=True)
        s.store.path_for(model.name).write_bytes(b"another process's file")
        return commit(model)

    _start_cycle(s)
    monkeypatch.setattr(s.store, "commit", lose_the_race)
    _finish(s)
    assert tried == [f"object_{i}" for i in range(1, AUTO_NAME_TRIES + 2)]
    reason = s.events("learn_aborted")[-1]["reason"]
    assert reason.startswith("commit failed: FileExistsError") and reason.endswith(f"(names tried: {', '.join(tried)})")


def test_a_label_taken_meanwhile_still_fails_and_is_given_back(tmp_path) -> None:
    """A label is the user's choice of name: no other name is made up for it."""
    s = Skill(tmp_path / "objects", views=3, interval=0.1)
    s.set_bb("pending_label", "cup")
    _start_cycle(s)
    _other_process_commits(tmp_path / "objects", "cup")
    _finish(s)
    assert s.events("learn_aborted")[-1]["reason"].startswith("commit failed: FileExistsError")
    assert not s.events("learn_finished") and s.bb("pending_label") == "cup"
