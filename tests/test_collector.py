"""ocular_skill.collector: every object alive at setup frozen out of the cycle collector's full collections while
the skill ticks, and given back when it ends."""

from __future__ import annotations

import gc
import weakref

import pytest

from ocular_skill import collector


class Node:
    """An object in a reference cycle, as a py_trees node with its parent is."""

    def __init__(self) -> None:
        self.me = self


@pytest.fixture(autouse=True)
def thawed(monkeypatch):
    gc.unfreeze()
    monkeypatch.setattr(collector, "_depth", 0)
    yield
    gc.unfreeze()


def test_freeze_setup_freezes_what_is_alive_and_thaw_gives_it_back():
    assert collector.freeze_setup() is True
    assert gc.get_freeze_count() > 0
    collector.thaw()
    assert gc.get_freeze_count() == 0


def test_cyclic_garbage_waits_for_the_thaw():
    first = Node()
    alive = weakref.ref(first)
    collector.freeze_setup()
    del first  # a tree dropped while frozen: only the cycle collector can free it
    gc.collect()
    assert alive() is not None
    collector.thaw()
    gc.collect()
    assert alive() is None


def test_garbage_is_collected_not_frozen():
    dropped = Node()
    alive = weakref.ref(dropped)
    del dropped
    collector.freeze_setup()
    assert alive() is None


def test_nested_runs_thaw_when_the_outermost_ends():
    assert collector.freeze_setup() and collector.freeze_setup()  # a replay inside a replay
    frozen = gc.get_freeze_count()
    collector.thaw()
    assert gc.get_freeze_count() == frozen  # the outer run's ticks stay frozen
    collector.thaw()
    assert gc.get_freeze_count() == 0
    collector.thaw()  # one thaw too many: nothing of ours to give back, nothing happens
    assert gc.get_freeze_count() == 0


def test_a_freeze_of_the_process_itself_is_left_alone():
    gc.freeze()  # the host's own (before a fork, say)
    frozen = gc.get_freeze_count()
    assert collector.freeze_setup() is False
    collector.thaw()
    assert gc.get_freeze_count() == frozen


def test_the_environment_turns_it_off(monkeypatch):
    monkeypatch.setenv(collector.ENV_OFF, "0")
    assert collector.freeze_setup() is False
    assert gc.get_freeze_count() == 0


def test_a_replay_ticks_frozen_and_thaws_at_the_end_of_each_run(tmp_path):
    from ocular_skill.replay.driver import Replayer, make_tree, replay_context
    from ocular_skill.sim.session import generate_session
    from ocular_skill.store import ObjectStore

    session = generate_session(objects=1, views=2, seed=0)
    context = replay_context(store=ObjectStore(tmp_path))
    replayer = Replayer(make_tree(None, context), context, labels=session.object_names)
    for start in (0, 3):  # one replayer, two runs
        counts: list[int] = []
        replayer.run([session.frame(i) for i in range(start, start + 3)],
                     on_step=lambda info, counts=counts: counts.append(gc.get_freeze_count()))
        assert len(counts) == 3 and min(counts) > 0  # the tree and its store, frozen before the first tick
        assert gc.get_freeze_count() == 0


def test_a_run_whose_setup_fails_thaws_nothing(tmp_path):
    import py_trees

    from ocular_skill.replay.driver import Replayer, SetupError, replay_context

    class Broken(py_trees.behaviour.Behaviour):
        def setup(self, **kwargs: object) -> None:
            raise RuntimeError("no camera")

        def update(self) -> py_trees.common.Status:
            return py_trees.common.Status.SUCCESS

    assert collector.freeze_setup()  # an outer run's freeze: a nested run that fails must not end it
    frozen = gc.get_freeze_count()
    with pytest.raises(SetupError, match="no camera"):
        Replayer(Broken(name="broken"), replay_context()).run([])
    assert gc.get_freeze_count() == frozen
    collector.thaw()
    assert gc.get_freeze_count() == 0
