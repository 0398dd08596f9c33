"""YAML loading that remembers where every value came from, and safe type coercion.

Config files and behaviour-tree files are user-edited, so every error must name the file, line and column.
:func:`load_marked` parses with ``yaml.SafeLoader`` semantics (no tags that construct objects) and returns
plain dicts/lists whose mappings are :class:`MarkedDict`, which carry the position of each key.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from ocular_skill.vocabulary import closest as closest  # re-exported: the did-you-mean helper lives there


class YamlError(ValueError):
    """A problem in a user-edited YAML file, located as ``file:line:column: message``."""

    def __init__(
        self, message: str, file: str | Path | None = None, line: int | None = None, column: int | None = None
    ) -> None:
        self.message, self.file, self.line, self.column = message, file, line, column
        where = str(file) if file is not None else "<yaml>"
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {message}")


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
    """SafeLoader whose mappings become :class:`MarkedDict` with key positions."""

    source: str | None = None


def _construct_mapping(loader: _MarkedLoader, node: yaml.MappingNode) -> MarkedDict:
    loader.flatten_mapping(node)
    out = MarkedDict()
    out.file = loader.source
    out.line, out.column = node.start_mark.line + 1, node.start_mark.column + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise YamlError("mapping keys must be plain scalars", loader.source, key_node.start_mark.line + 1) from None
        if key in out:
            mark = key_node.start_mark
            raise YamlError(f"duplicate key '{key}'", loader.source, mark.line + 1, mark.column + 1)
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_marks[key] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
    return out


_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_marked(path: str | Path) -> Any:
    """Parse a YAML file safely; syntax errors become :class:`YamlError` with the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise YamlError(f"cannot read file: {exc.strerror or exc}", path) from None
    return loads_marked(text, str(path))


def loads_marked(text: str, source: str = "<string>") -> Any:
    """Parse YAML text safely, tagging mappings with positions in ``source``."""
    loader = _MarkedLoader(text)
    loader.source = source
    try:
        return loader.get_single_data()
    except YamlError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise YamlError(f"invalid YAML: {exc.problem or exc}", source, line, col) from None
    except yaml.YAMLError as exc:
        raise YamlError(f"invalid YAML: {exc}", source) from None
    finally:
        loader.dispose()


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
        raise ValueError(f"{what}: expected one of {', '.join(map(repr, args))}, got {value!r}")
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
        raise ValueError(errors[0] if len(errors) == 1 else f"{what}: {value!r} fits none of {_type_name(tp)}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{what}: expected a list, got {value!r}")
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
            raise ValueError(f"{what}: expected a mapping, got {value!r}")
        kt, vt = args or (Any, Any)
        return {coerce(k, kt, what): coerce(v, vt, f"{what}.{k}") for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{what}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ValueError(f"{what}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ValueError(f"{what}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{what}: expected a string, got {value!r}")
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ValueError(f"{what}: expected {_type_name(tp)}, got {value!r}")


def build_dataclass(cls: type, data: Any, what: str) -> Any:
    """Build dataclass ``cls`` from a (possibly partial) mapping; nested dataclasses recurse.

    Unknown keys and ill-typed values raise :class:`YamlError` at the offending key's position when the
    mapping came from :func:`load_marked`.
    """
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise YamlError(f"{what}: expected a mapping, got {data!r}")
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
            raise YamlError(f"{what}.{key}: expected a mapping of its keys, got {value!r}", *where)
        try:
            if dataclasses.is_dataclass(tp):
                kwargs[key] = build_dataclass(tp, value, f"{what}.{key}")
            else:
                kwargs[key] = coerce(value, tp, f"{what}.{key}")
        except YamlError:
            raise
        except ValueError as exc:
            raise YamlError(str(exc), *where) from None
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        raise YamlError(f"{what}: {exc}", *(data.where() if isinstance(data, MarkedDict) else (None,))) from None
