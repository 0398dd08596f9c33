"""Every tree shipped in trees/ loads, passes ``ocular tree check`` and renders; trees/ocular.yaml is exactly the
tree ``ocular_skill.create_subtree`` builds in Python."""

from __future__ import annotations

import shutil
from pathlib import Path

import py_trees
import pytest

from ocular_skill import cli, create_subtree
from ocular_skill.behaviours.base import OcularBehaviour, OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.tree.loader import load_tree, release_tree

TREES = Path(__file__).resolve().parent.parent / "trees"
SHIPPED = sorted(TREES.glob("*.yaml"))


def structure(node: py_trees.behaviour.Behaviour) -> tuple:
    """(class, name, params, remaps, children) all the way down: what two builds of one tree must share."""
    params: dict = {}
    remaps: dict = {}
    if isinstance(node, OcularBehaviour):
        params, remaps = dict(node.params), dict(node.key_names)
    elif isinstance(node, py_trees.composites.Sequence | py_trees.composites.Selector):
        params = {"memory": node.memory}
    kind = f"{type(node).__module__}.{type(node).__qualname__}"
    return kind, node.name, params, remaps, tuple(structure(c) for c in node.children)


def test_the_shipped_trees_are_the_expected_ones():
    assert {p.name for p in SHIPPED} >= {"ocular.yaml", "recognise_only.yaml", "learn_only.yaml",
                                         "ocular_supervised.yaml"}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_tree_loads(path, ocular_clock):
    context = OcularContext(clock=ocular_clock, namespace="/shipped")
    root = load_tree(path, context)
    nodes = list(root.iterate())
    assert len(nodes) >= 5
    types = {type(n).__name__ for n in nodes}
    assert {"FrameIntake", "Gesture", "Roi3D"} <= types
    assert all(n.context is context for n in nodes if isinstance(n, OcularBehaviour))
    release_tree(root)


def test_ocular_yaml_is_the_python_subtree():
    from_yaml = load_tree(TREES / "ocular.yaml", OcularContext(clock=ManualClock(), namespace="/a"))
    from_python = create_subtree(clock=ManualClock(), namespace="/b")
    assert structure(from_yaml) == structure(from_python)
    # the comparison itself can fail: a different param, name or order shows up
    recognise_only = load_tree(TREES / "recognise_only.yaml", OcularContext(clock=ManualClock(), namespace="/c"))
    assert structure(recognise_only) != structure(from_python)
    learning = next(n for n in from_yaml.iterate() if n.name == "LearningCycle")
    assert structure(learning)[:3] == ("ocular_skill.behaviours.learning.LearningCycle", "LearningCycle",
                                       {"views": None, "view_interval": None, "timeout": None})


def test_recognise_only_never_learns_and_learn_only_never_recognises():
    ctx = OcularContext(clock=ManualClock(), namespace="/d")
    names = {p.stem: {type(n).__name__ for n in load_tree(p, ctx).iterate()} for p in SHIPPED}
    assert "LearningCycle" not in names["recognise_only"] and "Recognise" in names["recognise_only"]
    assert "LearningCycle" in names["learn_only"] and not {"Recognise", "Vote", "PublishResult"} & names["learn_only"]
    assert "EternalGuard" in names["ocular_supervised"]


@pytest.fixture
def ocular(monkeypatch, capsys):
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("tree",))

    def run(*args: object) -> tuple[int, str, str]:
        code = cli.main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_ocular_tree_check_accepts_every_shipped_tree(path, ocular):
    code, out, err = ocular("tree", "check", path)
    assert code == 0, err
    assert f"{path}: OK (" in out and ("LearningCycle" in out or "Recognise" in out)
    assert "warning" not in err  # no behaviour module failed to load


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_ocular_tree_render_writes_dot_for_every_shipped_tree(path, ocular, tmp_path):
    out_file = tmp_path / f"{path.stem}.dot"
    code, _, err = ocular("tree", "render", path, "-o", out_file, "--blackboard")
    assert code == 0, err
    text = out_file.read_text()
    assert text.lstrip().startswith(("digraph", "strict digraph")) and "FrameIntake" in text
    if "LearningCycle" in text:
        assert "pending_label" in text  # --blackboard drew the declared keys


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' is not installed")
def test_ocular_tree_render_svg(ocular, tmp_path):
    out_file = tmp_path / "ocular.svg"
    code, _, err = ocular("tree", "render", TREES / "ocular.yaml", "-o", out_file)
    assert code == 0, err
    assert "<svg" in out_file.read_text()
