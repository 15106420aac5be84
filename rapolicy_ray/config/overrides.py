"""``--set section.field=value`` overrides and strict dict loading for the frozen config dataclasses.

Every name is checked against the dataclass it addresses: an unknown key is
rejected with the closest valid one, a value is parsed by the field's declared
type (int, float, bool, str, ``X | None``), and the dataclass's own
``__post_init__`` then rejects contradictions (a batch that does not split
across the workers, a negative budget). Nothing here knows the fields by name,
so a new config field is settable the day it is added.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from ..core.choices import unknown

_NONE = ("none", "null")
_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _is_optional(tp) -> tuple[bool, Any]:
    """(allows None, the non-None type) of an annotation."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return type(None) in typing.get_args(tp), args[0] if len(args) == 1 else args
    return False, tp


def parse_value(text: str, tp, key: str):
    """``text`` as a value of annotation ``tp``; ValueError naming ``key`` and the expected type."""
    optional, base = _is_optional(tp)
    low = text.strip().lower()
    if optional and low in _NONE:
        return None
    if base not in (bool, int, float, str):
        raise ValueError(f"{key} cannot be set from the command line (type {base}); edit the preset instead")
    if base is bool:
        if low in _TRUE + _FALSE:
            return low in _TRUE
    else:
        try:
            value = base(text)
        except ValueError:
            value = None
        if value is not None and not (base is float and not math.isfinite(value)):
            return value
    hint = " (or none)" if optional else ""
    raise ValueError(f"{key}={text!r}: expected a{' finite' if base is float else ''} {base.__name__}{hint}, "
                     f"e.g. {key}={_example(base)}")


def _example(base) -> str:
    return {bool: "true", int: "4", float: "0.1", str: "name"}.get(base, "...")


def _resolve(cls, path: list[str], full: str):
    """The dataclass type at ``path[:-1]`` and the annotation of the last name; unknown names raise."""
    for depth, name in enumerate(path):
        hints = _hints(cls)
        if name not in hints or name not in _field_names(cls):
            where = ".".join(path[:depth]) or cls.__name__
            raise unknown(f"config key in {where}", name, _field_names(cls))
        tp = hints[name]
        if depth == len(path) - 1:
            if dataclasses.is_dataclass(tp):
                fields = ", ".join(_field_names(tp))
                raise ValueError(f"{full} is a section, not a value: set one of its fields ({fields})")
            return tp
        if not dataclasses.is_dataclass(tp):
            raise ValueError(f"{'.'.join(path[:depth + 1])} is a value, not a section: {full} does not exist")
        cls = tp
    raise AssertionError("unreachable")


def parse_at(cls, key: str, text: str):
    """``text`` as a value of field ``key`` (``a.b.c``) of dataclass ``cls``: unknown keys and bad values named."""
    return parse_value(text, _resolve(cls, key.split("."), key), key)


def _replace_at(obj, path: list[str], value):
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(obj, **{path[0]: _replace_at(getattr(obj, path[0]), path[1:], value)})


def apply_overrides(cfg, assignments: list[str]):
    """``cfg`` with each ``a.b.c=value`` applied in order; the dataclasses re-validate the result."""
    for item in assignments:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. --set learner.lr=1e-4")
        path = key.split(".")
        value = parse_value(text, _resolve(type(cfg), path, key), key)
        cfg = _replace_at(cfg, path, value)
    return cfg


def config_from_dict(cls, data: dict, where: str = ""):
    """Build dataclass ``cls`` from a nested dict (a config read back from JSON); unknown keys raise."""
    if not isinstance(data, dict):
        raise ValueError(f"{where or cls.__name__}: expected a mapping of fields, got {type(data).__name__}")
    hints, names = _hints(cls), _field_names(cls)
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise unknown(f"config key in {where or cls.__name__}", key, names)
        tp = hints[key]
        _, base = _is_optional(tp)
        if dataclasses.is_dataclass(base) and value is not None:
            kwargs[key] = config_from_dict(base, value, f"{where}.{key}".lstrip("."))
        else:
            kwargs[key] = tuple(value) if typing.get_origin(base) is tuple and isinstance(value, list) else value
    return cls(**kwargs)
