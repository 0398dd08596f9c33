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
