"""Fuzzing the tree and config loaders (issue 8): random YAML documents, random bytes and mutations of the shipped
files only ever give a tree / a config or the loader's own :class:`YamlError` naming the file (and, for what is in
the file, the line). Bounded: a fixed number of examples per property, each with a deadline, ~20 s in all."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from py_trees.behaviour import Behaviour

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.clock import ManualClock
from ocular_skill.config import DEFAULT_CONFIG_FILE, OcularConfig, load_config
from ocular_skill.tree.loader import load_tree, release_tree
from ocular_skill.tree.registry import REGISTRY
from ocular_skill.yamlsupport import YamlError

REPO = Path(__file__).resolve().parent.parent
SHIPPED_TREES = sorted((REPO / "trees").glob("*.yaml"))
FILE_LEVEL = ("file is larger than", "not a regular file", "cannot read file", "invalid file path")

FUZZ = settings(max_examples=120, deadline=2000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# the words a tree file is made of, so random documents get past the first key check often
TYPE_NAMES = REGISTRY.names()
PARAM_NAMES = sorted({p for n in TYPE_NAMES for p in REGISTRY.get(n).params})
KEY_NAMES = sorted({k for n in TYPE_NAMES for k in REGISTRY.get(n).keys})
WORDS = ["type", "name", "params", "remap", "children", "child", "subtree", "include", "root", "subtrees",
         *TYPE_NAMES, *PARAM_NAMES, *KEY_NAMES, "learn", "==", "x.yaml", "../trees/ocular.yaml"]
CONFIG_WORDS = [f.name for f in OcularConfig.__dataclass_fields__.values()]
CONFIG_WORDS += sorted({k for s in CONFIG_WORDS for k in getattr(OcularConfig(), s).__dataclass_fields__})

# what a hand edit puts in place of a word: the file's own words, and numbers and scalars the loader must refuse
# with its own located error (a date that is no date and bad explicit tags raise plain Python errors in PyYAML)
MUTATION_WORDS = [*WORDS, *CONFIG_WORDS, "-1", ".nan", "1e23", "[", "{", "*a", "2026-02-30", "!!bool maybe", "!!int x"]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(WORDS), st.sampled_from(CONFIG_WORDS),
)
keys = st.one_of(st.sampled_from(WORDS), st.sampled_from(CONFIG_WORDS), st.text(max_size=8), st.integers(-3, 3))
documents = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                          st.dictionaries(keys, inner, max_size=5)),
                         max_leaves=30)


def _check_tree(path: Path) -> None:
    context = OcularContext(config=OcularConfig(), clock=ManualClock())
    try:
        root = load_tree(path, context)
    except YamlError as exc:
        _located(exc, path)
        return
    assert isinstance(root, Behaviour)
    release_tree(root)


def _check_config(path: Path) -> None:
    try:
        config = load_config(path)
    except YamlError as exc:
        _located(exc, path)
        return
    assert isinstance(config, OcularConfig)


def _located(exc: YamlError, path: Path) -> None:
    """The loader's own error names a file; about the file's content, also a line."""
    assert exc.file is not None, str(exc)
    if Path(exc.file).resolve() == path.resolve() and not exc.message.startswith(FILE_LEVEL):
        assert exc.line is not None, str(exc)


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory(prefix="ocular-fuzz-") as d:
        yield Path(d)


def _write(workdir: Path, data: bytes) -> Path:
    path = workdir / "fuzz.yaml"
    path.write_bytes(data)
    return path


@FUZZ
@given(doc=documents)
def test_random_yaml_documents(workdir, doc):
    try:
        text = yaml.safe_dump(doc, allow_unicode=True)
    except yaml.YAMLError:
        return
    path = _write(workdir, text.encode("utf-8", errors="surrogatepass"))
    _check_tree(path)
    _check_config(path)


@FUZZ
@given(data=st.binary(max_size=400))
def test_random_bytes(workdir, data):
    path = _write(workdir, data)
    _check_tree(path)
    _check_config(path)


def _mutate(text: str, data: st.DataObject) -> str:
    """A few random edits of the kinds people make by hand (and of a few kinds that nobody should)."""
    lines = text.splitlines(keepends=True)
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        if not lines:
            lines = [""]
        i = data.draw(st.integers(0, len(lines) - 1), label="line")
        kind = data.draw(st.sampled_from(["delete", "duplicate", "swap", "word", "char", "indent", "truncate",
                                          "alias", "nul"]), label="kind")
        line = lines[i]
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, line)
        elif kind == "swap":
            j = data.draw(st.integers(0, len(lines) - 1), label="other")
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "word":
            words = line.replace(":", " ").replace(",", " ").split()
            if words:
                old = data.draw(st.sampled_from(words), label="old")
                lines[i] = line.replace(old, data.draw(st.sampled_from(MUTATION_WORDS), label="new"), 1)
        elif kind == "char":
            pos = data.draw(st.integers(0, len(line)), label="pos")
            lines[i] = line[:pos] + data.draw(st.text(min_size=1, max_size=3), label="chars") + line[pos:]
        elif kind == "indent":
            lines[i] = " " * data.draw(st.integers(0, 6), label="spaces") + line.lstrip(" ")
        elif kind == "truncate":
            lines = lines[:i]
        elif kind == "alias":
            lines[i] = line.replace(":", ": &a", 1) + "\n" + line.replace(":", ": *a", 1)
        elif kind == "nul":
            lines[i] = line + "\x00"
    return "".join(lines)


@FUZZ
@given(data=st.data(), source=st.sampled_from(SHIPPED_TREES))
def test_mutations_of_the_shipped_trees(workdir, data, source):
    text = _mutate(source.read_text(), data)
    _check_tree(_write(workdir, text.encode("utf-8", errors="surrogatepass")))


@settings(FUZZ, max_examples=80)
@given(data=st.data())
def test_mutations_of_the_shipped_config(workdir, data):
    text = _mutate(DEFAULT_CONFIG_FILE.read_text(), data)
    _check_config(_write(workdir, text.encode("utf-8", errors="surrogatepass")))
