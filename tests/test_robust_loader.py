"""Tree and config files that are hostile or broken: each gives a located YamlError (rc 2 on the CLI), never a
crash, a hang or gigabytes (issue 8, items 1-4)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from ocular_skill import cli
from ocular_skill.behaviours.base import OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig, load_config
from ocular_skill.tree import loader
from ocular_skill.tree.loader import load_tree
from ocular_skill.yamlsupport import MAX_FILE_BYTES, MAX_NESTING, YamlError, loads_marked

LONG_NAME = "a" * 300 + ".yaml"  # over the usual 255-byte file-name limit


@pytest.fixture
def context(ocular_clock: ManualClock) -> OcularContext:
    return OcularContext(config=OcularConfig(), clock=ocular_clock)


def _tree_error(path: Path, context: OcularContext) -> YamlError:
    t0 = time.perf_counter()
    with pytest.raises(YamlError) as err:
        load_tree(path, context)
    assert time.perf_counter() - t0 < 20, "the loader must refuse this quickly, not expand it"
    return err.value


def _cli(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str]:
    code = cli.main([str(a) for a in args])
    return code, capsys.readouterr().err


def _write(path: Path, data: bytes | str) -> Path:
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


# -- 1. encodings and NUL bytes --------------------------------------------------------------------------------
BAD_BYTES = {
    "latin1": (b'root:\n  type: Sequence\n  name: "caf\xe9"\n', "not UTF-8", (3, 13)),
    "utf16": ("root: {type: Success}\n".encode("utf-16"), "UTF-16", (1, 1)),
    "utf16_no_bom": ("root: {type: Success}\n".encode("utf-16-le"), "NUL", (1, 2)),
    "nul": (b"root: {type: Success}\n# a\x00b\n", "NUL", (2, 4)),
    "binary": (bytes(range(256)) * 4, "", (1, None)),
    "control": (b"root: {type: Success, name: \"a\x07b\"}\n", "not allowed", (1, 31)),
}


@pytest.mark.parametrize("kind", BAD_BYTES)
def test_a_file_that_is_not_utf8_text_is_a_located_error(kind, tmp_path, context):
    data, words, (line, column) = BAD_BYTES[kind]
    path = _write(tmp_path / f"{kind}.yaml", data)
    for load in (lambda: load_tree(path, context), lambda: load_config(path)):
        with pytest.raises(YamlError) as err:
            load()
        e = err.value
        assert e.file is not None and Path(e.file) == path and e.line == line, str(e)
        if column is not None:
            assert e.column == column, str(e)
        assert words in e.message


def test_a_utf8_byte_order_mark_is_fine(tmp_path, context):
    path = _write(tmp_path / "bom.yaml", b"\xef\xbb\xbfroot: {type: Success, name: caf\xc3\xa9}\n")
    assert load_tree(path, context).name == "café"


@pytest.mark.parametrize("command", ["tree", "demo", "replay"])
def test_cli_says_what_is_wrong_with_a_latin1_file(command, tmp_path, capsys):
    bad = _write(tmp_path / "bad.yaml", BAD_BYTES["latin1"][0])
    args = {"tree": ("tree", "check", bad), "demo": ("demo", "--config", bad),
            "replay": ("replay", tmp_path / "missing.mcap", "--config", bad)}[command]
    code, err = _cli(capsys, *args)
    assert code == 2 and f"{bad}:3:13: file is not UTF-8" in err and "Traceback" not in err


# -- 2. deep nesting -------------------------------------------------------------------------------------------
def test_deeply_nested_decorators_are_refused_at_the_limit(tmp_path, context):
    n = 2000
    path = _write(tmp_path / "deep.yaml", "root: " + "{type: Inverter, child: " * n + "{type: Success}" + "}" * n)
    e = _tree_error(path, context)
    assert e.line == 1 and e.column is not None and str(MAX_NESTING) in e.message and "MAX_NESTING" in e.message


@pytest.mark.parametrize("text", ["[" * 5000 + "]" * 5000, "{a: " * 3000 + "1" + "}" * 3000,
                                  "\n".join(" " * i + "a:" for i in range(300)) + " 1", "- " * 3000 + "1"])
def test_deep_flow_and_block_collections_are_refused(text, tmp_path):
    path = _write(tmp_path / "c.yaml", text)
    with pytest.raises(YamlError, match="nested more than") as err:
        load_config(path)
    assert err.value.line is not None


def test_nesting_up_to_the_limit_still_loads(tmp_path):
    depth = MAX_NESTING
    assert loads_marked("[" * depth + "]" * depth) is not None
    with pytest.raises(YamlError):
        loads_marked("[" * (depth + 1) + "]" * (depth + 1))


def test_a_chain_of_subtrees_deeper_than_the_limit_is_refused(tmp_path, context):
    n = 1000
    lines = ["subtrees:"] + [f"  s{i}: {{type: Inverter, child: {{subtree: s{i + 1}}}}}" for i in range(n)]
    path = _write(tmp_path / "chain.yaml", "\n".join([*lines, f"  s{n}: {{type: Success}}", "root: {subtree: s0}"]))
    e = _tree_error(path, context)
    assert "MAX_TREE_DEPTH" in e.message and e.line is not None and e.line < n


def test_a_tree_at_the_depth_limit_loads_and_displays(tmp_path, context):
    import py_trees

    n = loader.MAX_TREE_DEPTH - 1  # Inverters around one leaf: MAX_TREE_DEPTH nodes deep
    path = _write(tmp_path / "deep.yaml", "root: " + "{type: Inverter, child: " * n + "{type: Success}" + "}" * n)
    root = load_tree(path, context)
    assert len(py_trees.display.unicode_tree(root).splitlines()) == n + 1
    path = _write(tmp_path / "deeper.yaml", "root: " + "{type: Inverter, child: " * (n + 1) + "{type: Success}"
                  + "}" * (n + 1))
    assert "MAX_TREE_DEPTH" in _tree_error(path, context).message


def test_a_recursive_alias_is_refused(tmp_path, context):
    for text in ("root: &r {type: Inverter, child: *r}\n", "a: &a [1, *a]\n", "a: &a {b: {c: *a}}\n",
                 "a: &a {<<: *a}\n"):
        path = _write(tmp_path / "rec.yaml", text)
        with pytest.raises(YamlError, match="recursive") as err:
            load_tree(path, context) if text.startswith("root") else load_config(path)
        assert err.value.line == 1


# -- 3. impossible paths ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["a\x00b.yaml", LONG_NAME])
def test_an_impossible_path_is_a_located_error(bad, tmp_path, context):
    with pytest.raises(YamlError) as err:
        load_tree(tmp_path / bad, context)
    assert err.value.file is not None
    with pytest.raises(YamlError):
        load_config(tmp_path / bad)
    including = _write(tmp_path / "inc.yaml", f"root:\n  include: {bad!r}\n".replace("\\x00", "\\0"))
    with pytest.raises(YamlError) as err:
        load_tree(including, context)
    assert (err.value.file, err.value.line) == (str(including), 2), str(err.value)


@pytest.mark.parametrize("bad", ["a\x00b.yaml", LONG_NAME])
def test_cli_refuses_an_impossible_path_with_rc_2(bad, tmp_path, capsys):
    good = Path(__file__).parent / "trees" / "all_nodes.yaml"
    for args in (("tree", "check", bad), ("tree", "check", good, "--config", bad),
                 ("demo", "--config", bad), ("replay", tmp_path / "x.mcap", "--config", bad)):
        code, err = _cli(capsys, *args)
        assert code == 2 and "Traceback" not in err, args
    from ocular_skill.cli.replay import run_session

    with pytest.raises(cli.UserError):
        run_session([], tree=Path(bad), config=OcularConfig(), store_dir=tmp_path / "store", quiet=True)


def test_a_directory_or_device_is_not_read(tmp_path, context):
    with pytest.raises(YamlError, match=r"regular file|directory"):
        load_config(tmp_path)
    t0 = time.perf_counter()
    with pytest.raises(YamlError, match="not a regular file"):
        load_config("/dev/zero")  # would otherwise be read forever
    assert time.perf_counter() - t0 < 5


def test_a_pipe_without_a_writer_is_refused_at_once(tmp_path, context):
    """Opening a FIFO for reading waits for a writer: the config and the tree loader open it without waiting and
    refuse it as not a regular file (a thread, so a regression fails the test instead of hanging the suite)."""
    import os
    import threading

    fifo = tmp_path / "tree.yaml"
    os.mkfifo(fifo)
    errors: dict[str, Exception] = {}

    def load(name, fn):
        try:
            fn()
        except Exception as exc:  # what the test checks
            errors[name] = exc

    threads = [threading.Thread(target=load, args=(n, f), daemon=True) for n, f in (
        ("config", lambda: load_config(fifo)), ("tree", lambda: load_tree(fifo, context)))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(5.0)
    if any(t.is_alive() for t in threads):
        with open(fifo, "wb"):  # a writer releases the blocked open, so the thread ends
            pass
        pytest.fail("a load of a FIFO waited for a writer")
    assert set(errors) == {"config", "tree"}
    for exc in errors.values():
        assert isinstance(exc, YamlError) and "not a regular file" in str(exc), exc


# -- 4. expansion, size --------------------------------------------------------------------------------------
def test_exponential_subtree_references_stop_at_the_node_limit(tmp_path, context):
    lines = ["subtrees:"] + [f"  s{i}: {{type: Sequence, params: {{memory: false}}, children: "
                             f"[{{subtree: s{i + 1}}}, {{subtree: s{i + 1}}}]}}" for i in range(30)]
    path = _write(tmp_path / "expo.yaml", "\n".join([*lines, "  s30: {type: Success}", "root: {subtree: s0}"]))
    assert path.stat().st_size < 3000
    e = _tree_error(path, context)
    assert f"more than {loader.MAX_TREE_NODES} nodes" in e.message and "MAX_TREE_NODES" in e.message
    assert e.line is not None


def test_exponential_yaml_aliases_stop_at_the_node_limit(tmp_path, context):
    lines = ["  a0: &a0 {type: Success}"] + [
        f"  a{i + 1}: &a{i + 1} {{type: Sequence, params: {{memory: false}}, children: [*a{i}, *a{i}, *a{i}]}}"
        for i in range(25)]
    path = _write(tmp_path / "alias.yaml", "subtrees:\n" + "\n".join(lines) + "\nroot: *a25\n")
    assert path.stat().st_size < 3000
    assert "MAX_TREE_NODES" in _tree_error(path, context).message


def test_an_alias_bomb_in_an_error_message_is_shortened(tmp_path, context):
    lines = ["  a0: &a0 [x, x, x, x, x, x, x, x]"] + [
        f"  a{i + 1}: &a{i + 1} [*a{i}, *a{i}, *a{i}, *a{i}, *a{i}, *a{i}, *a{i}, *a{i}]" for i in range(12)]
    path = _write(tmp_path / "bomb.yaml", "subtrees:\n" + "\n".join(lines) + "\nroot: {subtree: a12}\n")
    e = _tree_error(path, context)  # "expected a node, got [[[...]]]": 8**13 items if printed in full
    assert "expected a node" in e.message and len(str(e)) < 500


def test_a_recursive_list_of_children_is_refused(tmp_path, context):
    path = _write(tmp_path / "rec.yaml", "root: {type: Sequence, params: {memory: false}, children: &c [\n"
                  "  {type: Inverter, child: {type: Sequence, params: {memory: false}, children: *c}}]}\n")
    e = _tree_error(path, context)
    assert "recursive" in e.message and e.line == 2


def test_a_very_wide_tree_stops_at_the_node_limit(tmp_path, context):
    n = loader.MAX_TREE_NODES + 1
    text = "subtrees:\n  s: &s {type: Success}\nroot:\n  type: Sequence\n  params: {memory: false}\n  children: [" + \
        ", ".join(["*s"] * n) + "]\n"
    path = _write(tmp_path / "wide.yaml", text)
    assert path.stat().st_size < MAX_FILE_BYTES
    e = _tree_error(path, context)
    assert "MAX_TREE_NODES" in e.message and e.line is not None


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path, context):
    path = _write(tmp_path / "big.yaml", "root: {type: Success}\n" + "#" * MAX_FILE_BYTES + "\n")
    e = _tree_error(path, context)
    assert "MAX_FILE_BYTES" in e.message and str(MAX_FILE_BYTES) in e.message
    with pytest.raises(YamlError, match="MAX_FILE_BYTES"):
        load_config(path)


def test_cli_reports_a_limit_with_rc_2(tmp_path, capsys):
    lines = ["subtrees:"] + [f"  s{i}: {{type: Sequence, params: {{memory: false}}, children: "
                             f"[{{subtree: s{i + 1}}}, {{subtree: s{i + 1}}}]}}" for i in range(30)]
    path = _write(tmp_path / "expo.yaml", "\n".join([*lines, "  s30: {type: Success}", "root: {subtree: s0}"]))
    code, err = _cli(capsys, "tree", "check", path)
    assert code == 2 and "MAX_TREE_NODES" in err and f"{path}:" in err


# -- 5. scalars PyYAML's constructors refuse with a plain Python error ------------------------------------------
BAD_SCALARS = {
    "label: 2026-13-01\n": ("'2026-13-01' is not a valid !!timestamp: month must be in 1..12", 8, "quote it"),
    "label: 0000-00-00\n": ("'0000-00-00' is not a valid !!timestamp", 8, "quote it"),
    "a: !!int abc\n": ("'abc' is not a valid !!int", 4, None),
    "a: !!float abc\n": ("'abc' is not a valid !!float", 4, None),
    "a: !!timestamp soon\n": ("'soon' is not a valid !!timestamp", 4, None),
    "a: !!bool maybe\n": ("'maybe' is not a valid !!bool", 4, None),
    "a: [1, !!int 0x]\n": ("'0x' is not a valid !!int", 8, None),
    "views: " + "1" * 5000 + "\n": ("is not a valid !!int: more than 4300 digits", 8, "quote it"),
}


@pytest.mark.parametrize("text", BAD_SCALARS, ids=lambda t: t[:20])
def test_a_scalar_the_constructors_refuse_is_a_located_error(text):
    words, column, hint = BAD_SCALARS[text]
    with pytest.raises(YamlError) as err:
        loads_marked(text, "t.yaml")
    e = err.value
    assert (e.file, e.line, e.column) == ("t.yaml", 1, column) and words in e.message, str(e)
    assert (hint in e.message) if hint else ("quote" not in e.message), str(e)


def test_cli_reports_an_impossible_date_with_rc_2(tmp_path, capsys):
    tree = _write(tmp_path / "t.yaml", "root:\n  type: SetBlackboardVariable\n  params: {key: k, value: 2026-02-30}\n")
    conf = _write(tmp_path / "c.yaml", "learning:\n  name_prefix: 2026-13-01\n")
    code, err = _cli(capsys, "tree", "check", tree)
    assert code == 2 and f"{tree}:3:27: invalid YAML: '2026-02-30'" in err and "Traceback" not in err, err
    code, err = _cli(capsys, "tree", "check", Path(__file__).parent / "trees" / "all_nodes.yaml", "--config", conf)
    assert code == 2 and f"{conf}:2:16: invalid YAML: '2026-13-01'" in err, err
