"""Behaviour trees from YAML: registered node types only, validated before anything is built.

A tree file is a mapping with a ``root:`` node and optionally ``subtrees:`` (named nodes to reuse); a file
that is a single node is accepted too. Every node is one of

``type`` node
    ``type:`` a name from :mod:`ocular_skill.tree.registry` (never an import path), optional ``name:`` (default:
    the type name), ``params:`` (checked against the type's declared params; safe coercion only, e.g. an int
    where a float is expected), ``remap:`` (the type's declared logical blackboard key -> blackboard key),
    ``children:`` (a list, for composites) or ``child:`` (one node, for decorators).
``subtree`` reference
    ``{subtree: NAME}``: a fresh copy of ``subtrees: NAME`` of the same file.
``include`` reference
    ``{include: FILE}``: the ``root:`` of another tree file, ``{include: FILE, subtree: NAME}``: one of its
    subtrees. ``FILE`` is relative to the including file. A reference may set ``name:`` to rename the root of
    what it brings in.

Example::

    subtrees:
      learn:
        type: Sequence
        name: Learn
        params: {memory: true}
        children:                        # rate_hz: an int accepted for a float param
          - {type: Descriptors3D, params: {rate_hz: 10}, remap: {features_3d: learn_features_3d}}
          - {type: Timeout, params: {duration: 30.0}, child: {type: LearningCycle}}
    root:
      type: Parallel
      name: Ocular
      params: {policy: success_on_one}
      children:
        - {include: intake.yaml}         # intake.yaml's root:, resolved next to this file
        - type: Selector
          params: {memory: false}
          children:                      # the learner ticks only while /ocular/mode == "learn"
            - {type: EternalGuard, params: {key: mode, op: "==", value: learn}, child: {subtree: learn}}
            - {type: Recognise}

Relative blackboard keys (in params like ``key:`` and in ``remap:`` values) live under the context's namespace
(``/ocular`` by default). Loading uses safe YAML (no object-constructing tags) and never evaluates text.
Every problem is a :class:`~ocular_skill.yamlsupport.YamlError` naming file, line and column: unknown type
(with did-you-mean), unknown, missing or ill-typed parameter, missing or misplaced children, remap of an
undeclared key, unknown subtree, include cycle (with the chain of files), and constructor errors.

Limits, so that no file (however small: subtree references and YAML aliases multiply) can make loading run for
minutes, take gigabytes or overflow the stack: a tree expands to at most :data:`MAX_TREE_NODES` nodes, nested at
most :data:`MAX_TREE_DEPTH` deep, and every file read obeys the YAML limits of :mod:`ocular_skill.yamlsupport`
(size, nesting, encoding). Crossing one is a ``YamlError`` at the node where it was crossed, naming the limit.
"""

from __future__ import annotations

import contextlib
import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from ocular_skill.behaviours.base import OcularContext
from ocular_skill.tree.registry import (
    COMPOSITE,
    DECORATOR,
    REGISTRY,
    NodeType,
    Registry,
    UnknownTypeError,
    coerce_param,
)
from ocular_skill.yamlsupport import MarkedDict, YamlError, closest, display_path, load_marked, short_repr, text_hint

NODE_KEYS = ("type", "name", "params", "remap", "children", "child")
REFERENCE_KEYS = ("subtree", "include", "name")
DOCUMENT_KEYS = ("root", "subtrees")

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")
_REMAP_TARGET_RE = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")

Where = tuple[str | None, int | None, int | None]

MAX_TREE_NODES = 5000
"""Most nodes a tree may expand to (subtrees and includes counted every time they are used). The default tree has
about 30; 5000 FrameIntake behaviours build in 0.6 s here, so the limit bounds a load to about a second."""

MAX_TREE_DEPTH = 64
"""Deepest nesting of nodes in the expanded tree (each subtree/include reference counts as a level too); well
below what Python's recursion limit allows the builder and py_trees' own recursive walks."""


def load_tree(path: str | Path, context: OcularContext, *, registry: Registry | None = None) -> Behaviour:
    """Load and build the tree file at ``path``; errors are :class:`YamlError` naming file, line, column."""
    path = Path(path)
    builder = _Builder(context, registry or REGISTRY)
    data = builder.parse(path, (str(path), None, None))
    return builder.build_document(data, str(path), path.parent, path.resolve())


def load_definitions(path: str | Path, context: OcularContext, *, registry: Registry | None = None) -> dict:
    """Build every definition of the tree file at ``path`` on its own: the root (key None; none in a library of
    ``subtrees:`` only, for ``{include: FILE, subtree: NAME}``) and each subtree by name, so that a subtree the root
    does not use is checked too. Errors as :func:`load_tree` (nothing stays registered); release the trees after."""
    builder, path = _Builder(context, registry or REGISTRY), Path(path)
    data = builder.parse(path, (str(path), None, None))
    root, subtrees, is_doc = builder._split_document(data, str(path))
    built: dict[str | None, Behaviour] = {}
    for entry in [None] * (root is not None or not is_doc or not subtrees) + list(subtrees):
        builder._nodes = 0  # each definition is held to the limits on its own
        built[entry] = builder.build_document(data, str(path), path.parent, path.resolve(), entry)
    return built


def build_tree(data: Any, context: OcularContext, source: str = "<tree>", *, base_dir: str | Path | None = None,
               registry: Registry | None = None) -> Behaviour:
    """Build a tree from parsed YAML (a document with ``root:`` or a single node). ``source`` names the data in
    errors; includes resolve against ``base_dir`` (default: the directory of ``source`` if it is a file path, else
    the working directory). Data from :func:`~ocular_skill.yamlsupport.load_marked` gives errors with lines;
    plain dicts give the source only."""
    if base_dir is None:
        base_dir = Path(source).parent if not source.startswith("<") else Path.cwd()
    resolved = Path(source).resolve() if not source.startswith("<") else None
    return _Builder(context, registry or REGISTRY).build_document(data, source, Path(base_dir), resolved)


def release_tree(root: Behaviour) -> None:
    """Unregister the blackboard clients of every node under ``root`` (so the same tree can be built again)."""
    for node in root.iterate():
        _release_node(node)


def _release_node(node: Behaviour) -> None:
    """Unregister ``node``'s clients, tolerating a key already gone (cleanup must never mask the real error)."""
    clients = py_trees.blackboard.Blackboard.clients
    for client in [c for c in node.blackboards if c.unique_identifier in clients]:
        for key in {*client.read, *client.write, *client.exclusive}:
            with contextlib.suppress(KeyError):  # registered twice over (read and write) and already unregistered
                client.unregister_key(key, clear=False, update_namespace_cache=False)
        clients.pop(client.unique_identifier, None)


@dataclass(frozen=True)
class _Frame:
    """One step into a tree entry (a file's root or one of its subtrees), for cycle detection and messages."""

    entry: tuple[str, str]  # (resolved file or source, "root" | subtree name)
    site: str  # how we got here, e.g. "a.yaml:3 includes b.yaml"
    via_include: bool


@dataclass(frozen=True)
class _Scope:
    """Where a node is being read: its file, the file's subtrees, and the entries being built around it."""

    file: str
    base_dir: Path
    key: str  # resolved file path (or the source name) identifying the file for cycle detection
    subtrees: dict
    frames: tuple[_Frame, ...]


def _where(mapping: Any, key: Any = None, fallback: str | None = None) -> Where:
    return mapping.where(key) if isinstance(mapping, MarkedDict) else (fallback, None, None)


def _error(message: str, where: Where) -> YamlError:
    return YamlError(message, *where)


def _unknown_key_message(key: Any, known: tuple[str, ...] | list[str], what: str) -> str:
    near = closest(str(key), [str(k) for k in known])
    hint = f" (did you mean '{near}'?)" if near else ""
    return f"unknown key '{key}' in {what}{hint}; allowed: {', '.join(known)}"


class _Builder:
    def __init__(self, context: OcularContext, registry: Registry) -> None:
        self.context = context
        self.registry = registry
        self._parsed: dict[Path, Any] = {}
        self._built: list[Behaviour] = []
        self._nodes = 0  # nodes (and references) expanded so far, against MAX_TREE_NODES
        self._depth = 0  # nesting of the node being built, against MAX_TREE_DEPTH

    # -- files --------------------------------------------------------------------------------------------
    def parse(self, path: Path, where: Where) -> Any:
        """Parse a tree file once (cached by resolved path)."""
        try:
            resolved = path.resolve()
            exists = path.exists()
        except (OSError, ValueError) as exc:  # a NUL byte, a name over the file system's limit, a loop of links
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise _error(f"cannot open tree file {display_path(path)}: {reason}", where) from None
        if resolved not in self._parsed:
            if not exists:
                raise _error(f"tree file not found: {display_path(path)}", where)
            try:
                data = load_marked(path)  # says why a path that exists cannot be read (a directory, device ...)
            except YamlError as exc:
                if exc.line is not None or where[0] == str(path):
                    raise
                # an included file that cannot be read at all: located at the include: that names it
                raise _error(f"cannot read tree file {display_path(path)}: {exc.message}", where) from None
            if data is None:
                raise YamlError("empty tree file (expected root: and optionally subtrees:)", path, 1)
            self._parsed[resolved] = data
        return self._parsed[resolved]

    def _split_document(self, data: Any, file: str) -> tuple[Any, Any, bool]:
        """(root node or None, subtrees mapping, whether the file is a document) of a parsed file."""
        if not isinstance(data, dict):
            raise _error(
                f"a tree file must be a mapping with root: (and optionally subtrees:), got {type(data).__name__}",
                (file, 1, None),
            )
        if any(k in data for k in ("type", "subtree", "include")):
            return data, {}, False  # a single node
        for key in data:
            if key not in DOCUMENT_KEYS:
                raise _error(_unknown_key_message(key, DOCUMENT_KEYS, "the tree file"), _where(data, key, file))
        subtrees = data.get("subtrees")
        if subtrees is None:
            subtrees = {}
        if not isinstance(subtrees, dict):
            raise _error("subtrees: must be a mapping of name -> node", _where(data, "subtrees", file))
        for name in subtrees:
            if not isinstance(name, str) or not _NAME_RE.match(name):
                raise _error(f"subtree names must be plain names, got {short_repr(name)}", _where(subtrees, name, file))
        return data.get("root"), subtrees, True

    def build_document(self, data: Any, file: str, base_dir: Path, resolved: Path | None,
                       entry: str | None = None) -> Behaviour:
        key = str(resolved) if resolved is not None else file
        try:
            root, subtrees, is_doc = self._split_document(data, file)
            if is_doc and root is None and entry is None:
                raise _error("the tree file has no root: node", _where(data, None, file))
            scope = _Scope(file, base_dir, key, subtrees, (_Frame((key, entry or "root"), file, False),))
            if entry is not None:  # one of the file's subtrees (load_definitions)
                return self.node(subtrees[entry], scope, _where(subtrees, entry, file))
            where = _where(data, "root", file) if is_doc else _where(data, None, file)
            return self.node(root, scope, where)
        except YamlError:
            for node in self._built:
                _release_node(node)
            raise

    # -- nodes --------------------------------------------------------------------------------------------
    def node(self, data: Any, scope: _Scope, where: Where, name: str | None = None) -> Behaviour:
        """Build one node (a type node or a reference); ``where`` locates it if it is not a mapping."""
        here = _where(data, None, scope.file) if isinstance(data, MarkedDict) else where
        self._nodes += 1
        if self._nodes > MAX_TREE_NODES:
            raise _error(f"the tree expands to more than {MAX_TREE_NODES} nodes here (the limit, "
                         f"ocular_skill.tree.loader.MAX_TREE_NODES; subtrees count each time they are used)", here)
        if self._depth >= MAX_TREE_DEPTH:
            raise _error(f"the tree is nested more than {MAX_TREE_DEPTH} nodes deep here (the limit, "
                         "ocular_skill.tree.loader.MAX_TREE_DEPTH; subtree and include references count)", here)
        self._depth += 1
        try:
            return self._node(data, scope, where, name)
        finally:
            self._depth -= 1

    def _node(self, data: Any, scope: _Scope, where: Where, name: str | None) -> Behaviour:
        if not isinstance(data, dict):
            raise _error(
                f"expected a node (a mapping with type:, subtree: or include:), got {short_repr(data)}", where
            )
        at = functools.partial(_where, data, fallback=scope.file)
        if "type" in data:
            for key in ("subtree", "include"):
                if key in data:
                    raise _error(f"a node has either type: or {key}:, not both", at(key))
            return self._type_node(data, scope, at, name)
        if "subtree" in data or "include" in data:
            return self._reference(data, scope, at, name)
        for key in data:
            near = closest(str(key), ("type", "subtree", "include"))
            if near:
                raise _error(f"unknown key '{key}' (did you mean '{near}'?); a node needs type:", at(key))
        raise _error("a node needs type: (or subtree: / include:)", at())

    def _name(self, data: dict, at: Any, default: str) -> str:
        if "name" not in data:
            return default
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            raise _error(f"name: must be a non-empty string, got {short_repr(name)}{text_hint(name)}", at("name"))
        return name

    def _type_node(self, data: dict, scope: _Scope, at: Any, name_override: str | None) -> Behaviour:
        for key in data:
            if key not in NODE_KEYS:
                raise _error(_unknown_key_message(key, NODE_KEYS, "a node"), at(key))
        type_name = data["type"]
        if not isinstance(type_name, str) or not type_name:
            raise _error(f"type: must be the name of a registered node type, got {short_repr(type_name)}", at("type"))
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", type_name):
            last = re.split(r"[.:]", type_name)[-1]
            near = closest(last, self.registry.names()) if last else None
            hint = f" (did you mean '{near}'?)" if near else ""
            why = "import paths are not allowed" if re.search(r"[.:]", type_name) else \
                "node type names are letters, digits and _ only"
            raise _error(f"type '{type_name}' is not a registered name; {why}{hint}", at("type"))
        try:
            node_type = self.registry.get(type_name)
        except UnknownTypeError as exc:
            raise _error(str(exc), at("type")) from None
        name = name_override if name_override is not None else self._name(data, at, type_name)
        params = self._params(data, node_type, at, scope)
        remap = self._remap(data, node_type, at, scope)
        children = self._children(data, node_type, at, scope)
        try:
            behaviour = node_type.create(name, self.context, params, remap, children)
        except YamlError:
            raise
        except (ValueError, TypeError, AttributeError, KeyError, RuntimeError) as exc:
            message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            raise _error(f"cannot build {type_name} '{name}': {message}", at("type")) from None
        self._built.append(behaviour)
        return behaviour

    def _params(self, data: dict, node_type: NodeType, at: Any, scope: _Scope) -> dict[str, Any]:
        params = data.get("params")
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise _error(f"params: must be a mapping of parameter -> value, got {short_repr(params)}", at("params"))
        out: dict[str, Any] = {}
        for key, value in params.items():
            where = _where(params, key, scope.file)
            spec = node_type.params.get(key)
            if spec is None:
                if not node_type.params:
                    raise _error(f"unknown parameter '{key}': {node_type.name} takes no parameters", where)
                near = closest(str(key), node_type.params)
                hint = f" (did you mean '{near}'?)" if near else ""
                raise _error(
                    f"unknown parameter '{key}' for {node_type.name}{hint}; known: {', '.join(node_type.params)}",
                    where,
                )
            try:
                out[key] = coerce_param(spec, value, f"{node_type.name}.{key}")
            except ValueError as exc:
                raise _error(str(exc), where) from None
        missing = [p for p in node_type.required if p not in out]
        if missing:
            docs = "; ".join(f"{p}: {node_type.params[p].doc}" for p in missing)
            raise _error(
                f"{node_type.name} needs parameter(s) {', '.join(missing)} under params: ({docs})",
                at("params" if "params" in data else "type"),
            )
        return out

    def _remap(self, data: dict, node_type: NodeType, at: Any, scope: _Scope) -> dict[str, str]:
        remap = data.get("remap")
        if remap is None:
            return {}
        if not isinstance(remap, dict):
            raise _error(f"remap: must be a mapping of declared key -> blackboard key, got {short_repr(remap)}",
                         at("remap"))
        out: dict[str, str] = {}
        for key, target in remap.items():
            where = _where(remap, key, scope.file)
            if key not in node_type.keys:
                if not node_type.keys:
                    raise _error(f"cannot remap '{key}': {node_type.name} declares no blackboard keys", where)
                near = closest(str(key), node_type.keys)
                hint = f" (did you mean '{near}'?)" if near else ""
                raise _error(
                    f"cannot remap '{key}': not a declared key of {node_type.name}{hint}; "
                    f"declared: {', '.join(node_type.keys)}",
                    where,
                )
            if not isinstance(target, str) or not _REMAP_TARGET_RE.match(target):
                raise _error(f"remap target for '{key}' must be a blackboard key like 'name' or '/ns/name', "
                             f"got {short_repr(target)}", where)
            out[key] = target
        self._distinct_keys(node_type, out, remap, scope)
        return out

    def _distinct_keys(self, node_type: NodeType, out: dict[str, str], remap: dict, scope: _Scope) -> None:
        """Each declared key of a node needs its own blackboard key: one client reading and writing one key cannot
        be unregistered by py_trees, and two outputs in one key overwrite each other."""
        absolute, owner = py_trees.blackboard.Blackboard.absolute_name, dict[str, str]()
        for key in sorted(node_type.keys, key=lambda k: k in out):  # keys left as they are first
            entry = absolute(self.context.namespace, out.get(key, key))
            other = owner.setdefault(entry, key)
            if other != key:
                how = f"remapped to '{out[other]}'" if other in out else "not remapped"
                raise _error(f"cannot remap '{key}' to '{out[key]}': that is {node_type.name}'s key '{other}' "
                             f"({how}); each declared key needs a blackboard key of its own",
                             _where(remap, key, scope.file))

    def _children(self, data: dict, node_type: NodeType, at: Any, scope: _Scope) -> list[Behaviour]:
        kind, tname = node_type.kind, node_type.name
        if kind == COMPOSITE:
            if "child" in data:
                raise _error(f"{tname} is a composite: list its nodes under children:, not child:", at("child"))
            children = data.get("children")
            if children is None:
                children = []
                if node_type.min_children:
                    raise _error(f"{tname} is a composite and needs children: (at least {node_type.min_children})",
                                 at("type"))
            if not isinstance(children, list):
                raise _error(f"children: must be a list of nodes, got {short_repr(children)}", at("children"))
            if len(children) < node_type.min_children:
                raise _error(f"{tname} needs at least {node_type.min_children} child(ren), got {len(children)}",
                             at("children"))
            for i, child in enumerate(children, 1):
                if not isinstance(child, dict):  # the list's items carry no position: name which one it is
                    empty = " (an empty '-' entry?)" if child is None else ""
                    raise _error(f"children: item {i} of {len(children)} is not a node (a mapping with type:, "
                                 f"subtree: or include:), got {short_repr(child)}{empty}", at("children"))
            return [self.node(child, scope, at("children")) for child in children]
        if kind == DECORATOR:
            if "children" in data:
                raise _error(f"{tname} is a decorator: give its one node under child:, not children:",
                             at("children"))
            if "child" not in data or data["child"] is None:
                raise _error(f"{tname} is a decorator and needs child: (one node)", at("type"))
            if isinstance(data["child"], list):
                raise _error(f"{tname} is a decorator: child: takes one node, not a list", at("child"))
            return [self.node(data["child"], scope, at("child"))]
        for key in ("child", "children"):
            if key in data:
                raise _error(f"{tname} is a behaviour (a leaf) and takes no {key}:", at(key))
        return []

    # -- references ---------------------------------------------------------------------------------------
    def _reference(self, data: dict, scope: _Scope, at: Any, name_override: str | None) -> Behaviour:
        for key in data:
            if key not in REFERENCE_KEYS:
                near = closest(str(key), REFERENCE_KEYS)
                hint = f" (did you mean '{near}'?)" if near else ""
                extra = "; params/children go in the subtree's definition" if key in NODE_KEYS else ""
                raise _error(f"unknown key '{key}' in a subtree/include reference{hint}{extra}; "
                             f"allowed: {', '.join(REFERENCE_KEYS)}", at(key))
        name = name_override if name_override is not None else (self._name(data, at, "") or None)
        subtree = data.get("subtree")
        if "subtree" in data and (not isinstance(subtree, str) or not subtree):
            raise _error(f"subtree: must be a subtree name, got {short_repr(subtree)}", at("subtree"))
        line = at()[1]
        here = f"{scope.file}:{line}" if line is not None else scope.file

        if "include" not in data:
            if not isinstance(subtree, str):  # the caller saw "subtree" in data, and it was checked above
                raise _error(f"subtree: must be a subtree name, got {short_repr(subtree)}", at("subtree"))
            target_scope, entry = scope, subtree
            site = f"{here} uses subtree '{subtree}'"
            via_include = False
        else:
            include = data["include"]
            if not isinstance(include, str) or not include.strip():
                raise _error(f"include: must be a file path, got {short_repr(include)}", at("include"))
            path = Path(include)
            if not path.is_absolute():
                path = scope.base_dir / path
            file_data = self.parse(path, at("include"))
            resolved = path.resolve()
            file_root, file_subtrees, is_doc = self._split_document(file_data, str(path))
            target_scope = _Scope(str(path), path.parent, str(resolved), file_subtrees, scope.frames)
            entry = subtree if subtree is not None else "root"
            site = f"{here} includes {include}" + (f" (subtree '{subtree}')" if subtree else "")
            via_include = True
            if subtree is None and is_doc and file_root is None:
                raise _error(f"included file {path} has no root: (name one of its subtrees with subtree:)",
                             at("include"))

        frame = _Frame((target_scope.key, entry), site, via_include)
        for i, previous in enumerate(scope.frames):
            if previous.entry == frame.entry:
                loop = [*scope.frames[i + 1:], frame]
                kind = "include" if any(f.via_include for f in loop) else "subtree"
                raise _error(f"{kind} cycle: " + " -> ".join(f.site for f in loop), at("include" if via_include
                                                                                      else "subtree"))
        inner = _Scope(target_scope.file, target_scope.base_dir, target_scope.key, target_scope.subtrees,
                       (*scope.frames, frame))

        if entry == "root" and via_include:
            if is_doc:
                return self.node(file_root, inner, _where(file_data, "root", inner.file), name)
            return self.node(file_data, inner, _where(file_data, None, inner.file), name)
        subtrees = target_scope.subtrees
        if entry not in subtrees:
            what = "in this file" if not via_include else f"in {target_scope.file}"
            if not subtrees:
                raise _error(f"unknown subtree '{entry}': no subtrees: are defined {what}", at("subtree"))
            near = closest(entry, subtrees)
            hint = f" (did you mean '{near}'?)" if near else ""
            raise _error(f"unknown subtree '{entry}' {what}{hint}; defined: {', '.join(subtrees)}", at("subtree"))
        return self.node(subtrees[entry], inner, _where(subtrees, entry, inner.file), name)
