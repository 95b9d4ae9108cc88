"""Validation helpers for frozen config dataclasses, and the rule that splits their fields.

Configs validate themselves in ``__post_init__`` with these checks, always on concrete
values. A field is **numeric** when the config declares it a ``float`` (:func:`is_numeric_field`):
a learner's compiled program receives its numeric fields as arguments (the config passed to
its :class:`~jaxrl.training.Program`, see :func:`with_numeric`), so a sweep or a relaunch may
change them without compiling. Every other field is **structural** (shapes, Python control
flow): a new value is a new program. :func:`document_fields` writes both lists into a config's
docstring from the rule.

``check_range`` skips traced values (``jaxrl.dp`` validates arguments that may be traced);
learner configs never hold traced values, since :func:`with_numeric` copies a validated config
without running ``__post_init__`` again.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import typing
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import numpy as np

log = logging.getLogger(__name__)


def is_concrete(value: Any) -> bool:
    """True when ``value`` is a Python/NumPy number or a concrete (non-traced) array."""
    if not isinstance(value, jax.Array):
        return True
    try:
        np.asarray(value)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return False
    return True


def _as_float(value: Any) -> float | None:
    if not is_concrete(value):
        return None
    arr = np.asarray(value)
    if arr.ndim:  # a batch of values (e.g. a grid axis): check each
        return None
    return float(arr)


def check_range(
    name: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``low <= value <= high`` (or open)."""
    if is_concrete(value) and np.ndim(value):
        for v in np.asarray(value).ravel():
            check_range(name, v, low, high, low_open=low_open, high_open=high_open)
        return
    x = _as_float(value)
    if x is None:
        return
    lo_ok = x > low if low_open else x >= low
    hi_ok = x < high if high_open else x <= high
    if math.isnan(x) or not (lo_ok and hi_ok):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ValueError(f"{name} must be in {lb}{low}, {high}{hb}, got {value!r}")


def _all_finite(value: Any) -> bool:
    """False when ``value`` (a number, array or sequence of them) holds an ``inf`` or ``nan``;
    traced arrays, booleans, strings and other values count as finite."""
    if isinstance(value, bool | str | None):
        return True
    if isinstance(value, int | float):
        return math.isfinite(value)
    if isinstance(value, tuple | list):
        return all(_all_finite(v) for v in value)
    if isinstance(value, np.ndarray | np.generic | jax.Array):
        if not is_concrete(value):
            return True
        arr = np.asarray(value)
        return not np.issubdtype(arr.dtype, np.inexact) or bool(np.isfinite(arr).all())
    return True


def check_finite_fields(config: Any) -> None:
    """Raise ``ValueError`` naming the first field of the dataclass ``config`` that holds a
    non-finite number (``inf``/``nan``; in an array or tuple too). Traced values are skipped
    (``jaxrl eval`` still builds policies from traced configs).

    Every learner config calls this first in its ``__post_init__``.
    """
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if not _all_finite(value):
            shown = value if np.size(value) <= 8 else f"an array of shape {np.shape(value)}"
            raise ValueError(f"{field.name} must be finite (no inf or nan), got {shown!r}")


def check_hidden_sizes(name: str, value: Any) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a non-empty tuple of positive
    ints (network layer widths)."""
    if not isinstance(value, tuple) or not value:
        raise ValueError(f"{name} must be a non-empty tuple of ints, got {value!r}")
    for width in value:
        check_positive_int(f"{name} entries", width)


POLICY_SUM_TOL = 1e-5  # |sum_a pi(a|s) - 1| allowed in a stochastic policy's rows


def check_policy_rows(what: str, probs: Any) -> None:
    """Raise ``ValueError`` (message starting with ``what``) unless the concrete ``[..., A]``
    array ``probs`` holds finite, non-negative probabilities whose rows sum to 1 within
    :data:`POLICY_SUM_TOL`. The one policy check of ``jaxrl.dp`` and ``jaxrl.tabular``."""
    p = np.asarray(probs, np.float64)
    if not np.isfinite(p).all() or (p < 0).any():
        raise ValueError(f"{what}: probabilities must be finite and non-negative")
    sums = p.sum(-1)
    bad = np.abs(sums - 1.0) > POLICY_SUM_TOL
    if bad.any():
        s = np.unravel_index(int(np.argmax(bad)), bad.shape)
        row = s[0] if len(s) == 1 else s
        raise ValueError(
            f"{what}: rows must sum to 1 (tol {POLICY_SUM_TOL}); row {row} sums to {sums[s]:.6g}"
        )


def check_positive_int(name: str, value: Any, *, allow_zero: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a positive int."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not ok or value < (0 if allow_zero else 1):
        kind = "a non-negative" if allow_zero else "a positive"
        raise ValueError(f"{name} must be {kind} int, got {value!r}")


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")


def check_divisible(name: str, numerator: int, denominator: int, what: str) -> None:
    """Raise ``ValueError`` unless ``denominator`` divides ``numerator``."""
    if denominator <= 0 or numerator % denominator:
        raise ValueError(f"{name}: {what} ({numerator}) must be divisible by {denominator}")


# --------------------------------------------------------------------------- numeric fields


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _declares_float(config_cls: type, name: str) -> bool | None:
    """Whether the dataclass field's annotation admits ``float`` (``None``: unknown)."""
    try:
        hint = typing.get_type_hints(config_cls)[name]
    except (NameError, TypeError, KeyError) as exc:  # annotations that do not resolve here
        log.debug("Type of %s.%s unknown (%s); judging by values", config_cls, name, exc)
        return None
    args = typing.get_args(hint) or (hint,)
    return float in args


def is_numeric_field(base_config: Any | None, name: str, values: Sequence[Any]) -> bool:
    """The rule: a field is numeric when the config holds a float there, or ``None`` in a field
    declared ``float | None``; bools, ints, strings and tuples are structural. Without a config
    (a plain sweep function), values that are all numbers, one of them a float, are numeric."""
    if base_config is None:
        return all(_is_number(v) for v in values) and any(
            isinstance(v, (float, np.floating)) for v in values
        )
    value = getattr(base_config, name)
    if isinstance(value, bool):
        return False
    if isinstance(value, (float, np.floating)):
        return True
    if value is None:
        declared = _declares_float(type(base_config), name)
        if declared is not None:
            return declared
        return all(isinstance(v, (float, np.floating)) for v in values)
    return False


def numeric_fields(config: Any) -> tuple[str, ...]:
    """The numeric fields of the dataclass ``config`` that hold a value (not ``None``): what
    its learner's compiled program receives as arguments."""
    return tuple(
        f.name
        for f in dataclasses.fields(config)
        if getattr(config, f.name) is not None
        and is_numeric_field(config, f.name, (getattr(config, f.name),))
    )


def numeric_values(config: Any) -> dict[str, Any]:
    """``{name: value}`` of :func:`numeric_fields`."""
    return {name: getattr(config, name) for name in numeric_fields(config)}


def with_numeric(config: Any, values: Mapping[str, Any]) -> Any:
    """A copy of the validated ``config`` with the numeric fields ``values`` replaced (numbers
    or arrays, traced ones included), *without* running ``__post_init__`` again: how a
    learner's program receives its hyperparameters. Sweeps validate every grid point
    concretely before anything is traced. ``ValueError`` names a field that is not numeric."""
    allowed = {
        f.name
        for f in dataclasses.fields(config)
        if is_numeric_field(config, f.name, (getattr(config, f.name),))
    }
    bad = sorted(set(values) - allowed)
    if bad:
        raise ValueError(
            f"{', '.join(bad)}: not numeric field(s) of {type(config).__name__} (numeric: "
            f"{', '.join(sorted(allowed)) or 'none'}); a structural field needs a new config"
        )
    new = copy.copy(config)
    for name, value in values.items():
        object.__setattr__(new, name, value)
    return new


def field_lists(config_cls: type) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(numeric, structural)`` field names of a config class, by :func:`is_numeric_field` on
    its default instance."""
    default = config_cls()
    names = [f.name for f in dataclasses.fields(config_cls)]
    numeric = tuple(n for n in names if is_numeric_field(default, n, (getattr(default, n),)))
    return numeric, tuple(n for n in names if n not in numeric)


def document_fields(config_cls: type) -> type:
    """Class decorator (above ``@dataclass``): append the :func:`field_lists` of the config to
    its docstring, so the lists follow the rule instead of being written by hand."""
    numeric, structural = field_lists(config_cls)
    listed = lambda names: ", ".join(f"``{n}``" for n in names) or "none"  # noqa: E731
    doc = (config_cls.__doc__ or "").rstrip()
    config_cls.__doc__ = (
        f"{doc}\n\n    Numeric (arguments of the compiled program: a sweep or a relaunch "
        f"changes them without compiling): {listed(numeric)}.\n\n    Structural (one compiled "
        f"program per combination of values): {listed(structural)}.\n"
    )
    return config_cls


__all__ = [
    "POLICY_SUM_TOL",
    "check_choice",
    "check_divisible",
    "check_finite_fields",
    "check_hidden_sizes",
    "check_policy_rows",
    "check_positive_int",
    "check_range",
    "document_fields",
    "field_lists",
    "is_concrete",
    "is_numeric_field",
    "numeric_fields",
    "numeric_values",
    "with_numeric",
]
