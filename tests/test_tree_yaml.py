"""Tree files -> py_trees trees: structure, validation errors with positions, includes, subtrees, remaps,
registry entry points and the clock-aware decorators."""

from __future__ import annotations

import importlib.metadata
import sys
import textwrap
import warnings
from pathlib import Path
from typing import ClassVar

import py_trees
import pytest
from py_trees.common import ParallelPolicy, Status

from ocular_skill.behaviours.base import OcularBehaviour, OcularContext, Param
from ocular_skill.clock import ManualClock
from ocular_skill.tree import registry
from ocular_skill.tree.builtins import Timeout, Timer
from ocular_skill.tree.loader import build_tree, load_tree, release_tree
from ocular_skill.tree.registry import REQUIRED, Registry, UnknownTypeError
from ocular_skill.yamlsupport import YamlError, loads_marked

TREES = Path(__file__).parent / "trees"


class Probe(OcularBehaviour):
    """Test leaf: reads ``roi``, writes ``answer`` = gain * roi."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "gain": Param(float, 1.0, "multiplier"),
        "label": Param(str, "probe", "free text"),
    }
    KEYS: ClassVar[dict[str, str]] = {"roi": "r", "answer": "w"}

    def step(self) -> Status:
        roi = self.read("roi")
        if roi is None:
            return self.fail("no roi")
        self.write("answer", self.params["gain"] * roi)
        return self.succeed()


class NeedsThreshold(OcularBehaviour):
    PARAMS: ClassVar[dict[str, Param]] = {"threshold": Param(float, REQUIRED, "needed")}

    def step(self) -> Status:
        return Status.SUCCESS


@pytest.fixture
def reg() -> Registry:
    """A registry with the built-ins plus the test behaviours, and no entry points or ocular modules."""
    r = Registry(entry_point_group=None, behaviour_package=None)
    r.register("Probe")(Probe)
    r.register("NeedsThreshold")(NeedsThreshold)
    return r


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock(10.0)


@pytest.fixture
def context(clock: ManualClock) -> OcularContext:
    return OcularContext(clock=clock)


def write(tmp_path: Path, text: str, name: str = "tree.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def line_of(path: Path, needle: str) -> int:
    """1-based line of the first line containing ``needle``."""
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in {path}")


def load_error(path: Path, context: OcularContext, reg: Registry) -> YamlError:
    with pytest.raises(YamlError) as info:
        load_tree(path, context, registry=reg)
    return info.value


def tick(root: py_trees.behaviour.Behaviour) -> Status:
    root.tick_once()
    return root.status


# ------------------------------------------------------------------------------------------------------------
# structure
# ------------------------------------------------------------------------------------------------------------


def describe(node: py_trees.behaviour.Behaviour) -> tuple:
    """(class, name, salient settings, children) of a node, recursively."""
    cls = type(node)
    settings: dict = {}
    if isinstance(node, py_trees.composites.Sequence | py_trees.composites.Selector):
        settings["memory"] = node.memory
    if isinstance(node, py_trees.composites.Parallel):
        settings["policy"] = type(node.policy).__name__
        settings["synchronise"] = node.policy.synchronise
        if isinstance(node.policy, ParallelPolicy.SuccessOnSelected):
            settings["selected"] = [c.name for c in node.policy.children]
    for attr in ("num_failures", "num_success", "duration"):
        if hasattr(node, attr):
            settings[attr] = getattr(node, attr)
    if isinstance(node, py_trees.decorators.OneShot):
        settings["policy"] = node.policy.name
    return (f"{cls.__module__.split('.')[-1]}.{cls.__name__}", node.name, settings,
            [describe(c) for c in node.children])


def test_all_composites_and_decorators_build_the_expected_py_trees_structure(context, reg):
    root = load_tree(TREES / "all_nodes.yaml", context, registry=reg)
    expected = (
        "composites.Parallel", "Root", {"policy": "SuccessOnAll", "synchronise": False}, [
            ("composites.Sequence", "Seq", {"memory": True}, [
                ("decorators.Retry", "Retry", {"num_failures": 3}, [
                    ("behaviours.Failure", "Flaky", {}, [])]),
                ("decorators.Repeat", "Repeat", {"num_success": 2}, [
                    ("behaviours.Success", "Success", {}, [])]),
            ]),
            ("composites.Selector", "Sel", {"memory": False}, [
                ("decorators.Inverter", "Inverter", {}, [("behaviours.Success", "Never", {}, [])]),
                ("decorators.OneShot", "OneShot", {"policy": "ON_COMPLETION"}, [
                    ("behaviours.Running", "Once", {}, [])]),
                ("decorators.RunningIsSuccess", "RunningIsSuccess", {}, [
                    ("builtins.Timer", "Pause", {"duration": 1.0}, [])]),
            ]),
            ("composites.Parallel", "AnyOf", {"policy": "SuccessOnOne", "synchronise": False}, [
                ("builtins.Timeout", "Deadline", {"duration": 1.5}, [("behaviours.Running", "Slow", {}, [])]),
                ("decorators.EternalGuard", "Learning only", {}, [("behaviours.Success", "Guarded", {}, [])]),
            ]),
            ("composites.Parallel", "Picked", {"policy": "SuccessOnSelected", "synchronise": True,
                                               "selected": ["Left"]}, [
                ("behaviours.Success", "Left", {}, []),
                ("behaviours.Running", "Right", {}, []),
            ]),
        ],
    )
    assert describe(root) == expected
    # the Timeout and Timer are the clock-aware ones, on the context's clock
    deadline = next(n for n in root.iterate() if n.name == "Deadline")
    assert isinstance(deadline, Timeout) and deadline.clock is context.clock
    pause = next(n for n in root.iterate() if n.name == "Pause")
    assert isinstance(pause, Timer) and pause.clock is context.clock
    guard = next(n for n in root.iterate() if n.name == "Learning only")
    assert str(guard.guard_condition) == "mode == 'learn'"
    for node in root.iterate():
        assert all(child.parent is node for child in node.children)


def test_the_documented_example_builds(tmp_path, context):
    """The module docstring's example is real: it builds with the shipped behaviours."""
    import ocular_skill.tree.loader as tree_yaml

    example = tree_yaml.__doc__.split("Example::", 1)[1].split("\n\n", 2)[1]
    tree = write(tmp_path, example, "example.yaml")
    write(tmp_path, "type: Success\nname: Intake\n", "intake.yaml")
    root = load_tree(tree, context)
    assert [n.name for n in root.iterate()] == [
        "Intake", "Descriptors3D", "LearningCycle", "Timeout", "Learn", "EternalGuard", "Recognise", "Selector",
        "Ocular"]
    d3 = next(n for n in root.iterate() if n.name == "Descriptors3D")
    assert d3.params == {"rate_hz": 10.0, "match_next_tick": None}
    assert d3.key_names["features_3d"] == "learn_features_3d"
    release_tree(root)


def test_build_tree_from_plain_data_and_single_node_files(context, reg):
    root = build_tree({"type": "Inverter", "child": {"type": "Probe", "params": {"gain": 3}}}, context,
                      registry=reg)
    assert isinstance(root, py_trees.decorators.Inverter)
    assert root.children[0].params == {"gain": 3.0, "label": "probe"}
    with pytest.raises(YamlError, match=r"^<tree>: unknown node type 'Prob'"):
        build_tree({"root": {"type": "Prob"}}, context, registry=reg)


# ------------------------------------------------------------------------------------------------------------
# params
# ------------------------------------------------------------------------------------------------------------


def test_int_is_coerced_where_a_float_is_expected(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Probe
          params:
            gain: 2
            label: hello
    """)
    probe = load_tree(path, context, registry=reg)
    assert isinstance(probe, Probe)
    assert probe.params["gain"] == 2.0 and isinstance(probe.params["gain"], float)
    assert probe.params["label"] == "hello"


def test_string_for_a_float_is_an_error_with_its_line(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Sequence
          params: {memory: true}
          children:
            - type: Probe
              params:
                label: fine
                gain: "fast"
    """)
    err = load_error(path, context, reg)
    assert err.file == str(path)
    assert err.line == line_of(path, "gain:")
    assert err.column == 9
    assert "Probe.gain" in str(err) and "expected a number" in str(err)
    assert str(err).startswith(f"{path}:{err.line}:9:")


def test_bool_is_not_a_number_and_memory_must_be_a_bool(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Sequence
          params: {memory: "yes please"}
          children: [{type: Success}]
    """)
    err = load_error(path, context, reg)
    assert err.line == 4 and "Sequence.memory: expected true or false" in str(err)


def test_unknown_param_with_did_you_mean(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Probe
          params:
            gian: 2.0
    """)
    err = load_error(path, context, reg)
    assert err.line == line_of(path, "gian")
    assert "unknown parameter 'gian' for Probe (did you mean 'gain'?)" in str(err)
    assert "known: gain, label" in str(err)


def test_param_on_a_type_without_params(tmp_path, context, reg):
    path = write(tmp_path, """
        root: {type: Success, params: {colour: red}}
    """)
    assert "Success takes no parameters" in str(load_error(path, context, reg))


def test_missing_required_param(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Retry
          child: {type: Failure}
    """)
    err = load_error(path, context, reg)
    assert err.line == 3 and "Retry needs parameter(s) num_failures" in str(err)
    path = write(tmp_path, "root: {type: NeedsThreshold, params: {}}\n")
    assert "NeedsThreshold needs parameter(s) threshold" in str(load_error(path, context, reg))


def test_constructor_errors_are_located(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Retry
          params: {num_failures: 0}
          child: {type: Failure}
    """)
    err = load_error(path, context, reg)
    assert err.line == 3 and "cannot build Retry 'Retry'" in str(err) and "at least 1" in str(err)


# ------------------------------------------------------------------------------------------------------------
# types and structure errors
# ------------------------------------------------------------------------------------------------------------


def test_unknown_type_with_did_you_mean(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Sequence
          params: {memory: false}
          children:
            - type: Probe
            - type: Sequnce
              params: {memory: true}
              children: [{type: Success}]
    """)
    err = load_error(path, context, reg)
    assert err.line == line_of(path, "Sequnce") and err.column == 7
    assert "unknown node type 'Sequnce' (did you mean 'Sequence'?)" in str(err)


def test_import_paths_are_not_types(tmp_path, context, reg):
    path = write(tmp_path, "root: {type: py_trees.composites.Sequence, params: {memory: true}}\n")
    err = load_error(path, context, reg)
    assert "import paths are not allowed" in str(err) and "did you mean 'Sequence'" in str(err)


def test_unsafe_yaml_tags_are_refused(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: SetBlackboardVariable
          params: {key: x, value: !!python/object/apply:os.system ["true"]}
    """)
    err = load_error(path, context, reg)
    assert err.line == 4 and "invalid YAML" in str(err)


def test_unknown_node_key_with_did_you_mean(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Sequence
          params: {memory: true}
          chidren: [{type: Success}]
    """)
    err = load_error(path, context, reg)
    assert err.line == 5 and "unknown key 'chidren' in a node (did you mean 'children'?)" in str(err)


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("root:\n  type: Timeout\n  params: {duration: 1}\n", "Timeout is a decorator and needs child:", 2),
        ("root:\n  type: Inverter\n  children: [{type: Success}]\n", "Inverter is a decorator: give its one", 3),
        ("root:\n  type: Inverter\n  child: [{type: Success}]\n", "child: takes one node, not a list", 3),
        ("root:\n  type: Sequence\n  params: {memory: true}\n", "Sequence is a composite and needs children:", 2),
        ("root:\n  type: Selector\n  params: {memory: true}\n  children: []\n", "needs at least 1 child", 4),
        ("root:\n  type: Parallel\n  child: {type: Success}\n", "Parallel is a composite: list its nodes", 3),
        ("root:\n  type: Success\n  child: {type: Success}\n", "Success is a behaviour (a leaf) and takes no", 3),
        ("root:\n  type: Sequence\n  params: {memory: true}\n  children: [Success]\n",
         "children: item 1 of 1 is not a node (a mapping with type:", 4),
        ("root:\n  type: Sequence\n  params: {memory: true}\n  children:\n    - {type: Success}\n    -\n",
         "children: item 2 of 2 is not a node (a mapping with type:, subtree: or include:), got None (an empty '-'", 4),
    ],
)
def test_missing_or_misplaced_children(tmp_path, context, reg, text, message, line):
    path = write(tmp_path, text)
    err = load_error(path, context, reg)
    assert message in str(err)
    assert err.line == line and err.file == str(path)


def test_document_errors(tmp_path, context, reg):
    assert "has no root:" in str(load_error(write(tmp_path, "subtrees: {}\n"), context, reg))
    err = load_error(write(tmp_path, "roots: {type: Success}\n"), context, reg)
    assert "did you mean 'root'?" in str(err)
    assert "empty tree file" in str(load_error(write(tmp_path, "# nothing\n"), context, reg))
    with pytest.raises(YamlError, match="tree file not found"):
        load_tree(tmp_path / "missing.yaml", context, registry=reg)


def test_parallel_selected_must_name_children(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Parallel
          params: {policy: success_on_selected, selected: [Lefft]}
          children: [{type: Success, name: Left}, {type: Running, name: Right}]
    """)
    err = load_error(path, context, reg)
    assert "selected child 'Lefft' is not a child (did you mean 'Left'?)" in str(err) and err.line == 3


# ------------------------------------------------------------------------------------------------------------
# includes and subtrees
# ------------------------------------------------------------------------------------------------------------


def test_include_resolves_relative_to_the_including_file(tmp_path, monkeypatch, context, reg):
    monkeypatch.chdir(tmp_path)  # neither the working directory nor the top file's directory
    assert not (TREES / "leaf.yaml").exists()  # leaf.yaml exists only next to parts/part.yaml
    root = load_tree(TREES / "include_main.yaml", context, registry=reg)
    assert [c.name for c in root.children] == ["Part", "Part again", "Wait a bit"]
    part, again, wait = root.children
    assert part is not again and part.children[0] is not again.children[0]
    assert [c.name for c in part.children] == ["Leaf from parts"]
    assert isinstance(part.children[0], py_trees.behaviours.Success)
    assert isinstance(wait, Timer) and wait.duration == 0.5


def test_include_missing_file_is_located_at_the_include(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Inverter
          child: {include: nowhere.yaml}
    """)
    err = load_error(path, context, reg)
    assert err.line == 4 and err.file == str(path) and "tree file not found" in str(err)
    assert str(tmp_path / "nowhere.yaml") in str(err)


def test_include_cycle_names_both_files(context, reg):
    err = load_error(TREES / "cycle_a.yaml", context, reg)
    message = str(err)
    assert "include cycle" in message
    assert "cycle_a.yaml:5 includes cycle_b.yaml" in message
    assert "cycle_b.yaml:4 includes cycle_a.yaml" in message
    assert err.file.endswith("cycle_b.yaml") and err.line == 4


def test_subtree_cycle(tmp_path, context, reg):
    path = write(tmp_path, """
        subtrees:
          a: {type: Inverter, child: {subtree: b}}
          b: {type: Inverter, child: {subtree: a}}
        root: {subtree: a}
    """)
    err = load_error(path, context, reg)
    assert "subtree cycle" in str(err) and "uses subtree 'a'" in str(err) and "uses subtree 'b'" in str(err)


def test_named_subtrees_are_fresh_copies_with_renamed_roots(context, reg):
    root = load_tree(TREES / "subtrees.yaml", context, registry=reg)
    first, second, wait = root.children
    assert (first.name, second.name, wait.name) == ("First", "Second", "Timer")
    assert isinstance(first, py_trees.decorators.EternalGuard) and first is not second
    assert first.children[0] is not second.children[0] and isinstance(first.children[0], Timer)
    assert first.children[0].parent is first and second.children[0].parent is second


def test_unknown_subtree_name(tmp_path, context, reg):
    path = write(tmp_path, """
        subtrees:
          approach: {type: Success}
          retreat: {type: Failure}
        root:
          type: Selector
          params: {memory: false}
          children:
            - {subtree: aproach}
    """)
    err = load_error(path, context, reg)
    assert err.line == line_of(path, "aproach")
    assert "unknown subtree 'aproach' in this file (did you mean 'approach'?); defined: approach, retreat" in str(err)
    path = write(tmp_path, "root: {subtree: x}\n")
    assert "no subtrees: are defined" in str(load_error(path, context, reg))
    path = write(tmp_path, "root: {subtree: x, params: {a: 1}}\n")
    assert "params/children go in the subtree's definition" in str(load_error(path, context, reg))


# ------------------------------------------------------------------------------------------------------------
# remaps
# ------------------------------------------------------------------------------------------------------------


def test_remap_registers_and_uses_the_remapped_key(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Probe
          params: {gain: 2}
          remap: {roi: hand_roi, answer: /results/answer}
    """)
    probe = load_tree(path, context, registry=reg)
    assert probe.key_names == {"roi": "hand_roi", "answer": "/results/answer"}
    assert "/ocular/hand_roi" in probe.blackboard.read and "/ocular/roi" not in probe.blackboard.read
    assert "/results/answer" in probe.blackboard.write
    board = py_trees.blackboard.Client(name="test")
    board.register_key("/ocular/hand_roi", access=py_trees.common.Access.WRITE)
    board.register_key("/results/answer", access=py_trees.common.Access.READ)
    board.set("/ocular/hand_roi", 21.0)
    assert tick(probe) == Status.SUCCESS
    assert board.get("/results/answer") == 42.0


def test_remap_of_an_undeclared_key_is_an_error(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Probe
          remap:
            roi: hand_roi
            anser: out
    """)
    err = load_error(path, context, reg)
    assert err.line == line_of(path, "anser")
    assert "cannot remap 'anser': not a declared key of Probe (did you mean 'answer'?); declared: roi, answer" \
        in str(err)
    path = write(tmp_path, "root: {type: Success, remap: {a: b}}\n")
    assert "Success declares no blackboard keys" in str(load_error(path, context, reg))
    path = write(tmp_path, "root: {type: Probe, remap: {roi: 'not a key!'}}\n")
    assert "remap target for 'roi' must be a blackboard key" in str(load_error(path, context, reg))


def test_failed_build_releases_blackboard_clients(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: Sequence
          params: {memory: true}
          children:
            - {type: Probe, name: Kept}
            - {type: Nope}
    """)
    before = set(py_trees.blackboard.Blackboard.clients.values())
    load_error(path, context, reg)
    assert set(py_trees.blackboard.Blackboard.clients.values()) == before
    root = build_tree(loads_marked("type: Probe\nname: Again\n"), context, registry=reg)
    release_tree(root)
    assert "Again" not in py_trees.blackboard.Blackboard.clients.values()


# ------------------------------------------------------------------------------------------------------------
# clock-aware decorators and blackboard conditions
# ------------------------------------------------------------------------------------------------------------


def test_timeout_uses_the_context_clock_and_fires_exactly_at_its_duration(tmp_path, clock, context, reg):
    path = write(tmp_path, """
        root:
          type: Timeout
          params: {duration: 2}
          child: {type: Running, name: Forever}
    """)
    timeout = load_tree(path, context, registry=reg)
    child = timeout.children[0]
    assert tick(timeout) == Status.RUNNING  # entered at t=10: deadline 12
    clock.set(11.999)
    assert tick(timeout) == Status.RUNNING and child.status == Status.RUNNING
    clock.set(12.0)  # real time has hardly moved: only the injected clock can make this fire
    assert tick(timeout) == Status.FAILURE
    assert child.status == Status.INVALID and "timed out" in timeout.feedback_message
    clock.set(13.0)  # re-entered: a fresh 2 s
    assert tick(timeout) == Status.RUNNING
    clock.set(14.999)
    assert tick(timeout) == Status.RUNNING
    clock.set(15.0)
    assert tick(timeout) == Status.FAILURE


def test_timeout_reflects_a_child_that_finishes_in_time(clock, context, reg):
    root = build_tree({"type": "Timeout", "params": {"duration": 1.0},
                       "child": {"type": "TickCounter", "params": {"duration": 1}}}, context, registry=reg)
    assert tick(root) == Status.RUNNING
    clock.advance(0.5)
    assert tick(root) == Status.SUCCESS


def test_timer_runs_for_its_duration_on_the_context_clock(clock, context, reg):
    timer = build_tree({"type": "Timer", "params": {"duration": 0.25}}, context, registry=reg)
    assert tick(timer) == Status.RUNNING
    clock.set(10.2)
    assert tick(timer) == Status.RUNNING
    clock.set(10.25)
    assert tick(timer) == Status.SUCCESS
    with pytest.raises(YamlError, match="duration must be a finite number >= 0"):
        build_tree({"type": "Timer", "params": {"duration": -1}}, context, registry=reg)


def _board(*keys: str) -> py_trees.blackboard.Client:
    board = py_trees.blackboard.Client(name="test writer")
    for key in keys:
        board.register_key(key, access=py_trees.common.Access.WRITE)
    return board


def test_eternal_guard_condition_from_yaml(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: EternalGuard
          params: {key: mode, op: "==", value: learn}
          child: {type: Running, name: Learner}
    """)
    guard = load_tree(path, context, registry=reg)
    learner = guard.children[0]
    assert tick(guard) == Status.FAILURE and learner.status == Status.INVALID  # key missing: condition false
    board = _board("/ocular/mode")
    board.set("/ocular/mode", "learn")
    assert tick(guard) == Status.RUNNING and learner.status == Status.RUNNING
    board.set("/ocular/mode", "recognise")
    assert tick(guard) == Status.FAILURE and learner.status == Status.INVALID


def test_eternal_guard_with_ordering_and_membership_operators(context, reg):
    board = _board("/ocular/confidence", "/ocular/label")

    def guard(key: str, op: str, value: object) -> py_trees.behaviour.Behaviour:
        return build_tree({"type": "EternalGuard", "params": {"key": key, "op": op, "value": value},
                           "child": {"type": "Success"}}, context, registry=reg)

    high = guard("confidence", ">=", 0.5)
    board.set("/ocular/confidence", 0.7)
    assert tick(high) == Status.SUCCESS
    board.set("/ocular/confidence", "n/a")  # mismatched types compare false, never raise mid-tick
    assert tick(high) == Status.FAILURE
    known = guard("/ocular/label", "in", ["milk", "cup"])
    board.set("/ocular/label", "cup")
    assert tick(known) == Status.SUCCESS
    unknown = guard("label", "not in", ["milk", "cup"])
    assert tick(unknown) == Status.FAILURE


def test_guard_operator_and_key_are_validated(tmp_path, context, reg):
    path = write(tmp_path, """
        root:
          type: EternalGuard
          params:
            key: mode
            op: "=~"
            value: learn
          child: {type: Success}
    """)
    err = load_error(path, context, reg)
    assert err.line == line_of(path, "op:") and "expected one of '=='" in str(err) and "'not in'" in str(err)
    path = write(tmp_path, "root: {type: EternalGuard, params: {key: a.__class__, value: 1}, child: {type: Running}}")
    assert "expected a blackboard key" in str(load_error(path, context, reg))


def test_set_and_check_blackboard_variables(context, reg):
    root = build_tree({
        "type": "Sequence", "params": {"memory": False}, "children": [
            {"type": "SetBlackboardVariable", "params": {"key": "count", "value": 3}},
            {"type": "CheckBlackboardVariableValue", "params": {"key": "count", "op": ">", "value": 2}},
            {"type": "CheckBlackboardVariableExists", "params": {"key": "/ocular/count"}},
        ],
    }, context, registry=reg)
    assert tick(root) == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get("/ocular/count") == 3
    check = build_tree({"type": "CheckBlackboardVariableValue", "params": {"key": "count", "op": "<", "value": 2}},
                       context, registry=reg)
    assert tick(check) == Status.FAILURE


# ------------------------------------------------------------------------------------------------------------
# registry: registration API and entry points
# ------------------------------------------------------------------------------------------------------------


def test_registration_errors(reg):
    with pytest.raises(registry.RegistryError, match="already registered"):
        reg.register("Sequence")(Probe)
    with pytest.raises(registry.RegistryError, match="already registered"):
        reg.register("Probe")(NeedsThreshold)
    reg.register("Probe")(Probe)  # the same class again is harmless
    with pytest.raises(registry.RegistryError, match="not a py_trees Behaviour"):
        reg.register("Thing")(dict)
    bad_keys = type("BadKeys", (Probe,), {"KEYS": {"roi": "read"}})
    with pytest.raises(registry.RegistryError, match=r"BadKeys.KEYS\['roi'\] must be one of r, w, rw"):
        reg.register("BadKeys")(bad_keys)
    for cleared in ("roi", "elsewhere"):  # read only / not declared: cannot be the behaviour's output to clear
        bad_clear = type("BadClear", (Probe,), {"CLEARED_ON_FAILURE": ("answer", cleared)})
        with pytest.raises(registry.RegistryError,
                           match=rf"BadClear.CLEARED_ON_FAILURE names '{cleared}', which its KEYS do not declare"):
            reg.register("BadClear")(bad_clear)
    with pytest.raises(registry.RegistryError, match=r"BadClear\.CLEARED_ON_FAILURE must be a tuple of keys"):
        reg.register("BadClear")(type("BadClear", (Probe,), {"CLEARED_ON_FAILURE": "answer"}))
    with pytest.raises(registry.RegistryError, match="identifiers"):
        reg.register("my.Probe")(Probe)
    with pytest.raises(UnknownTypeError, match="did you mean 'Probe'"):
        reg.get("Prboe")


def test_register_factory_for_leaves_and_decorators(context):
    r = Registry(entry_point_group=None, behaviour_package=None)
    calls = []

    def make_flag(name, context, value):
        calls.append((name, context, value))
        return py_trees.behaviours.Success(name=name)

    def make_twice(name, context, child, times):
        return py_trees.decorators.Repeat(name=name, child=child, num_success=times)

    r.register_factory("Flag", make_flag, {"value": Param(int, 7, "a number")})
    r.register_factory("Twice", make_twice, {"times": Param(int, 2, "repeats")}, kind=registry.DECORATOR)
    root = build_tree({"type": "Twice", "child": {"type": "Flag", "name": "F"}}, context, registry=r)
    assert calls == [("F", context, 7)]  # declared defaults are passed to factories
    assert isinstance(root, py_trees.decorators.Repeat) and root.num_success == 2
    assert r.get("Twice").kind == "decorator" and "Flag" in r.names()


class _FakeEntryPoints:
    """Stands in for importlib.metadata.entry_points, counting calls."""

    def __init__(self, *specs: tuple[str, str]) -> None:
        self.calls = 0
        self.eps = [importlib.metadata.EntryPoint(name=n, value=v, group=registry.ENTRY_POINT_GROUP)
                    for n, v in specs]

    def __call__(self, group: str | None = None, **kwargs: object) -> list:
        self.calls += 1
        return [ep for ep in self.eps if ep.group == group]


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    """An importable directory for fake plugin modules; the global type table is restored afterwards."""
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_DECLARED", dict(registry._DECLARED))
    yield tmp_path
    for name in [m for m in sys.modules if m.startswith("fake_ocular_")]:
        del sys.modules[name]


PLUGIN_SOURCE = '''
from py_trees.common import Status
from ocular_skill.behaviours.base import OcularBehaviour, Param
from ocular_skill.tree.registry import register


class Wave(OcularBehaviour):
    PARAMS = {"hand": Param(str, "right", "which hand")}
    KEYS = {"gesture": "w"}

    def step(self):
        return Status.SUCCESS


@register("SelfRegistered")
class SelfRegistered(OcularBehaviour):
    def step(self):
        return Status.SUCCESS


def not_a_behaviour():
    pass
'''


def test_entry_points_are_loaded_once_and_lazily(plugin_dir, monkeypatch, context):
    (plugin_dir / "fake_ocular_plugin.py").write_text(PLUGIN_SOURCE)
    fake = _FakeEntryPoints(
        ("Wave", "fake_ocular_plugin:Wave"),  # a class: registered under the entry point's name
        ("fake_module", "fake_ocular_plugin"),  # a module: importing it registered SelfRegistered
        ("SelfRegistered", "fake_ocular_plugin:SelfRegistered"),  # registered itself: no duplicate
    )
    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    r = Registry(behaviour_package=None)
    assert fake.calls == 0 and "fake_ocular_plugin" not in sys.modules
    assert r.get("Wave").keys == {"gesture": "w"}
    assert "SelfRegistered" in r.names() and r.load_errors() == {}
    r.get("Sequence")
    assert fake.calls == 1
    root = build_tree({"type": "Wave", "params": {"hand": "left"}, "remap": {"gesture": "wave"}}, context,
                      registry=r)
    assert type(root).__name__ == "Wave" and root.params == {"hand": "left"}
    assert root.key_names == {"gesture": "wave"} and root.context is context


def test_a_broken_entry_point_is_named_and_does_not_break_the_built_ins(plugin_dir, monkeypatch, tmp_path,
                                                                        context):
    (plugin_dir / "fake_ocular_plugin.py").write_text(PLUGIN_SOURCE)
    fake = _FakeEntryPoints(
        ("Broken", "fake_ocular_missing_module:Thing"),
        ("Func", "fake_ocular_plugin:not_a_behaviour"),
        ("Sequence", "fake_ocular_plugin:Wave"),  # may not replace a built-in
        ("Wave", "fake_ocular_plugin:Wave"),
    )
    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    r = Registry(behaviour_package=None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        errors = r.load_errors()
    assert len(caught) == 3 and all(w.category is RuntimeWarning for w in caught)
    assert "entry point 'Broken = fake_ocular_missing_module:Thing' failed to load" in str(caught[0].message)
    assert set(errors) == {
        "entry point 'Broken = fake_ocular_missing_module:Thing'",
        "entry point 'Func = fake_ocular_plugin:not_a_behaviour'",
        "entry point 'Sequence = fake_ocular_plugin:Wave'",
    }
    assert "ModuleNotFoundError" in errors["entry point 'Broken = fake_ocular_missing_module:Thing'"]
    assert "already registered by built-in Sequence" in errors["entry point 'Sequence = fake_ocular_plugin:Wave'"]
    assert r.get("Sequence").origin == "built-in Sequence" and "Wave" in r.names() and "Timeout" in r.names()
    path = write(tmp_path, "root:\n  type: Broken\n")
    with pytest.raises(YamlError) as info:
        load_tree(path, context, registry=r)
    assert info.value.line == 2
    assert "entry point 'Broken = fake_ocular_missing_module:Thing' failed to load: ModuleNotFoundError" \
        in str(info.value)


def test_ocular_behaviour_modules_are_imported_lazily(plugin_dir, monkeypatch):
    pkg = plugin_dir / "fake_ocular_behaviours"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "good.py").write_text(PLUGIN_SOURCE.replace("SelfRegistered", "FromPackage"))
    (pkg / "bad.py").write_text("raise ImportError('needs a camera driver')\n")
    r = Registry(entry_point_group=None, behaviour_package="fake_ocular_behaviours")
    assert "fake_ocular_behaviours.good" not in sys.modules
    with pytest.warns(RuntimeWarning, match="fake_ocular_behaviours.bad"):
        assert "FromPackage" in r.names()
    assert r.load_errors() == {"module fake_ocular_behaviours.bad": "ImportError: needs a camera driver"}
    with pytest.raises(UnknownTypeError, match=r"failed to load: module fake_ocular_behaviours\.bad"):
        r.get("WaveHello")


def test_default_registry_has_the_built_ins_and_clock_aware_timeout():
    names = registry.names()
    for name in ("Sequence", "Selector", "Parallel", "Timeout", "Retry", "Repeat", "Inverter", "EternalGuard",
                 "OneShot", "Success", "Failure", "Running", "CheckBlackboardVariableValue",
                 "SetBlackboardVariable", "Timer"):
        assert name in names
    assert registry.get("Timeout").factory.__module__ == "ocular_skill.tree.builtins"
    assert {"Timeout", "Timer"} <= set(registry.builtin_names())


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0])
def test_clock_aware_durations_must_be_finite_and_non_negative(bad):
    with pytest.raises(ValueError, match="finite number >= 0"):
        Timer(name="t", duration=bad, clock=ManualClock())
    with pytest.raises(ValueError, match="finite number >= 0"):
        Timeout(name="t", child=py_trees.behaviours.Success(name="s"), duration=bad, clock=ManualClock())
