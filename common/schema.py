"""Strict reading of JSON documents (a dataset's manifest, its config, a run's team
config) into typed values, and the writing of config dataclasses back to JSON.

Every check raises :class:`common.errors.SchemaError` with one line naming the dotted
key (``config.camera.width``) and what it must be. :func:`dataclass_from_dict` reads a
frozen config dataclass from its ``to_dict()``: every field present, none unknown, each
of its declared type (``int``, ``float``, ``bool``, ``str``, ``tuple[int, ...]``,
``tuple[float, float]`` or a nested config dataclass). A field marked ``OPTIONAL`` in its
metadata (``field(default=None, metadata=OPTIONAL)``, of type ``X | None``) may be absent,
and then takes its default: a ``to_dict()`` leaves it out while it is unset, so documents
written before the field existed read unchanged; when present it must be an ``X`` (never
``null``). :func:`dataclass_to_dict` is its writer: the fields as plain JSON types, an
``OPTIONAL`` field left out while it is unset.

A setting that a ``to_dict()`` writes only when it is not its default (so that a document
written before the setting existed stays the same) is read by :func:`non_default`: absent,
the default; present, it must be another value.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing

from common.errors import SchemaError

OPTIONAL = {"optional": True}  # dataclass field metadata: the key may be absent (see the module)


def describe(value) -> str:
    """``'120' (a string)``: a value and its JSON type, for messages."""
    kinds = {bool: "true/false", int: "a whole number", float: "a number", str: "a string",
             list: "a list", dict: "an object", type(None): "null"}
    if isinstance(value, (list, dict)):
        return f"{kinds[type(value)]} of {len(value)}"
    if value is None:
        return "null"
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{text} ({kinds.get(type(value), type(value).__name__)})"


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def require_bool(value, where: str) -> bool:
    if not isinstance(value, bool):
        raise SchemaError(f"{where} must be true or false, got {describe(value)}")
    return value


def non_default(d: dict, key: str, default, where: str, what: str, valid=None):
    """``d[key]`` of a setting written only when it is not ``default``: the default when
    absent; present, it must be ``what`` (``valid(value)`` true) and not the default."""
    if key not in d:
        return default
    value = d[key]
    if (valid is not None and not valid(value)) or value == default:
        raise SchemaError(f"{_key(where, key)} must be {what} (absent: {default if default != '' else 'none'}), "
                          f"got {describe(value)}")
    return value


def require_object(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise SchemaError(f"{where} must be a JSON object, got {describe(value)}")
    return value


def require_keys(d: dict, where: str, required, optional=()) -> None:
    """Every ``required`` key present and no key outside ``required`` and ``optional``."""
    known = list(required) + list(optional)
    unknown = sorted(set(d) - set(known), key=str)
    if unknown:
        raise SchemaError(f"{_key(where, unknown[0])} is not a known key (known: {', '.join(known)})")
    missing = [k for k in required if k not in d]
    if missing:
        raise SchemaError(f"{_key(where, missing[0])} is missing")


def require_int(value, where: str, minimum: int | None = None) -> int:
    if not is_int(value):
        raise SchemaError(f"{where} must be a whole number, got {describe(value)}")
    if minimum is not None and value < minimum:
        raise SchemaError(f"{where} must be at least {minimum}, got {value}")
    return value


def require_number(value, where: str) -> float:
    if not is_number(value) or not math.isfinite(value):
        raise SchemaError(f"{where} must be a finite number, got {describe(value)}")
    return value


def require_str(value, where: str) -> str:
    if not isinstance(value, str):
        raise SchemaError(f"{where} must be a string, got {describe(value)}")
    return value


def require_list(value, where: str, length: int | None = None) -> list:
    if not isinstance(value, list):
        raise SchemaError(f"{where} must be a JSON list, got {describe(value)}")
    if length is not None and len(value) != length:
        raise SchemaError(f"{where} must hold {length} values, got {len(value)}")
    return value


def _key(where: str, key) -> str:
    return f"{where}.{key}" if where else str(key)


def _read(tp, value, where: str):
    """``value`` (from JSON) as the Python value of annotation ``tp``."""
    if dataclasses.is_dataclass(tp):
        return dataclass_from_dict(tp, value, where)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        # ``X | None`` (an OPTIONAL field): absent means None; when present, an X.
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) != 1:
            raise TypeError(f"{where}: no reader for fields of type {tp!r}")  # a programming error
        return _read(args[0], value, where)
    if tp is bool:
        return require_bool(value, where)
    if tp is int:
        return require_int(value, where)
    if tp is float:
        return float(require_number(value, where))
    if tp is str:
        return require_str(value, where)
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            items = require_list(value, where)
            return tuple(_read(args[0], v, f"{where}[{i}]") for i, v in enumerate(items))
        items = require_list(value, where, length=len(args))
        return tuple(_read(t, v, f"{where}[{i}]") for i, (t, v) in enumerate(zip(args, items)))
    raise TypeError(f"{where}: no reader for fields of type {tp!r}")  # a programming error


def dataclass_from_dict(cls, d, where: str):
    """An instance of dataclass ``cls`` from its JSON object ``d``, strictly (see the module)."""
    d = require_object(d, where)
    fields = dataclasses.fields(cls)
    required = [f.name for f in fields if not f.metadata.get("optional")]
    optional = [f.name for f in fields if f.metadata.get("optional")]
    require_keys(d, where, required, optional)
    hints = typing.get_type_hints(cls)
    return cls(**{f.name: _read(hints[f.name], d[f.name], _key(where, f.name)) for f in fields if f.name in d})


def _plain(value):
    if dataclasses.is_dataclass(value):
        return dataclass_to_dict(value)
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def dataclass_to_dict(obj) -> dict:
    """A config dataclass as the JSON object :func:`dataclass_from_dict` reads: every field
    in field order, tuples as lists, nested dataclasses as objects (written the same way);
    an ``OPTIONAL`` field only when it is set."""
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get("optional") and value is None:
            continue
        out[f.name] = _plain(value)
    return out
