"""``ocular tree``: validate a behaviour-tree file and print it, or draw it with graphviz.

Building a tree for these commands needs no camera, ROS or object store: the context has a ManualClock, no
frame source and an empty temporary store directory (behaviours do their heavy work in ``setup()``, which is
never called here).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shutil
import sys
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.cli import UserError
from ocular_skill.cli.outputs import check_output_file
from ocular_skill.clock import ManualClock
from ocular_skill.config import load_config
from ocular_skill.tree.dataflow import data_flow, describe
from ocular_skill.tree.loader import load_definitions, load_tree, release_tree
from ocular_skill.tree.registry import load_errors
from ocular_skill.yamlsupport import YamlError

FORMATS = {".svg": "svg", ".png": "png", ".dot": "raw"}


def register(subparsers: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("file", metavar="FILE", help="behaviour-tree YAML file")
    common.add_argument("--config", metavar="CONFIG", default=None,
                        help="ocular config YAML the behaviours are built with (default: built-in defaults)")
    parser = subparsers.add_parser(
        "tree", help="check or render a behaviour-tree file",
        description="Validate behaviour-tree YAML files and draw them.",
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    p = actions.add_parser("check", parents=[common], help="validate the file and print the tree")
    p.set_defaults(func=cmd_check)

    p = actions.add_parser("render", parents=[common], help="draw the tree to .svg, .png or .dot (graphviz)")
    p.add_argument("-o", "--output", metavar="OUT", required=True,
                   help="output file; the format comes from the extension: .svg, .png or .dot")
    p.add_argument("--collapse-decorators", action="store_true", help="draw decorators without their child")
    p.add_argument("--blackboard", action="store_true", help="also draw the blackboard keys each node uses")
    p.set_defaults(func=cmd_render)


@contextlib.contextmanager
def offline_context(config_path: str | None) -> Iterator[OcularContext]:
    """A context for building (not running) a tree: ManualClock, no source, an empty temporary store."""
    try:
        config = load_config(config_path)
    except YamlError as exc:
        raise UserError(str(exc)) from None
    with tempfile.TemporaryDirectory(prefix="ocular-tree-") as store_dir:
        config = dataclasses.replace(config, store=dataclasses.replace(config.store, directory=store_dir))
        yield OcularContext(config=config, clock=ManualClock())


def _load_errors() -> None:
    with warnings.catch_warnings():  # reported once below, as one line each
        warnings.simplefilter("ignore", RuntimeWarning)
        errors = load_errors()
    for what, error in errors.items():
        print(f"ocular: warning: {what} failed to load: {error}", file=sys.stderr)


def _load(args: argparse.Namespace, context: OcularContext) -> Behaviour:
    _load_errors()
    try:
        return load_tree(args.file, context)
    except YamlError as exc:
        raise UserError(str(exc)) from None


def _nodes(tree: Behaviour) -> str:
    count = sum(1 for _ in tree.iterate())
    return f"{count} node{'s' if count != 1 else ''}"


def cmd_check(args: argparse.Namespace) -> int:
    """Build and print the root, and build each of the file's subtrees on its own (one the root does not use is
    checked too; a file of subtrees only is a library for ``{include: FILE, subtree: NAME}``)."""
    with offline_context(args.config) as context:
        _load_errors()
        try:
            trees = load_definitions(args.file, context)
        except YamlError as exc:
            raise UserError(str(exc)) from None
        try:
            root = trees.pop(None, None)
            for tree in [root] if root is not None else trees.values():
                print(py_trees.display.unicode_tree(tree), end="")
            subtrees = ", ".join(f"{name} ({_nodes(tree)})" for name, tree in trees.items())
            if root is None:
                print(f"{args.file}: OK ({len(trees)} subtree{'s' if len(trees) != 1 else ''}: {subtrees})")
            else:
                print(f"{args.file}: OK ({_nodes(root)})")
                if trees:
                    print(f"{args.file}: subtrees OK: {subtrees}")
                for line in describe(data_flow(root)):  # across nodes: what no single node's checks can see
                    print(f"{args.file}: {line}")
        finally:
            for tree in [*trees.values(), *([root] if root is not None else [])]:
                release_tree(tree)
    return 0


def require_output_directory(out: Path) -> None:
    """UserError unless the directory ``out`` is to be written in exists: a mistyped path is refused, not created
    (``ocular tree render -o`` and ``ocular synth``)."""
    if not out.parent.is_dir():
        raise UserError(f"output directory does not exist: {out.parent}")


def hidden_nodes(root: Behaviour, collapse_decorators: bool) -> dict[Behaviour, Behaviour]:
    """Every node ``py_trees.display.dot_tree`` leaves out of the drawing -> the drawn ancestor standing for it.

    The rule is dot_tree's own: a decorator's children are not drawn with ``collapse_decorators``, nor are the
    children of a black box whose ``blackbox_level`` is at most the visibility level (dot_tree's default, DETAIL)."""
    hidden: dict[Behaviour, Behaviour] = {}

    def visit(node: Behaviour, owner: Behaviour | None) -> None:
        if owner is not None:
            hidden[node] = owner
            child_owner: Behaviour | None = owner
        elif (collapse_decorators and isinstance(node, py_trees.decorators.Decorator)) or \
                node.blackbox_level <= py_trees.common.VisibilityLevel.DETAIL:
            child_owner = node
        else:
            child_owner = None
        for child in node.children:
            visit(child, child_owner)

    visit(root, None)
    return hidden


def dot_graph(root: Behaviour, *, collapse_decorators: bool, blackboard: bool) -> Any:
    """``py_trees.display.dot_tree(root, ...)``, whose blackboard part also works on a collapsed tree.

    dot_tree looks up the drawn node of every behaviour with a blackboard client, and fails with a KeyError
    on one it left out (a collapsed decorator's child): here the clients of the nodes left out are lent to the
    drawn node standing for them for the call, so a collapsed decorator shows the keys its subtree uses."""
    hidden = hidden_nodes(root, collapse_decorators) if blackboard else {}
    saved = {node: node.blackboards for node in {*hidden, *hidden.values()}}
    try:
        for node in hidden:
            node.blackboards = []
        for node, owner in hidden.items():
            owner.blackboards = [*owner.blackboards, *saved[node]]
        graph = py_trees.display.dot_tree(
            root, collapse_decorators=collapse_decorators, with_blackboard_variables=blackboard
        )
    finally:
        for node, clients in saved.items():
            node.blackboards = clients
    if hidden:
        _drop_duplicate_edges(graph)  # two hidden nodes reading one key: one arrow to the node standing for both
    return graph


def _drop_duplicate_edges(graph: Any) -> None:
    """Keep one of the edges of a pydot graph that have the same ends and attributes."""
    def attributes(edge: Any) -> tuple:
        return tuple(sorted(edge.get_attributes().items()))

    seen: set[tuple] = set()
    doubled: set[tuple[str, str]] = set()
    for edge in graph.get_edges():
        key = (edge.get_source(), edge.get_destination(), attributes(edge))
        if key in seen:
            doubled.add(key[:2])
        seen.add(key)
    for src, dst in doubled:
        unique: dict[tuple, Any] = {}
        for edge in graph.get_edge(src, dst):
            unique.setdefault(attributes(edge), edge)
        graph.del_edge(src, dst)
        for edge in unique.values():
            graph.add_edge(edge)


def cmd_render(args: argparse.Namespace) -> int:
    out = Path(args.output)
    fmt = FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise UserError(f"cannot tell the format of '{out}': use an extension among {', '.join(FORMATS)}")
    require_output_directory(out)
    check_output_file(out, "-o")  # /proc/x.svg: refused as unwritable, not blamed on graphviz
    if fmt != "raw" and shutil.which("dot") is None:
        raise UserError(
            f"rendering {out.suffix} needs graphviz's 'dot' program, which is not on PATH: install the "
            "graphviz package (e.g. 'sudo apt install graphviz'), or render to .dot"
        )
    with offline_context(args.config) as context:
        root = _load(args, context)
        graph = dot_graph(root, collapse_decorators=args.collapse_decorators, blackboard=args.blackboard)
        try:
            graph.write(str(out), format=fmt)
        except FileNotFoundError as exc:
            if exc.filename is not None and Path(exc.filename) == out:
                raise UserError(f"cannot write {out}: {exc}") from None
            raise UserError(f"graphviz 'dot' could not be run ({exc}); install the graphviz package") from None
        except Exception as exc:  # pydot reports dot's own failures as plain exceptions
            raise UserError(f"cannot write {out}: {exc}") from None
    print(f"wrote {out}")
    return 0
