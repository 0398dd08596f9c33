"""The lean tick path of the behaviours (ocular_skill.behaviours.lean): py_trees' semantics, less work per tick."""

from __future__ import annotations

import typing

import py_trees
import pytest
from py_trees.blackboard import ActivityType, Blackboard
from py_trees.common import Access, Status

from ocular_skill.behaviours.base import OcularBehaviour, OcularContext
from ocular_skill.behaviours.lean import KeyClient, LeanBehaviour, lean_tick_once
from ocular_skill.tree.decorators import DECORATORS


@pytest.fixture(autouse=True)
def clean_blackboard():
    Blackboard.clear()
    yield
    Blackboard.disable_activity_stream()
    Blackboard.clear()


def client(**keys: Access) -> KeyClient:
    c = KeyClient(name="c", namespace="/ns")
    for key, access in keys.items():
        c.register_key(key=key, access=access)
    return c


def test_registered_keys_read_and_write_the_blackboard_storage():
    c = client(a=Access.READ, b=Access.WRITE, x=Access.EXCLUSIVE_WRITE)
    assert not c.exists("a") and not c.exists("b")
    with pytest.raises(KeyError, match="does not yet exist"):
        c.get("a")
    Blackboard.set("/ns/a", 1)
    assert c.exists("a") and c.get("a") == 1 and c.get("/ns/a") == 1  # relative and absolute names
    assert c.set("b", 2) and Blackboard.get("/ns/b") == 2 and c.get("b") == 2  # write access reads too
    assert c.set("x", 3) and Blackboard.get("/ns/x") == 3
    assert not c.set("b", 4, overwrite=False) and Blackboard.get("/ns/b") == 2  # py_trees' rule, kept


def test_access_errors_stay_py_trees_errors():
    c = client(a=Access.READ)
    with pytest.raises(AttributeError, match="does not have write access"):
        c.set("a", 1)
    with pytest.raises(AttributeError, match="does not have read/write access"):
        c.get("other")
    with pytest.raises(AttributeError):
        c.exists("other")
    # the routes follow (un)registration: no stale access after a key is dropped or re-registered
    assert not c.exists("a")
    c.unregister_key("a")
    with pytest.raises(AttributeError):
        c.get("a")
    c.register_key(key="a", access=Access.WRITE)
    assert c.set("a", 5) and c.get("a") == 5


def test_remapped_key_goes_to_its_target():
    c = KeyClient(name="c", namespace="/ns")
    c.register_key(key="a", access=Access.WRITE, remap_to="/elsewhere/a")
    c.set("a", 7)
    assert Blackboard.get("/elsewhere/a") == 7 and c.get("a") == 7 and not Blackboard.exists("/ns/a")


def test_nested_names_and_the_activity_stream_take_py_trees_path():
    c = client(obj=Access.WRITE)

    class Box:
        v = 1

    c.set("obj", Box())
    assert c.get("obj.v") == 1
    Blackboard.enable_activity_stream(100)
    c.set("obj", Box())
    c.get("obj")
    kinds = [item.activity_type for item in Blackboard.activity_stream.data]
    assert kinds == [ActivityType.WRITE.value, ActivityType.ACCESSED.value]  # what py_trees logs for these two accesses


class Probe(LeanBehaviour):
    def __init__(self, results: list[object]) -> None:
        super().__init__("probe")
        self.results = results
        self.calls: list[str] = []

    def initialise(self) -> None:
        self.calls.append("initialise")

    def update(self) -> Status:
        self.calls.append("update")
        return self.results.pop(0)  # type: ignore[return-value]

    def terminate(self, new_status: Status) -> None:
        self.calls.append(f"terminate {new_status.name}")


@pytest.mark.parametrize("debug", [False, True], ids=["lean", "py_trees_debug"])
def test_lean_tick_runs_py_trees_lifecycle(debug, monkeypatch):
    if debug:
        monkeypatch.setattr(py_trees.logging, "level", py_trees.logging.Level.DEBUG)
    node = Probe([Status.RUNNING, Status.RUNNING, Status.SUCCESS, "nonsense", Status.FAILURE])
    statuses = []
    for _ in range(5):
        assert list(node.tick()) == [node]
        statuses.append(node.status)
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.SUCCESS, Status.INVALID, Status.FAILURE]
    assert node.calls == ["initialise", "update", "update", "update", "terminate SUCCESS", "initialise", "update",
                          "terminate INVALID", "initialise", "update", "terminate FAILURE"]
    node.stop(Status.INVALID)
    assert node.status == Status.INVALID and node.calls[-1] == "terminate INVALID"


def test_ocular_behaviours_use_the_key_client():
    class Node(OcularBehaviour):
        KEYS = {"a": "r", "b": "w"}

        def step(self) -> Status:
            self.write("b", self.read("a", 0) + 1)
            return Status.SUCCESS

    node = Node(context=OcularContext(namespace="/lean"))
    assert isinstance(node.blackboard, KeyClient)
    node.tick_once()
    assert node.status == Status.SUCCESS and Blackboard.get("/lean/b") == 1
    Blackboard.set("/lean/a", 41)
    node.tick_once()
    assert Blackboard.get("/lean/b") == 42
    with pytest.raises(AttributeError):
        node.blackboard.set("a", 0)  # a read key stays read-only



def test_ocular_behaviour_reads_and_writes_follow_the_client_routes():
    class Node(OcularBehaviour):
        KEYS = {"a": "w", "b": "r"}

        def step(self) -> Status:
            return Status.SUCCESS

    node = Node(context=OcularContext(namespace="/ns"), remap={"b": "other"})
    assert node.read("b", "unset") == "unset" and node.read("a") is None
    Blackboard.set("/ns/other", 3)
    node.write("a", 4)
    assert node.read("b") == 3 and node.read("a") == 4 and Blackboard.get("/ns/a") == 4
    with pytest.raises(AttributeError, match="does not have write access"):
        node.write("b", 0)  # a read key: py_trees' own error, also once its read route is known
    # a re-registration (here: a remap) is followed at once, not read from a remembered storage key
    node.blackboard.unregister_key("a", clear=False)
    with pytest.raises(AttributeError):
        node.write("a", 5)
    node.blackboard.register_key(key="a", access=Access.WRITE, remap_to="/elsewhere/a")
    node.write("a", 6)
    assert Blackboard.get("/elsewhere/a") == 6 and node.read("a") == 6 and Blackboard.get("/ns/a") == 4
    Blackboard.enable_activity_stream(100)  # with the activity stream on, py_trees logs every access
    node.write("a", 7)
    assert node.read("a") == 7
    kinds = [item.activity_type for item in Blackboard.activity_stream.data]
    assert ActivityType.WRITE.value in kinds and ActivityType.READ.value in kinds

@pytest.mark.parametrize("debug", [False, True], ids=["lean", "py_trees_debug"])
def test_lean_composites_stop_their_children_like_py_trees(debug, monkeypatch):
    from ocular_skill.tree.composites import Selector, Sequence

    if debug:
        monkeypatch.setattr(py_trees.logging, "level", py_trees.logging.Level.DEBUG)
    running, done = Probe([Status.RUNNING] * 3), Probe([Status.SUCCESS] * 3)
    seq = Sequence("seq", memory=False, children=[done, running])
    sel = Selector("sel", memory=False, children=[seq])
    sel.tick_once()
    assert (sel.status, seq.status, done.status, running.status) == (Status.RUNNING,) * 2 + (Status.SUCCESS,
                                                                                            Status.RUNNING)
    sel.stop(Status.INVALID)  # a pre-empting parent: every child down the tree is stopped
    assert {n.status for n in (sel, seq, done, running)} == {Status.INVALID}
    assert running.calls[-1] == "terminate INVALID" and done.calls[-1] == "terminate INVALID"
    assert isinstance(seq, py_trees.composites.Sequence) and isinstance(sel, py_trees.composites.Selector)


def test_the_shipped_tree_uses_the_lean_composites():
    from ocular_skill.tree import composites
    from ocular_skill.tree.subtree import create_subtree

    kinds = {type(n) for n in create_subtree(namespace="/lean_tree").iterate()}
    assert {composites.Sequence, composites.Selector} <= kinds
    assert py_trees.composites.Sequence not in kinds and py_trees.composites.Selector not in kinds


@pytest.mark.parametrize("debug", [False, True], ids=["lean", "py_trees_debug"])
@pytest.mark.parametrize("name", sorted(DECORATORS))
def test_lean_decorators_tick_and_stop_like_py_trees(name, debug, monkeypatch):
    if debug:
        monkeypatch.setattr(py_trees.logging, "level", py_trees.logging.Level.DEBUG)
    seen = []
    for cls in (getattr(py_trees.decorators, name), DECORATORS[name]):
        child = Probe([Status.RUNNING, Status.SUCCESS, Status.FAILURE, "nonsense", Status.RUNNING])
        node = cls(name="d", child=child)
        trace = []
        for _ in range(5):
            trace.append(([n.name for n in node.tick()], node.status, child.status, node.feedback_message))
        node.stop(Status.INVALID)  # pre-empted while the child runs: both stop
        trace.append((child.calls, node.status, child.status))
        seen.append(trace)
    assert seen[0] == seen[1]
    assert isinstance(DECORATORS[name](name="d", child=Probe([])), getattr(py_trees.decorators, name))


@pytest.mark.parametrize("debug", [False, True], ids=["lean", "py_trees_debug"])
def test_iterator_is_a_fresh_tick_after_each_stop(debug, monkeypatch):
    from ocular_skill.tree.composites import Sequence

    if debug:
        monkeypatch.setattr(py_trees.logging, "level", py_trees.logging.Level.DEBUG)
    leaf = Probe([Status.SUCCESS, Status.SUCCESS])
    seq = Sequence("seq", memory=False, children=[leaf])
    first = {node.name: node.iterator for node in (leaf, seq)}
    assert all(node.iterator is first[node.name] for node in (leaf, seq))  # kept until the next stop, as py_trees'
    seq.tick_once()  # both stopped with SUCCESS
    for node in (leaf, seq):
        fresh = node.iterator
        assert fresh is not first[node.name] and fresh is node.iterator
    assert [n.name for n in seq.iterator] == ["probe", "seq"]  # iterating it ticks the node, as py_trees' does
    assert seq.status == Status.SUCCESS


class Recorder:
    """Mixin recording initialise / update / terminate of any node into one log shared by the whole tree."""

    log: list[str]

    def initialise(self) -> None:
        self.log.append(f"{self.name} initialise")  # type: ignore[attr-defined]
        super().initialise()  # type: ignore[misc]

    def terminate(self, new_status: Status) -> None:
        self.log.append(f"{self.name} terminate {new_status.name}")  # type: ignore[attr-defined]
        super().terminate(new_status)  # type: ignore[misc]


class PlainProbe(py_trees.behaviour.Behaviour):
    """A plain py_trees leaf with scripted results (the reference trees are py_trees alone)."""

    def __init__(self, results: list[object]) -> None:
        super().__init__("probe")
        self.results = results

    def update(self) -> Status:
        return self.results.pop(0)  # type: ignore[return-value]


def _scripted_tree(kind: str, seed: int) -> tuple[py_trees.behaviour.Behaviour, list[str]]:
    """A three-level tree of Sequences, Selectors and a FailureIsSuccess over leaves with random statuses (now and
    then not a status at all), and the log every node records its lifecycle into. ``kind``: "py_trees" (py_trees'
    classes only) or "lean" (the lean classes, every third leaf a plain py_trees one)."""
    import random

    from ocular_skill.tree import composites

    rng = random.Random(seed)
    lean = kind == "lean"
    log: list[str] = []

    def recording(base: type, name: str, **kwargs: typing.Any) -> py_trees.behaviour.Behaviour:
        node = type(f"Recording{base.__name__}", (Recorder, base), {"log": log})(name=name, **kwargs)
        return typing.cast(py_trees.behaviour.Behaviour, node)

    seq = composites.Sequence if lean else py_trees.composites.Sequence
    sel = composites.Selector if lean else py_trees.composites.Selector
    failure_is_success = DECORATORS["FailureIsSuccess"] if lean else py_trees.decorators.FailureIsSuccess
    count = [0]

    def leaf() -> py_trees.behaviour.Behaviour:
        results: list[object] = [rng.choice([Status.SUCCESS] * 6 + [Status.FAILURE] * 3 + [Status.RUNNING] * 3
                                            + ["nonsense"]) for _ in range(40)]
        base = Probe if lean and count[0] % 3 else PlainProbe
        node = type(f"Recording{base.__name__}", (Recorder, base), {"log": log})(results)
        node.name = f"leaf{count[0]}"
        count[0] += 1
        return typing.cast(py_trees.behaviour.Behaviour, node)

    inner = [recording(seq, f"s{i}", memory=rng.random() < 0.5, children=[leaf() for _ in range(rng.randint(0, 3))])
             for i in range(3)]
    choice = recording(sel, "choice", memory=rng.random() < 0.5, children=[leaf() for _ in range(rng.randint(0, 3))])
    root = recording(seq, "root", memory=rng.random() < 0.5,
                     children=[inner[0], leaf(), recording(failure_is_success, "fis", child=inner[1]), choice])
    top = recording(sel, "sel", memory=rng.random() < 0.5, children=[root, inner[2]])
    return top, log


def _tick_trace(kind: str, seed: int, once: bool) -> list[object]:
    """Every node's status and current child after each of 30 ticks (a pre-emption after the 21st), the nodes each
    tick yielded (``once``: None, ticked by ``tick_once``) and the lifecycle log of the whole tree, in order."""
    top, log = _scripted_tree(kind, seed)
    trace: list[object] = []
    for tick in range(30):
        if once:
            top.tick_once()
            yielded = None
        else:
            yielded = [n.name for n in top.tick()]
        trace.append((yielded, [(n.name, n.status, getattr(n, "current_child", None) and n.current_child.name)
                                for n in top.iterate()]))
        if tick == 20:
            top.stop(Status.INVALID)  # a pre-emption half way
    trace.append(log)
    return trace


@pytest.mark.parametrize("seed", range(16))
def test_lean_composites_tick_exactly_as_py_trees(seed):
    assert _tick_trace("lean", seed, once=False) == _tick_trace("py_trees", seed, once=False)


@pytest.mark.parametrize("debug", [False, True], ids=["lean", "py_trees_debug"])
@pytest.mark.parametrize("seed", range(16))
def test_tick_once_without_generators_ends_as_the_generators_do(seed, debug, monkeypatch):
    if debug:
        monkeypatch.setattr(py_trees.logging, "level", py_trees.logging.Level.DEBUG)
    expected = [(None, step[1]) for step in _tick_trace("py_trees", seed, once=False)[:-1]]  # type: ignore[index]
    expected.append(_tick_trace("py_trees", seed, once=False)[-1])
    assert _tick_trace("lean", seed, once=True) == expected


def _tree_trace(tree_class: type[py_trees.trees.BehaviourTree]) -> tuple[object, ...]:
    """The handler calls, the lifecycle log and the final statuses of 20 ticks of a scripted lean tree in
    ``tree_class``."""
    top, log = _scripted_tree("lean", 3)
    tree = tree_class(top)
    calls: list[object] = []
    tree.add_pre_tick_handler(lambda t: calls.append(("pre", t.count)))
    tree.add_post_tick_handler(lambda t: calls.append(("post", t.count, t.root.status)))
    for _ in range(20):
        tree.tick(pre_tick_handler=lambda t: calls.append("once before"),
                  post_tick_handler=lambda t: calls.append("once after"))
    return calls, log, [(n.name, n.status) for n in top.iterate()], tree.count


def test_lean_behaviour_tree_ticks_as_py_trees():
    from ocular_skill.tree.behaviour_tree import LeanBehaviourTree

    assert _tree_trace(LeanBehaviourTree) == _tree_trace(py_trees.trees.BehaviourTree)
    assert _tree_trace(LeanBehaviourTree)[-1] == 20
    top, _ = _scripted_tree("lean", 3)
    tree = LeanBehaviourTree(top)
    snapshot = py_trees.visitors.SnapshotVisitor()
    tree.visitors.append(snapshot)  # with a visitor the tick is py_trees' own: it sees every node ticked
    tree.tick()
    assert top.id in snapshot.visited and len(snapshot.visited) > 1


def test_the_shipped_nodes_take_the_lean_tick_once():
    from ocular_skill.replay.driver import make_tree, replay_context

    nodes = list(make_tree(None, replay_context(namespace="/lean_once")).iterate())
    assert len(nodes) > 10 and all(lean_tick_once(node) for node in nodes)
    assert all(lean_tick_once(cls(name="d", child=Probe([]))) for cls in DECORATORS.values())
    assert not lean_tick_once(py_trees.composites.Sequence("plain", memory=False))


def _ticked_through_tick(node: py_trees.behaviour.Behaviour, seen: list[str]) -> py_trees.behaviour.Behaviour:
    """``node`` under a lean Selector, ticked once by tick_once and once by py_trees' generators; ``seen``
    must record the same both times."""
    from ocular_skill.tree import composites

    outer = composites.Selector("outer", memory=False, children=[node])
    outer.tick_once()
    once = list(seen)
    seen.clear()
    for _ in outer.tick():
        pass
    assert seen == once
    return outer


def test_tick_once_runs_an_overridden_tick():
    """A subclass overriding tick() alone, also under a class that overrides both (as RosSkill does), and a tick()
    set on the instance: tick_once goes through them, as py_trees' generators do."""
    from ocular_skill.tree import composites

    seen: list[str] = []

    class Traced(Probe):
        def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
            seen.append(self.name)
            yield from super().tick()

    class TracedSequence(composites.Sequence):
        def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
            seen.append(self.name)
            yield from super().tick()

    class Both(DECORATORS["Inverter"]):  # type: ignore[misc,valid-type]
        def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
            seen.append("both")
            yield from super().tick()

        def _tick_once(self) -> None:
            seen.append("both")
            super()._tick_once()

    class OverBoth(Both):
        def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
            seen.append("over")
            yield from super().tick()

    leaf = Traced([Status.SUCCESS] * 2)
    outer = _ticked_through_tick(TracedSequence("inner", memory=False, children=[leaf]), seen)
    assert seen == ["inner", "probe"] and outer.status == Status.SUCCESS and leaf.status == Status.SUCCESS
    seen.clear()
    _ticked_through_tick(OverBoth(name="over", child=Probe([Status.SUCCESS] * 2)), seen)
    assert seen == ["over", "both"]
    seen.clear()
    _ticked_through_tick(Both(name="both", child=Probe([Status.SUCCESS] * 2)), seen)
    assert seen == ["both"]
    seen.clear()
    probe = Probe([Status.SUCCESS] * 2)
    plain_tick = probe.tick

    def wrapped() -> typing.Iterator[py_trees.behaviour.Behaviour]:
        seen.append("wrapped")
        yield from plain_tick()

    probe.tick = wrapped  # type: ignore[method-assign]
    _ticked_through_tick(probe, seen)
    assert seen == ["wrapped"]


def test_code_after_a_deciding_yield_never_runs_in_tick_once_either():
    """py_trees' composites stop iterating a child's tick() once it yields itself with a status they decide on:
    tick_once stops there too."""
    from ocular_skill.tree import composites

    after: list[str] = []

    class Late(Probe):
        def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
            yield from super().tick()
            after.append(self.name)
            self.status = Status.SUCCESS

    for once in (False, True):
        late, later = Late([Status.FAILURE]), Probe([Status.SUCCESS])
        late.name, later.name = "late", "later"
        root = composites.Sequence("root", memory=False, children=[late, later])
        if once:
            root.tick_once()
        else:
            for _ in root.tick():
                pass
        assert (after, root.status, later.status) == ([], Status.FAILURE, Status.INVALID)
    late, later = Late([Status.SUCCESS]), Probe([Status.SUCCESS])  # a success: the sequence iterates on
    composites.Sequence("root", memory=False, children=[late, later]).tick_once()
    assert after == ["probe"]


def test_deferred_feedback_reads_as_the_formatted_message():
    node = Probe([Status.SUCCESS])
    assert node.feedback_message == ""
    node.defer_feedback("crop {}x{} (x{:.2f})", 128, 96, 1.4567)
    assert node._feedback == ("crop {}x{} (x{:.2f})", (128, 96, 1.4567))  # nothing formatted until read
    assert node.feedback_message == "crop 128x96 (x1.46)" and node.feedback_message is node.feedback_message
    node.defer_feedback("no {braces} to fill")  # without arguments the template is the message, as given
    assert node.feedback_message == "no {braces} to fill"
    node.feedback_message = "plain"
    assert node.feedback_message == "plain"


class Plain(LeanBehaviour):
    """A lean leaf without hooks of its own: its class has py_trees' empty initialise / terminate."""

    def update(self) -> Status:
        return Status.SUCCESS


def _hooked_tree(lean: bool, log: list[str]) -> py_trees.behaviour.Behaviour:
    """Selector(Sequence(FailureIsSuccess(leaf), leaf), leaf) of lean or py_trees nodes, each given initialise /
    terminate on the instance (as a spy or ``mock.patch.object`` does), the second leaf a stop too, logging into
    ``log``."""
    from ocular_skill.tree import composites

    leaves = [Plain(f"leaf{i}") if lean else PlainProbe([Status.SUCCESS] * 4) for i in range(3)]
    for i, leaf in enumerate(leaves):
        leaf.name = f"leaf{i}"
    decorator = (DECORATORS["FailureIsSuccess"] if lean else py_trees.decorators.FailureIsSuccess)(
        name="fis", child=leaves[0])
    sequence = (composites.Sequence if lean else py_trees.composites.Sequence)(
        name="seq", memory=False, children=[decorator, leaves[1]])
    root = (composites.Selector if lean else py_trees.composites.Selector)(
        name="root", memory=False, children=[sequence, leaves[2]])
    for node in root.iterate():
        node.initialise = lambda node=node: log.append(f"{node.name} initialise")  # type: ignore[method-assign]
        node.terminate = lambda status, node=node: log.append(  # type: ignore[method-assign]
            f"{node.name} terminate {status.name}")
    second, stop = leaves[1], leaves[1].stop
    second.stop = lambda status: (log.append(f"{second.name} stop {status.name}"), stop(status))  # type: ignore
    return root


def test_hooks_set_on_an_instance_are_called_though_its_class_has_the_empty_ones():
    """A hook set on an instance (a spy, ``mock.patch.object``) is called where py_trees calls it, by every lean
    node: any shortcut past py_trees' empty hooks must keep these calls."""
    logs: dict[bool, list[str]] = {True: [], False: []}
    for lean, log in logs.items():
        root = _hooked_tree(lean, log)
        for _ in range(2):
            root.tick_once()
        root.stop(Status.INVALID)
    assert logs[True] == logs[False]
    assert "leaf0 initialise" in logs[True] and "leaf1 terminate SUCCESS" in logs[True]
    assert "root initialise" in logs[True] and "leaf1 stop SUCCESS" in logs[True]
    assert logs[True][-1] == "root terminate INVALID"


def test_a_patched_lean_stop_is_called_when_a_leaf_finishes():
    """A leaf's tick stops it through whatever ``LeanBehaviour.stop`` holds (a spy), as py_trees' tick does."""
    from unittest import mock

    leaf = Plain("leaf")
    with mock.patch.object(LeanBehaviour, "stop", autospec=True, side_effect=LeanBehaviour.stop) as stop:
        leaf.tick_once()
    assert leaf.status == Status.SUCCESS and [c.args[1] for c in stop.call_args_list] == [Status.SUCCESS]
