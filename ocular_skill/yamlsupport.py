"""YAML loading that remembers where every value came from, and safe type coercion.

Config files and behaviour-tree files are user-edited, so every error must name the file, line and column.
:func:`load_marked` parses with ``yaml.SafeLoader`` semantics (no tags that construct objects) and returns
plain dicts/lists whose mappings are :class:`MarkedDict`, which carry the position of each key.

Files come from other machines and other editors, so reading is bounded and strict: at most
:data:`MAX_FILE_BYTES` bytes, UTF-8 only (a UTF-8 byte-order mark is allowed), no NUL or other characters YAML
forbids, collections nested at most :data:`MAX_NESTING` deep, and no alias that refers to a collection it sits in
(a recursive structure). Each of these is a :class:`YamlError` naming the file, the line and column where the
limit was crossed and the limit itself, never a ``UnicodeDecodeError``, ``RecursionError`` or a hang.
Aliases of collections are shared, not copied, so a few kilobytes of aliases cannot expand into gigabytes here;
whoever expands them (the tree loader) counts what it builds.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
import re
import reprlib
import stat
import sys
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from ocular_skill.vocabulary import closest as closest  # re-exported: the did-you-mean helper lives there

MAX_FILE_BYTES = 64 * 1024
"""Largest YAML file read (bytes). The shipped config with a comment per key is 12 kB and the default tree 2 kB;
PyYAML's pure-Python parser takes seconds per 100 kB, so a larger file is refused instead of parsed."""

MAX_NESTING = 150
"""Deepest nesting of YAML collections (mappings and lists) in one file. A tree node written inline takes two
levels (the node and its children: list), so this allows 75 inline tree levels; deeper nesting is refused before
Python's recursion limit is reached."""


class YamlError(ValueError):
    """A problem in a user-edited YAML file, located as ``file:line:column: message``."""

    def __init__(
        self, message: str, file: str | Path | None = None, line: int | None = None, column: int | None = None
    ) -> None:
        self.message, self.file, self.line, self.column = message, file, line, column
        where = display_path(file) if file is not None else "<yaml>"
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")


def display_path(path: str | Path) -> str:
    """``path`` as text for a message: as is when printable, else its ``repr`` (a NUL or newline in a file name
    must not break the one-line message)."""
    text = str(path)
    return text if text.isprintable() else repr(text)


class _ShortRepr(reprlib.Repr):
    """``reprlib`` that also shortens MarkedDicts (a dict subclass reprlib would otherwise print in full)."""

    def repr_MarkedDict(self, x: dict, level: int) -> str:  # reprlib dispatches on repr_<type name>
        return self.repr_dict(x, level)


_SHORT = _ShortRepr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother, _SHORT.maxdict, _SHORT.maxlist = 2, 60, 60, 4, 4


def short_repr(value: Any, limit: int = 120) -> str:
    """A bounded ``repr`` (at most ``limit`` characters) for error messages: a value built from YAML aliases can
    be shared so widely that its full ``repr`` would be gigabytes."""
    text = _SHORT.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class MarkedDict(dict):
    """A mapping from YAML that knows its own position and each key's (1-based line, column)."""

    file: str | None = None
    line: int | None = None
    column: int | None = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.key_marks: dict[Any, tuple[int, int]] = {}

    def where(self, key: Any = None) -> tuple[str | None, int | None, int | None]:
        """(file, line, column) of ``key`` if given and known, else of the mapping itself."""
        if key is not None and key in self.key_marks:
            return (self.file, *self.key_marks[key])
        return (self.file, self.line, self.column)

    def error(self, message: str, key: Any = None) -> YamlError:
        return YamlError(message, *self.where(key))


class _MarkedLoader(yaml.SafeLoader):
    """SafeLoader whose mappings become :class:`MarkedDict` with key positions, bounded in nesting depth and
    refusing recursive aliases (see the module doc)."""

    source: str | None = None

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._open: list[yaml.Node] = []  # the collections being composed, outermost first

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        # composing is depth-first, so the collections still open are the chain of parents down to ``parent``
        if parent is None:
            self._open = []
        elif not self._open or self._open[-1] is not parent:
            for i in range(len(self._open) - 1, -1, -1):
                if self._open[i] is parent:
                    del self._open[i + 1:]
                    break
            else:
                self._open.append(parent)  # the first item of a collection that has just started
        event = self.peek_event()
        mark = event.start_mark
        if isinstance(event, yaml.AliasEvent):
            target = self.anchors.get(event.anchor)
            if target is not None and any(target is node for node in self._open):
                raise YamlError(f"alias *{event.anchor} refers to a collection it is part of (a recursive "
                                "structure)", self.source, mark.line + 1, mark.column + 1)
        elif isinstance(event, yaml.CollectionStartEvent) and len(self._open) >= MAX_NESTING:
            raise YamlError(f"collections are nested more than {MAX_NESTING} deep here (the limit, "
                            "ocular_skill.yamlsupport.MAX_NESTING)", self.source, mark.line + 1, mark.column + 1)
        return super().compose_node(parent, index)

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        # PyYAML's scalar constructors raise plain Python errors for values their resolver or tag promised (an
        # implicit date that is no date, ``!!int abc``, an int over Python's digit limit): located here
        try:
            return super().construct_object(node, deep)
        except YamlError:
            raise
        except (ValueError, TypeError, AttributeError, KeyError, OverflowError) as exc:
            raise _invalid_value(self, node, exc) from None

    def flatten_mapping(self, node: yaml.MappingNode) -> None:
        # PyYAML flattens a merged mapping in place, before its own construction when it is a merge source (defined
        # inside the mapping that merges it): its own keys are recorded at the first flattening, for
        # _construct_mapping's duplicate check, and two '<<' are refused there too
        if not hasattr(node, "own_keys"):
            merges = [k for k, _ in node.value if k.tag == _MERGE_TAG]
            if len(merges) > 1:  # PyYAML would keep the last one silently
                mark = merges[1].start_mark
                raise YamlError("duplicate key '<<' (merge several mappings with <<: [*a, *b])", self.source,
                                mark.line + 1, mark.column + 1)
            node.own_keys = {id(k) for k, _ in node.value if k.tag != _MERGE_TAG}  # type: ignore[attr-defined]
        super().flatten_mapping(node)


_TAG_PREFIX = "tag:yaml.org,2002:"


def _invalid_value(loader: _MarkedLoader, node: yaml.Node, exc: Exception) -> YamlError:
    tag = "!!" + node.tag[len(_TAG_PREFIX):] if node.tag.startswith(_TAG_PREFIX) else node.tag
    value = short_repr(node.value) if isinstance(node, yaml.ScalarNode) else f"this {type(node).__name__}"
    detail = f": {exc}" if isinstance(exc, (ValueError, OverflowError)) else ""
    if "int_max_str_digits" in detail:  # Python's advice is for programmers, not for the file's author
        detail = f": more than {sys.get_int_max_str_digits()} digits"
    message = f"invalid YAML: {value} is not a valid {tag}{detail}"
    if isinstance(node, yaml.ScalarNode) and node.style is None \
            and loader.resolve(yaml.ScalarNode, node.value, (True, False)) == node.tag:
        message += " (an unquoted value of that form is read as one: quote it if it is text)"
    mark = node.start_mark
    return YamlError(message, loader.source, mark.line + 1, mark.column + 1)


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _construct_mapping(loader: _MarkedLoader, node: yaml.MappingNode) -> MarkedDict:
    # merge keys (<<) as PyYAML resolves them: the mapping's own keys override merged ones, and of the merged
    # ones the first source's win (flatten_mapping orders them so that the later pair wins); only a key written
    # twice in the mapping itself is a duplicate
    loader.flatten_mapping(node)
    own: set[int] = node.own_keys  # type: ignore[attr-defined]  # recorded by _MarkedLoader.flatten_mapping
    out = MarkedDict()
    out.file = loader.source
    out.line, out.column = node.start_mark.line + 1, node.start_mark.column + 1
    explicit: set[Any] = set()
    pairs = sorted(node.value, key=lambda kv: id(kv[0]) in own)  # merged first
    for key_node, value_node in pairs:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise YamlError("mapping keys must be plain scalars", loader.source, key_node.start_mark.line + 1) from None
        if id(key_node) in own:
            if key in explicit:
                mark = key_node.start_mark
                raise YamlError(f"duplicate key '{key}'", loader.source, mark.line + 1, mark.column + 1)
            explicit.add(key)
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_marks[key] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
    return out


_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.2's floats that YAML 1.1 reads as text: an exponent without a '.' or without a sign (1e-3, 5e-1, 1.5e2), as
# people write them and as the ROS parameter file parser reads them
_MarkedLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
                                    list("-+.0123456789"))


def load_marked(path: str | Path) -> Any:
    """Parse a YAML file safely; every problem (unreadable, too large, not UTF-8, syntax) is a :class:`YamlError`
    with the file and, where there is one, the line and column."""
    return loads_marked(read_text(path), str(path))


def read_text(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (a leading byte-order mark dropped), at most ``max_bytes`` long.

    :class:`YamlError` naming the file for an impossible path (a NUL byte, a name over the file system's limit),
    a missing or unreadable file, a directory or device, a file over the limit, and for bytes that are not UTF-8
    (with the line and column of the first bad byte, and what the file seems to be instead).
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a pipe without a writer: no waiting
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise YamlError("not a regular file (a directory, device or pipe cannot be read as YAML)", path)
            with os.fdopen(fd, "rb") as f:
                fd = -1  # the file object closes it
                data = f.read(max_bytes + 1)
        finally:
            if fd >= 0:
                os.close(fd)
    except YamlError:
        raise
    except ValueError as exc:  # a NUL byte in the path, a path the file system encoding cannot express
        raise YamlError(f"invalid file path: {exc}", path) from None
    except OSError as exc:
        raise YamlError(f"cannot read file: {exc.strerror or exc}", path) from None
    if len(data) > max_bytes:
        raise YamlError(f"file is larger than {max_bytes} bytes (the limit, ocular_skill.yamlsupport.MAX_FILE_BYTES)"
                        f"; this one is {info.st_size} bytes", path)
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise YamlError("file is UTF-16 (it starts with a UTF-16 byte-order mark): save it as UTF-8", path, 1, 1)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    nul = data.find(b"\0")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        if nul < 0 or nul > exc.start:
            line, col = _line_column(data, exc.start)
            raise YamlError(f"file is not UTF-8 text: byte 0x{data[exc.start]:02x} cannot be decoded (Latin-1 or "
                            "another 8-bit encoding?): save it as UTF-8", path, line, col) from None
    if nul >= 0:
        line, col = _line_column(data, nul)
        raise YamlError("file holds a NUL byte (a binary file, or UTF-16 without a byte-order mark?)", path, line, col)
    return text


def _line_column(data: bytes, offset: int) -> tuple[int, int]:
    """1-based line and column (in characters, as far as they decode) of byte ``offset``."""
    line_start = data.rfind(b"\n", 0, offset) + 1
    column = len(data[line_start:offset].decode("utf-8", errors="replace")) + 1
    return data.count(b"\n", 0, offset) + 1, column


def loads_marked(text: str, source: str = "<string>") -> Any:
    """Parse YAML text safely, tagging mappings with positions in ``source``; errors are :class:`YamlError`."""
    loader = None
    line: int | None
    col: int | None
    try:
        loader = _MarkedLoader(text)  # checks for characters YAML forbids at once
        loader.source = source
        return loader.get_single_data()
    except YamlError:
        raise
    except yaml.reader.ReaderError as exc:
        line, col = _text_line_column(text, exc.position)
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        raise YamlError(f"invalid YAML: character {char!r} (U+{ord(char):04X}) is not allowed in YAML text",
                        source, line, col) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise YamlError(f"invalid YAML: {exc.problem or exc}", source, line, col) from None
    except yaml.YAMLError as exc:
        raise YamlError(f"invalid YAML: {exc}", source) from None
    except RecursionError:  # a last resort: MAX_NESTING is meant to stop well before
        raise YamlError("invalid YAML: nested too deeply to parse", source) from None
    finally:
        if loader is not None:
            loader.dispose()


def _text_line_column(text: str, position: int) -> tuple[int, int]:
    line_start = text.rfind("\n", 0, position) + 1
    return text.count("\n", 0, position) + 1, position - line_start + 1


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def coerce(value: Any, tp: Any, what: str) -> Any:
    """Convert a YAML value to type ``tp`` where that is safe, else raise ``ValueError`` naming ``what``.

    Safe means: int -> float, list -> tuple, a string among a ``Literal``'s options. Never str -> number or
    float -> int with loss, and never bool where a number is expected (YAML's ``yes`` is not 1).
    """
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin is typing.Literal:
        if value in args:
            return value
        raise ValueError(f"{what}: expected one of {', '.join(map(repr, args))}, got {short_repr(value)}")
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in args:
            if option is type(None):
                continue
            try:
                return coerce(value, option, what)
            except ValueError as exc:
                errors.append(str(exc))
        raise ValueError(errors[0] if len(errors) == 1
                         else f"{what}: {short_repr(value)} fits none of {_type_name(tp)}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{what}: expected a list, got {short_repr(value)}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ValueError(f"{what}: expected {len(args)} values, got {len(value)}")
            items = [coerce(v, a, f"{what}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))]
        else:
            inner = args[0] if args else Any
            items = [coerce(v, inner, f"{what}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{what}: expected a mapping, got {short_repr(value)}")
        kt, vt = args or (Any, Any)
        return {coerce(k, kt, what): coerce(v, vt, f"{what}.{k}") for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{what}: expected true or false, got {short_repr(value)}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return _bounded(value, what)
        if isinstance(value, float) and value.is_integer():
            return _bounded(int(value), what)
        raise ValueError(f"{what}: expected an integer, got {short_repr(value)}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise ValueError(f"{what}: expected a finite number, got {value}")
            return float(_bounded(value, what))
        raise ValueError(f"{what}: expected a number, got {short_repr(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{what}: expected a string, got {short_repr(value)}{text_hint(value)}")
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ValueError(f"{what}: expected {_type_name(tp)}, got {short_repr(value)}")


def text_hint(value: Any) -> str:
    """Why a value meant as text is not a string: YAML reads unquoted numbers (``1e5``), dates and words such as
    ``yes``/``on`` as what they look like. Empty for other values."""
    if value is None or isinstance(value, (bool, int, float, datetime.date)):
        return " (YAML reads an unquoted number, date, true/false, yes/no, on/off or null as that: quote the text)"
    return ""


MAX_NUMBER = 1e9
"""Largest magnitude a number from YAML may have: no tunable or tree parameter is meaningfully larger (a count of
frames, seconds in a day, pixels), and ``1.0e+23`` or ``.inf`` for one is a typo that would never time out, never
finish or overflow later."""


_Number = typing.TypeVar("_Number", int, float)


def _bounded(value: _Number, what: str) -> _Number:
    if abs(value) > MAX_NUMBER:
        raise ValueError(f"{what}: {value:g} is out of range (at most {MAX_NUMBER:g} in magnitude)")
    return value


def build_dataclass(cls: type, data: Any, what: str) -> Any:
    """Build dataclass ``cls`` from a (possibly partial) mapping; nested dataclasses recurse.

    Unknown keys and ill-typed values raise :class:`YamlError` at the offending key's position when the
    mapping came from :func:`load_marked`.
    """
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise YamlError(f"{what}: expected a mapping, got {short_repr(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        where = data.where(key) if isinstance(data, MarkedDict) else (None, None, None)
        if key not in fields:
            near = closest(str(key), fields)
            hint = f" (did you mean '{near}'?)" if near else ""
            raise YamlError(f"unknown key '{what}.{key}'{hint}; known: {', '.join(fields)}", *where)
        tp = hints[key]
        if dataclasses.is_dataclass(tp) and value is not None and not isinstance(value, dict):
            raise YamlError(f"{what}.{key}: expected a mapping of its keys, got {short_repr(value)}", *where)
        try:
            if dataclasses.is_dataclass(tp):
                kwargs[key] = build_dataclass(typing.cast(type, tp), value, f"{what}.{key}")  # a hint: a class
            else:
                kwargs[key] = coerce(value, tp, f"{what}.{key}")
        except YamlError:
            raise
        except ValueError as exc:
            raise YamlError(str(exc), *where) from None
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        where = _blamed_key(data, what, str(exc)) if isinstance(data, MarkedDict) else (None, None, None)
        raise YamlError(f"{what}: {exc}", *where) from None


def _blamed_key(data: MarkedDict, what: str, message: str) -> tuple[str | None, int | None, int | None]:
    """Where a dataclass's own validation error points: the key it names (``section.key`` first, else the first
    key named as a word), else the section itself (the culprit may be a default)."""
    section = what.rsplit(".", 1)[-1]
    named = [k for k in data if isinstance(k, str) and f"{section}.{k}" in message]
    if not named:
        hits = [(m.start(), k) for k in data if isinstance(k, str)
                for m in [re.search(rf"\b{re.escape(k)}\b", message)] if m]
        named = [k for _, k in sorted(hits)]
    return data.where(named[0]) if named else data.where()
