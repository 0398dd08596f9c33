"""ocular_skill.collector: what setup built frozen out of the cycle collector's full collections while ticking."""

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
def thawed():
    gc.unfreeze()
    yield
    gc.unfreeze()


def test_freeze_setup_freezes_what_is_alive_and_thaw_gives_it_back():
    assert collector.freeze_setup() is True
    assert gc.get_freeze_count() > 0
    collector.thaw()
    assert gc.get_freeze_count() == 0


def test_cyclic_garbage_waits_for_the_thaw_or_the_next_setup():
    first = Node()
    alive = weakref.ref(first)
    collector.freeze_setup()
    del first  # a tree dropped while frozen: only the cycle collector can free it
    gc.collect()
    assert alive() is not None
    collector.freeze_setup()  # the next setup collects it before freezing again
    assert alive() is None
    second = Node()
    alive = weakref.ref(second)
    collector.freeze_setup()
    del second
    collector.thaw()
    gc.collect()
    assert alive() is None


def test_garbage_is_collected_not_frozen():
    dropped = Node()
    alive = weakref.ref(dropped)
    del dropped
    collector.freeze_setup()
    assert alive() is None


def test_the_environment_turns_it_off(monkeypatch):
    monkeypatch.setenv(collector.ENV_OFF, "0")
    assert collector.freeze_setup() is False
    assert gc.get_freeze_count() == 0
    gc.freeze()
    collector.thaw()  # off: leaves a freeze made by someone else alone
    assert gc.get_freeze_count() > 0


def test_a_replay_ticks_frozen_and_thaws_at_its_end(tmp_path):
    from ocular_skill.replay.driver import Replayer, make_tree, replay_context
    from ocular_skill.sim.session import generate_session
    from ocular_skill.store import ObjectStore

    session = generate_session(objects=1, views=2, seed=0)
    context = replay_context(store=ObjectStore(tmp_path))
    replayer = Replayer(make_tree(None, context), context, labels=session.object_names)
    counts: list[int] = []
    replayer.run([session.frame(i) for i in range(3)], on_step=lambda info: counts.append(gc.get_freeze_count()))
    assert len(counts) == 3 and min(counts) > 0  # the tree and its store, frozen before the first tick
    assert gc.get_freeze_count() == 0
