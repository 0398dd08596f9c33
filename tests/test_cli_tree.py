"""``ocular tree check`` / ``ocular tree render`` on fixture trees: output, files, exit codes."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from ocular_skill import cli

TREES = Path(__file__).parent / "trees"
ALL_NODES = TREES / "all_nodes.yaml"
NODE_NAMES = ("Root", "Seq", "Flaky", "Sel", "Never", "Once", "Pause", "AnyOf", "Deadline", "Slow",
              "Learning only", "Guarded", "Picked", "Left", "Right")


@pytest.fixture
def ocular(monkeypatch):
    """Run ``ocular ARGS`` in-process with only the tree subcommand; returns (exit code, stdout, stderr)."""
    monkeypatch.setattr(cli, "SUBCOMMANDS", ("tree",))

    def run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
        code = cli.main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def test_check_prints_the_tree(ocular, capsys):
    code, out, err = ocular(capsys, "tree", "check", ALL_NODES)
    assert code == 0, err
    for name in NODE_NAMES:
        assert name in out
    assert f"{ALL_NODES}: OK (21 nodes)" in out
    # indentation follows the structure: Flaky (under Retry under Seq) is deeper than Seq
    indent = {m.group(2): len(m.group(1)) for m in re.finditer(r"^(\s*)\S+ (.+)$", out, re.M)}
    assert indent["Flaky"] > indent["Retry"] > indent["Seq"] > indent["Root"]


def test_check_with_a_config(ocular, capsys, tmp_path):
    config = tmp_path / "ocular.yaml"
    config.write_text("vote: {}\n")
    code, out, err = ocular(capsys, "tree", "check", ALL_NODES, "--config", config)
    assert code == 0 and "OK (21 nodes)" in out, err
    config.write_text("vot: {}\n")
    code, _, err = ocular(capsys, "tree", "check", ALL_NODES, "--config", config)
    assert code == 2 and f"{config}:1:1:" in err


def test_check_error_gives_exit_code_2_and_file_line(ocular, capsys):
    bad = TREES / "bad_type.yaml"
    code, out, err = ocular(capsys, "tree", "check", bad)
    assert code == 2
    assert err.strip() == f"ocular: {bad}:5:7: unknown node type 'Sucess' (did you mean 'Success'?)"
    assert out == ""


def test_check_include_cycle_and_missing_file(ocular, capsys, tmp_path):
    code, _, err = ocular(capsys, "tree", "check", TREES / "cycle_a.yaml")
    assert code == 2 and "include cycle" in err and "cycle_b.yaml:4" in err
    code, _, err = ocular(capsys, "tree", "check", tmp_path / "absent.yaml")
    assert code == 2 and "tree file not found" in err


@pytest.mark.parametrize("ext", ["dot", "svg", "png"])
def test_render_formats(ocular, capsys, tmp_path, ext):
    if ext != "dot" and shutil.which("dot") is None:
        pytest.skip("graphviz 'dot' is not installed")
    out_file = tmp_path / f"tree.{ext}"
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", out_file)
    assert code == 0, err
    assert out_file.is_file() and out_file.stat().st_size > 0
    data = out_file.read_bytes()
    if ext == "dot":
        text = data.decode()
        assert text.startswith("digraph")
        for name in NODE_NAMES:
            assert re.search(rf'(^|[\s"]){re.escape(name)}("|\s|;|\[)', text, re.M), name
        assert "Root -> Seq" in text and "Seq -> Retry" in text
    elif ext == "svg":
        text = data.decode()
        assert "<svg" in text and ">Learning only<" in text and ">Deadline<" in text
    else:
        assert data.startswith(b"\x89PNG\r\n\x1a\n")


def test_render_dot_with_blackboard_keys(ocular, capsys, tmp_path):
    out_file = tmp_path / "tree.dot"
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", out_file, "--blackboard")
    assert code == 0, err
    assert '"/ocular/mode" -> "Learning only"' in out_file.read_text()


def test_render_errors(ocular, capsys, tmp_path, monkeypatch):
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", tmp_path / "tree.jpeg")
    assert code == 2 and "use an extension among .svg, .png, .dot" in err
    code, _, err = ocular(capsys, "tree", "render", TREES / "bad_type.yaml", "-o", tmp_path / "t.dot")
    assert code == 2 and "bad_type.yaml:5:7:" in err and not (tmp_path / "t.dot").exists()
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", tmp_path / "nodir" / "t.dot")
    assert code == 2 and "output directory does not exist" in err


def test_render_without_graphviz_names_the_package(ocular, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no dot binary on PATH
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", tmp_path / "tree.svg")
    assert code == 2 and "'dot'" in err and "graphviz package" in err
    assert not (tmp_path / "tree.svg").exists()
    code, _, err = ocular(capsys, "tree", "render", ALL_NODES, "-o", tmp_path / "tree.dot")
    assert code == 0 and (tmp_path / "tree.dot").is_file()  # .dot needs no graphviz


def test_check_reports_plugins_that_failed_to_load(ocular, capsys, monkeypatch):
    import importlib.metadata

    from ocular_skill.tree import registry

    broken = importlib.metadata.EntryPoint(name="Broken", value="fake_ocular_absent:Thing",
                                           group=registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None, **kw: [broken])
    monkeypatch.setattr(registry, "REGISTRY", registry.Registry())
    code, out, err = ocular(capsys, "tree", "check", ALL_NODES)
    assert code == 0 and "OK (21 nodes)" in out
    assert "ocular: warning: entry point 'Broken = fake_ocular_absent:Thing' failed to load: ModuleNotFoundError" \
        in err


def _dot_nodes_and_edge_ends(path: Path) -> tuple[set[str], list[tuple[str, str]]]:
    import pydot

    graphs = pydot.graph_from_dot_file(str(path))
    assert graphs is not None and len(graphs) == 1
    graph = graphs[0]
    nodes = {n.get_name() for g in (graph, *graph.get_subgraphs()) for n in g.get_nodes()}
    return nodes, [(str(e.get_source()), str(e.get_destination())) for e in graph.get_edges()]


SHIPPED_TREES = sorted((Path(__file__).parent.parent / "trees").glob("*.yaml"))


@pytest.mark.parametrize("tree", [*SHIPPED_TREES, TREES / "collapsed_blackboard.yaml"], ids=lambda p: p.name)
def test_render_collapsed_decorators_with_blackboard(ocular, capsys, tmp_path, tree):
    """py_trees' dot_tree alone raises KeyError on this combination (it looks up the drawn node of every
    behaviour with a blackboard client, the collapsed ones too): every edge must join nodes that are drawn."""
    out_file = tmp_path / "tree.dot"
    code, _, err = ocular(capsys, "tree", "render", tree, "-o", out_file, "--collapse-decorators", "--blackboard")
    assert code == 0, err
    nodes, edges = _dot_nodes_and_edge_ends(out_file)
    assert edges and all(a in nodes and b in nodes for a, b in edges), (nodes, edges)
    assert len(set(edges)) == len(edges)  # two collapsed nodes reading one key: one arrow, not two


def test_collapsed_decorator_shows_the_keys_of_its_subtree(ocular, capsys, tmp_path):
    out_file = tmp_path / "tree.dot"
    tree = TREES / "collapsed_blackboard.yaml"
    code, _, err = ocular(capsys, "tree", "render", tree, "-o", out_file, "--collapse-decorators", "--blackboard")
    assert code == 0, err
    nodes, edges = _dot_nodes_and_edge_ends(out_file)
    assert '"Hidden guard"' not in nodes and '"Hidden leaf"' not in nodes and '"Collapsed leaf"' not in nodes
    assert sorted(e[1] for e in edges if e[0] == '"/ocular/mode"') == ['"Shown guard"', "Outer"]
    code, _, err = ocular(capsys, "tree", "render", tree, "-o", out_file, "--blackboard")  # not collapsed
    nodes, edges = _dot_nodes_and_edge_ends(out_file)
    assert ('"/ocular/mode"', '"Hidden guard"') in edges and ('"/ocular/mode"', "Outer") not in edges


@pytest.mark.parametrize("path", ["/tmp", "/dev/zero"])
def test_check_a_directory_or_device_says_so(ocular, capsys, path):
    """Not "not found": the reason the config path gives for the same path (yamlsupport.read_text's check)."""
    code, out, err = ocular(capsys, "tree", "check", path)
    _, _, config_err = ocular(capsys, "tree", "check", ALL_NODES, "--config", path)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "not found" not in err and err == config_err
    assert err.startswith(f"ocular: {path}: ") and ("Is a directory" in err or "not a regular file" in err)


def test_check_an_included_directory_is_located_at_the_include(ocular, capsys, tmp_path):
    (tmp_path / "sub").mkdir()
    top = tmp_path / "top.yaml"
    top.write_text("root:\n  type: Inverter\n  child: {include: sub}\n")
    code, _, err = ocular(capsys, "tree", "check", top)
    assert code == 2 and err.startswith(f"ocular: {top}:3:11: cannot read tree file {tmp_path / 'sub'}: ")
    assert "not found" not in err


def test_check_builds_every_subtree_and_accepts_a_library_of_subtrees(ocular, capsys, tmp_path):
    import py_trees

    host = tmp_path / "host.yaml"
    host.write_text("subtrees:\n  spare: {type: Timeout, params: {duraton: 5}, child: {type: Success}}\n"
                    "root: {type: Success}\n")
    code, out, err = ocular(capsys, "tree", "check", host)  # the root does not use 'spare': checked all the same
    assert code == 2 and out == "" and err.startswith(f"ocular: {host}:2:35: unknown parameter 'duraton'"), err
    host.write_text("subtrees:\n  spare: {type: Timeout, params: {duration: 5}, child: {type: Success}}\n"
                    "root: {type: Success}\n")
    code, out, err = ocular(capsys, "tree", "check", host)
    assert code == 0 and f"{host}: OK (1 node)\n{host}: subtrees OK: spare (2 nodes)\n" in out, err
    lib = tmp_path / "lib.yaml"
    lib.write_text("subtrees:\n  a: {type: Success, name: A}\n  b: {type: Inverter, child: {subtree: a}}\n")
    code, out, err = ocular(capsys, "tree", "check", lib)
    assert code == 0 and out.endswith(f"{lib}: OK (2 subtrees: a (1 node), b (2 nodes))\n"), err
    assert "A" in out and "Inverter" in out
    assert not py_trees.blackboard.Blackboard.clients  # each definition was released
    lib.write_text("subtrees: {}\n")
    code, _, err = ocular(capsys, "tree", "check", lib)
    assert code == 2 and "the tree file has no root: node" in err


def test_check_reports_a_remap_onto_another_nodes_output_and_a_key_nothing_writes(ocular, capsys, tmp_path):
    tree = tmp_path / "flow.yaml"
    tree.write_text("root:\n  type: Sequence\n  params: {memory: false}\n  children:\n"
                    "    - {type: FrameIntake}\n    - {type: Gesture}\n    - {type: Roi3D}\n"
                    "    - {type: Roi2D, remap: {roi_3d: roi3d}}\n"
                    "    - {type: Descriptors2D, name: Orb, remap: {features_2d: features_3d}}\n"
                    "    - {type: Descriptors3D}\n")
    code, out, err = ocular(capsys, "tree", "check", tree)
    assert code == 0, err  # reported, not refused: two writers or an outside input can be meant
    assert (f"{tree}: warning: /ocular/features_3d is written by 2 nodes: Orb [Descriptors2D], Descriptors3D "
            "(the last to tick wins; a remap onto another node's output?)\n") in out
    inputs = next(line for line in out.splitlines() if "written by no node" in line)
    assert "/ocular/roi3d (Roi2D)" in inputs and "/ocular/learning (Orb [Descriptors2D])" in inputs


def test_check_of_the_shipped_tree_reports_no_data_flow_warning(ocular, capsys):
    shipped = Path(__file__).parent.parent / "trees" / "ocular.yaml"
    code, out, err = ocular(capsys, "tree", "check", shipped)
    assert code == 0 and out.endswith(f"{shipped}: OK (15 nodes)\n"), err


def test_data_flow_counts_py_trees_own_nodes_and_remappings():
    import py_trees

    from ocular_skill.tree.dataflow import data_flow

    root = py_trees.composites.Sequence("Root", memory=False, children=[
        py_trees.behaviours.SetBlackboardVariable("Set", variable_name="/a/x", variable_value=1, overwrite=True),
        py_trees.behaviours.CheckBlackboardVariableExists("Has y", variable_name="/a/y"),
    ])
    try:
        flow = data_flow(root)
        assert flow.writers == {"/a/x": ("Set [SetBlackboardVariable]",)}
        assert flow.inputs == {"/a/y": ("Has y [CheckBlackboardVariableExists]",)} and not flow.shared_writes
        # a key remapped by its client is reported where it really lands
        client = root.children[1].blackboards[0]
        client.unregister_key("/a/y")
        client.register_key(key="/a/y", access=py_trees.common.Access.READ, remap_to="/a/x")
        assert data_flow(root).inputs == {}
        assert data_flow(root).readers == {"/a/x": ("Has y [CheckBlackboardVariableExists]",)}
    finally:
        for node in root.iterate():
            for client in node.blackboards:
                client.unregister(clear=True)
