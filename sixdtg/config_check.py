"""Up-front checks of configuration dataclasses: type, range and finiteness of every field, and unknown keys.

Every config of the toolkit (``SceneConfig``, ``TableConfig``, ``RenderConfig``, ``CameraConfig``,
``AssetBuildConfig``, ``SamplerConfig``, ``LabelConfig``) calls :func:`check_fields` first thing in its
``__post_init__``, and every ``from_dict`` calls :func:`check_keys`, so that a wrong config stops with
a :class:`~sixdtg.errors.ConfigError` naming the field before any work starts and before anything is
written. The checks never convert a value: a valid config keeps exactly its values, and so its
``to_dict()`` (part of a dataset's identity).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing

from sixdtg.errors import ConfigError

MAX_SEED = 2**63 - 1
"""Seeds are integers in [0, MAX_SEED]."""


def _type_name(t) -> str:
    if t is type(None):
        return "null"
    if isinstance(t, type):
        return {"int": "an integer", "float": "a finite number", "str": "a string", "bool": "true or false"}.get(
            t.__name__, t.__name__
        )
    return str(t).replace("typing.", "")


def _check_value(v, t, name: str) -> None:
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return
        rest = [a for a in args if a is not type(None)]
        errors = []
        for a in rest:
            try:
                _check_value(v, a, name)
                return
            except ConfigError as exc:
                errors.append(exc)
        if len(rest) == 1:
            raise errors[0]
        raise ConfigError(f"{name} must be one of {', '.join(_type_name(a) for a in args)}, got {v!r:.80}")
    if origin is tuple:
        if not isinstance(v, (tuple, list)):
            raise ConfigError(f"{name} must be a list, got {v!r:.80}")
        if len(args) == 2 and args[1] is Ellipsis:
            for i, x in enumerate(v):
                _check_value(x, args[0], f"{name}[{i}]")
            return
        if len(v) != len(args):
            what = "a pair (min, max) of numbers" if len(args) == 2 else f"{len(args)} finite numbers"
            raise ConfigError(f"{name} must be {what}, got {v!r:.80}")
        for i, (x, a) in enumerate(zip(v, args)):
            _check_value(x, a, f"{name}[{i}]")
        return
    if t is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{name} must be true or false, got {v!r:.80}")
        return
    if t is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name} must be an integer, got {v!r:.80}")
        return
    if t is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name} must be a number, got {v!r:.80}")
        if not math.isfinite(v):
            raise ConfigError(f"{name} must be finite, got {v!r}")
        return
    if t is str:
        if not isinstance(v, str):
            raise ConfigError(f"{name} must be a string, got {v!r:.80}")
        return
    if dataclasses.is_dataclass(t):
        if not isinstance(v, t):
            raise ConfigError(f"{name} must be a {t.__name__} section (a JSON object), got {v!r:.80}")
        return
    raise AssertionError(f"no check for field type {t!r} of {name}")  # a new field type: add its check


def check_fields(obj, where: str, ranges: dict | None = None) -> None:
    """Type of every field of dataclass ``obj`` (from its annotations), then ``ranges``.

    ranges : ``{field: (lo, hi)}`` or ``(lo, hi, "open"|"closed"|"lo_open"|"hi_open")``, either bound
        None for none; default closed. Errors read ``where.field must be ..., got ...``.
    """
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        _check_value(getattr(obj, f.name), hints[f.name], f"{where}.{f.name}")
    for name, spec in (ranges or {}).items():
        lo, hi = spec[0], spec[1]
        kind = spec[2] if len(spec) > 2 else "closed"
        check_range(getattr(obj, name), f"{where}.{name}", lo, hi, kind)


def check_range(v, name: str, lo=None, hi=None, kind: str = "closed") -> None:
    lo_open = kind in ("open", "lo_open")
    hi_open = kind in ("open", "hi_open")
    ok = True
    if lo is not None:
        ok &= v > lo if lo_open else v >= lo
    if hi is not None:
        ok &= v < hi if hi_open else v <= hi
    if not ok:
        left = "" if lo is None else ("(" if lo_open else "[") + f"{lo}"
        right = "" if hi is None else f"{hi}" + (")" if hi_open else "]")
        if lo is None:
            want = f"{'<' if hi_open else '<='} {hi}"
        elif hi is None:
            want = f"{'>' if lo_open else '>='} {lo}"
        else:
            want = f"in {left}, {right}"
        raise ConfigError(f"{name} must be {want}, got {v!r}")


def check_keys(cls, d, where: str) -> dict:
    """``d`` as a dict after refusing a non-object and keys that are not fields of dataclass ``cls``."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a JSON object of {cls.__name__} fields, got {d!r:.80}")
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(str(k) for k in d if k not in known)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
            f"known keys: {', '.join(known)}"
        )
    return dict(d)
