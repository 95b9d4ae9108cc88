"""Values from run files (YAML/TOML) and flags, checked against a config's type hints.

:func:`coerce` checks one value read from a file against a field's hint (lists become tuples,
``1e6`` is an int where the field is one); :func:`config_from_dict` / :func:`config_to_dict`
convert a config dataclass from and to the plain values a ``config.yaml`` stores;
:func:`integral_flags` lets int flags take ``1e6`` on the command line.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

from jaxrl.workflow.summary import plain


def _integral(token: str, default: Any) -> Any:
    """``token`` as an int when it is an integral number such as ``1e6``, else ``default``."""
    try:
        value = float(token)
    except ValueError:
        return default
    return int(value) if value.is_integer() and abs(value) < 2**63 else default


def is_int_hint(hint: Any) -> bool:
    """``hint`` is ``int``, possibly ``Annotated`` or ``Optional``."""
    if typing.get_origin(hint) is Annotated:
        return is_int_hint(typing.get_args(hint)[0])
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return len(args) == 1 and is_int_hint(args[0])
    return hint is int


def integral_flags(argv: Sequence[str], int_fields: set[str]) -> list[str]:
    """Rewrite ``--FIELD 1e6`` / ``--FIELD=1e6`` of int fields to ``1000000`` (tyro takes
    ints in Python's syntax only)."""
    out, argv = [], list(argv)
    for i, arg in enumerate(argv):
        prev = argv[i - 1] if i else ""
        if arg.startswith("--") and "=" in arg:
            flag, _, value = arg.partition("=")
            if _flag_field(flag) in int_fields:
                arg = f"{flag}={_integral(value, value)}"
        elif prev.startswith("--") and "=" not in prev and _flag_field(prev) in int_fields:
            arg = str(_integral(arg, arg))
        out.append(arg)
    return out


def _flag_field(flag: str) -> str:
    return flag[2:].rsplit(".", 1)[-1].replace("-", "_")


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def coerce(name: str, value: Any, hint: Any) -> Any:
    """Check a value read from a file against a field's type hint; lists become tuples."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Annotated:
        return coerce(name, value, args[0])
    if hint is Any or hint is object or isinstance(hint, typing.TypeVar):
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return coerce(name, value, arg)
            except ValueError:
                pass
        raise ValueError(f"{name} must be {_type_name(hint)}, got {value!r}")
    if origin is Literal:
        if value not in args:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, str):  # PyYAML reads 1e6 (no dot) as a string
            value = _integral(value, value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} must be an int, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, str):  # PyYAML reads 1e-3 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {value!r}")
        return value
    if origin in (tuple, list, Sequence):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{name} must be a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ValueError(f"{name} must have {len(args)} entries, got {value!r}")
            return tuple(
                coerce(f"{name}[{i}]", v, a)
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            )
        item = args[0] if args else Any
        out = [coerce(f"{name}[{i}]", v, item) for i, v in enumerate(value)]
        return tuple(out) if origin is not list else out
    return value


def config_fields(config_cls: type) -> dict[str, Any]:
    """``{field: type hint}`` of the settable fields of a config dataclass."""
    hints = typing.get_type_hints(config_cls, include_extras=True)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(config_cls) if f.init}


def config_from_dict(config_cls: type, values: Mapping[str, Any], source: str) -> Any:
    """Build ``config_cls`` from file values; unknown fields and wrong types name the field."""
    fields = config_fields(config_cls)
    unknown = [k for k in values if k not in fields]
    if unknown:
        import difflib

        hints = [difflib.get_close_matches(k, fields, n=1) for k in unknown]
        near = "".join(f" (did you mean {h[0]!r}?)" for h in hints if h)
        raise ValueError(
            f"{source}: unknown {config_cls.__name__} field(s) {', '.join(map(repr, unknown))}"
            f"{near}; fields: {', '.join(fields)}"
        )
    kwargs = {k: coerce(k, v, fields[k]) for k, v in values.items()}
    try:
        return config_cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def config_to_dict(config: Any) -> dict[str, Any]:
    out = {}
    for name in config_fields(type(config)):
        try:
            out[name] = plain(getattr(config, name))
        except ValueError:
            raise ValueError(
                f"Config field {name} holds {type(getattr(config, name)).__name__}, which a "
                "run config (YAML) cannot store; set it in Python instead"
            ) from None
    return out


__all__ = [
    "coerce",
    "config_fields",
    "config_from_dict",
    "config_to_dict",
    "integral_flags",
    "is_int_hint",
]
