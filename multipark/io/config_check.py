"""Type checks of configuration mappings (YAML, checkpoints) against their dataclass fields.

A YAML file can hold a string where a count belongs (``scenes: two``) or a number where a
section belongs (``model: 3``). :func:`check_types` refuses such values up front, with an
:class:`InputError` naming the field, instead of letting them fail later, deep inside the work.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing

from multipark.io.errors import InputError

_NAMES = {bool: "true or false", int: "a whole number", float: "a number", str: "a string", dict: "a mapping"}
_PLURALS = {bool: "true/false values", int: "whole numbers", float: "numbers", str: "strings", dict: "mappings"}


def _kind(v) -> str:
    """How a YAML reader would name the type of ``v``."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, int):
        return "whole number"
    if isinstance(v, float):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        return "list"
    if isinstance(v, dict):
        return "mapping"
    return type(v).__name__


def _shown(v) -> str:
    text = repr(v)
    return f"{_kind(v)} {text if len(text) <= 40 else text[:37] + '...'}"


def _args(tp) -> tuple:
    return typing.get_args(tp)


def _is_union(tp) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def _describe(tp) -> str:
    if tp in _NAMES:
        return _NAMES[tp]
    if tp is type(None):
        return "null"
    if _is_union(tp):
        return " or ".join(_describe(a) for a in _args(tp))
    origin = typing.get_origin(tp)
    if origin is dict:
        return "a mapping"
    if origin in (tuple, list):
        args = _args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_PLURALS.get(args[0], 'values')}"
        if args and all(a == args[0] for a in args):
            return f"a list of {len(args)} {_PLURALS.get(args[0], 'values')}"
        return "a list"
    return getattr(tp, "__name__", str(tp))


def _fits(v, tp) -> bool:
    """Whether ``v`` (as read from YAML or JSON) is a value of the annotated type ``tp``."""
    if tp is typing.Any:
        return True
    if tp is type(None):
        return v is None
    if tp is bool:
        return isinstance(v, bool)
    if tp is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if tp is float:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if tp is str:
        return isinstance(v, str)
    if tp is dict:
        return isinstance(v, dict)
    if _is_union(tp):
        return any(_fits(v, a) for a in _args(tp))
    origin = typing.get_origin(tp)
    if origin is dict:
        return isinstance(v, dict)
    if origin in (tuple, list):
        if not isinstance(v, (list, tuple)):
            return False
        args = _args(tp)
        if not args:
            return True
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(x, args[0]) for x in v)
        return len(v) == len(args) and all(_fits(x, a) for x, a in zip(v, args))
    return True  # a type these checks do not know: left to the dataclass


def check_types(cls, values, section: str = "") -> None:
    """Refuse values of a configuration mapping whose type does not fit ``cls``'s fields.

    Keys that are no field of ``cls`` are ignored here (the caller reports them); a field whose
    type is itself a dataclass must be a mapping, checked the same way.

    Args:
        cls: a dataclass.
        values: the mapping read from a file.
        section: dotted name of the mapping within its file (``"model"``), for the messages.

    Raises:
        InputError: naming the field (``section.name``), the expected and the given type.
    """
    if not isinstance(values, dict):
        raise InputError(f"expected a mapping, got {_shown(values)}", field=section or None)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        v, tp = values[f.name], hints.get(f.name, typing.Any)
        where = f"{section}.{f.name}" if section else f.name
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            if not isinstance(v, tp):
                check_types(tp, v, where)
        elif not _fits(v, tp):
            raise InputError(f"expected {_describe(tp)}, got {_shown(v)}", field=where)


def yaml_error_text(e: Exception) -> str:
    """One line for a PyYAML parse error: where it is and what is wrong."""
    mark, problem = getattr(e, "problem_mark", None), getattr(e, "problem", None)
    if mark is not None and problem:
        return f"malformed YAML at line {mark.line + 1} column {mark.column + 1}: {problem}"
    return f"malformed YAML: {' '.join(str(e).split())}"


def build_known(cls, d: dict, section: str):
    """``cls(**d)`` for a config dataclass, refusing keys that are not its fields.

    Raises:
        ValueError: naming the section and the unknown field(s).
    """
    unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"{section} config: unknown field(s) {', '.join(unknown)}")
    return cls(**d)
