"""Tree and config YAML as a robotics engineer edits it (review r20, review_tree): what the loader refuses at
load, located, instead of failing mid-tick or later."""

from __future__ import annotations

import py_trees
import pytest

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig
from ocular_skill.tree.loader import build_tree, release_tree
from ocular_skill.yamlsupport import YamlError, loads_marked


@pytest.fixture
def context() -> OcularContext:
    return OcularContext(config=OcularConfig(), clock=ManualClock(), namespace="/review")


def _build(text: str, context: OcularContext) -> py_trees.behaviour.Behaviour:
    return build_tree(loads_marked(text, "t.yaml"), context, "t.yaml")


def _error(text: str, context: OcularContext) -> YamlError:
    with pytest.raises(YamlError) as err:
        _build(text, context)
    return err.value


# -- a writer's key is a whole variable, not an attribute (#2) -------------------------------------------------
@pytest.mark.parametrize("node", [
    "{type: SetBlackboardVariable, params: {key: status.last, value: 3}}",
    "{type: StatusToBlackboard, params: {key: status.last}, child: {type: Success}}",
])
def test_a_writer_refuses_an_attribute_key_at_load(node, context):
    e = _error(f"root: {node}\n", context)
    assert e.line == 1 and "cannot write to an attribute ('status.last'); name the key" in e.message, str(e)


def test_a_writer_of_a_whole_key_still_ticks(context):
    root = _build("root: {type: SetBlackboardVariable, params: {key: status, value: 3}}\n", context)
    root.tick_once()
    assert root.status == py_trees.common.Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get("/review/status") == 3
    release_tree(root)


# -- one node's declared keys keep distinct blackboard keys (#3) -----------------------------------------------
@pytest.mark.parametrize(("remap", "words"), [
    ("{roi_2d: roi_3d}", "cannot remap 'roi_2d' to 'roi_3d': that is Roi2D's key 'roi_3d' (not remapped)"),
    ("{roi_2d: /review/roi_3d}", "cannot remap 'roi_2d' to '/review/roi_3d': that is Roi2D's key 'roi_3d'"),
    ("{roi_3d: x, roi_2d: x}", "cannot remap 'roi_2d' to 'x': that is Roi2D's key 'roi_3d' (remapped to 'x')"),
])
def test_a_remap_onto_another_key_of_the_node_is_refused_where_it_is(remap, words, context):
    text = ("root:\n  type: Sequence\n  params: {memory: false}\n  children:\n    - {type: Success}\n"
            f"    - type: Roi2D\n      remap: {remap}\n    - {{type: Succes}}\n")
    e = _error(text, context)
    assert e.line == 7 and words in e.message, str(e)
    assert _build(text.replace(f"remap: {remap}", "remap: {roi_2d: crop}").replace("Succes}", "Success}"),
                  context) is not None  # and nothing of the failed build was left registered


def test_release_tolerates_a_client_that_reads_and_writes_one_key(context):
    from ocular_skill.behaviours.roi import Roi2D

    node = Roi2D(context=context, remap={"roi_2d": "roi_3d"})  # Python may do it; py_trees unregisters it twice
    release_tree(node)
    assert node.blackboard.unique_identifier not in py_trees.blackboard.Blackboard.clients
    assert "/review/roi_3d" not in py_trees.blackboard.Blackboard.metadata


# -- --set overrides are applied together and checked once (#9) ------------------------------------------------
@pytest.mark.parametrize("sets", [["learning.timeout=60", "learning.views=40"],
                                  ["learning.views=40", "learning.timeout=60"],
                                  ["vote.window=1", "vote.min_frames=2"], ["vote.min_frames=2", "vote.window=1"]])
def test_set_overrides_are_checked_together_in_any_order(sets):
    from ocular_skill.cli.bench_accuracy import apply_sets

    cfg = apply_sets(OcularConfig(), sets)
    assert (cfg.learning.views, cfg.learning.timeout) in ((40, 60.0), (5, 30.0))
    assert (cfg.vote.window, cfg.vote.min_frames) in ((1, 2), (15, 5))


@pytest.mark.parametrize(("sets", "words"), [
    (["__class__.roi=1"], "--set __class__.roi=1: expected SECTION.KEY=VALUE with a known key"),
    (["learning.veiws=3"], "with a known key (did you mean 'learning.views'?)"),
    (["learning.views=40"], "learning: 40 views 1 s apart take 39 s, not less than timeout 30 s"),
    (["vote.window=x"], "parameter 'vote.window': expected an integer, got 'x'"),
    (["vote.window=[1"], "--set vote.window=[1: invalid YAML"),
])
def test_a_bad_set_override_is_a_user_error(sets, words):
    from ocular_skill.cli import UserError
    from ocular_skill.cli.bench_accuracy import apply_sets

    with pytest.raises(UserError) as err:
        apply_sets(OcularConfig(), sets)
    assert words in str(err.value)


# -- YAML 1.2 exponent floats (#5) -----------------------------------------------------------------------------
def test_exponent_floats_read_as_numbers():
    import yaml

    data = loads_marked("[1e-3, 5e-1, 1.5e2, 1E5, -2e+2, .5e1, 1.0e+2, '1e-3', 1e5x, e5, 1e]\n")
    assert data == [0.001, 0.5, 150.0, 100000.0, -200.0, 5.0, 100.0, "1e-3", "1e5x", "e5", "1e"]
    assert all(type(v) is float for v in data[:7])
    assert yaml.safe_load("1e-3") == "1e-3"  # PyYAML's own SafeLoader is left as it is


def test_an_exponent_in_a_typed_field_and_a_condition_is_a_number(tmp_path, context):
    from ocular_skill.config import load_config

    path = tmp_path / "c.yaml"
    path.write_text("intake:\n  max_age: 5e-1\nlearning:\n  timeout: 1.5e2\n")
    cfg = load_config(path)
    assert (cfg.intake.max_age, cfg.learning.timeout) == (0.5, 150.0)
    root = _build("root: {type: CheckBlackboardVariableValue, params: {key: score, op: '<', value: 1e-3}}\n", context)
    py_trees.blackboard.Blackboard.set("/review/score", 0.0005)
    root.tick_once()
    assert root.status == py_trees.common.Status.SUCCESS
    release_tree(root)


def test_a_name_that_reads_as_a_number_says_to_quote_it(tmp_path, context):
    from ocular_skill.config import load_config

    e = _error("root: {type: Success, name: 1e5}\n", context)
    assert "name: must be a non-empty string, got 100000.0" in e.message and "quote the text" in e.message, str(e)
    assert _build("root: {type: Success, name: '1e5'}\n", context).name == "1e5"
    path = tmp_path / "c.yaml"
    path.write_text("learning:\n  name_prefix: 1e5\n")
    with pytest.raises(YamlError) as err:
        load_config(path)
    assert err.value.line == 2 and "expected a string, got 100000.0 (YAML reads an unquoted number" in str(err.value)


# -- a NaN condition value could never hold (#6) ---------------------------------------------------------------
@pytest.mark.parametrize("node", [
    "{type: EternalGuard, params: {key: score, value: .nan}, child: {type: Success}}",
    "{type: CheckBlackboardVariableValue, params: {key: score, op: '!=', value: .nan}}",
    "{type: WaitForBlackboardVariableValue, params: {key: score, op: in, value: [1, [2, .NaN]]}}",
])
def test_a_nan_condition_value_is_refused_at_load(node, context):
    e = _error(f"root: {node}\n", context)
    assert e.line == 1 and ".value: NaN compares unequal to everything" in e.message, str(e)


def test_a_condition_on_shared_values_is_checked_once(context):
    from ocular_skill.tree.conditions import BlackboardKey, Condition

    value: list = [0.5]
    for _ in range(40):  # 2**40 paths through the shared lists
        value = [value, value]
    assert Condition(BlackboardKey("k"), "in", value).value is value
    with pytest.raises(ValueError, match="NaN"):
        Condition(BlackboardKey("k"), "==", float("nan"))


# -- YAML merge keys as PyYAML resolves them (#7) --------------------------------------------------------------
MERGES = {
    "subtrees:\n  base: &n {type: Sequence, name: Base, params: {memory: true}}\nroot:\n  <<: *n\n  name: Copy\n":
        {"type": "Sequence", "name": "Copy", "params": {"memory": True}},
    "a: &a {type: Success, name: A}\nb: &b {type: Failure, name: B}\nroot: {<<: [*a, *b]}\n":
        {"type": "Success", "name": "A"},
    "a: &a {x: 1}\nroot: {y: 2, <<: *a, x: 3}\n": {"x": 3, "y": 2},
    # a merge source with a merge of its own, defined inside the mapping that merges it (flattened before it is built)
    "base: &b {x: 1, y: 1}\nroot:\n  defs: &m\n    <<: *b\n    x: 2\n  <<: *m\n":
        {"x": 2, "y": 1, "defs": {"x": 2, "y": 1}},
}


@pytest.mark.parametrize("text", MERGES)
def test_merge_keys_resolve_as_pyyaml_does(text):
    import yaml

    assert loads_marked(text, "t.yaml")["root"] == MERGES[text] == yaml.safe_load(text)["root"]


@pytest.mark.parametrize(("text", "where", "words"), [
    ("a: &a {x: 1}\nroot: {<<: *a, x: 2, x: 3}\n", (2, 22), "duplicate key 'x'"),
    ("a: &a {x: 1}\nb: &b {y: 1}\nroot:\n  <<: *a\n  <<: *b\n", (5, 3), "duplicate key '<<'"),
    ("a: &a {x: 1}\nroot:\n  defs: &m {x: 1, x: 2}\n  <<: *m\n", (3, 19), "duplicate key 'x'"),
    ("a: &a {x: 1}\nb: &b {y: 1}\nroot:\n  defs: &m {<<: *a, <<: *b}\n  <<: *m\n", (4, 21), "duplicate key '<<'"),
])
def test_a_key_written_twice_in_one_mapping_is_still_a_duplicate(text, where, words):
    with pytest.raises(YamlError) as err:
        loads_marked(text, "t.yaml")
    assert (err.value.line, err.value.column) == where and words in err.value.message, str(err.value)


# -- a type that is no identifier is not called an import path (#10) -------------------------------------------
@pytest.mark.parametrize(("type_name", "why", "near"), [
    ("Failure-Is-Success", "node type names are letters, digits and _ only", "FailureIsSuccess"),
    ('"Success "', "node type names are letters, digits and _ only", "Success"),
    ("py_trees.composites.Sequence", "import paths are not allowed", "Sequence"),
    ("os:system", "import paths are not allowed", None),
])
def test_a_type_that_is_not_an_identifier_says_why(type_name, why, near, context):
    e = _error(f"root: {{type: {type_name}}}\n", context)
    assert e.line == 1 and f"is not a registered name; {why}" in e.message, str(e)
    assert (f"(did you mean '{near}'?)" in e.message) if near else ("import paths" in e.message), str(e)
