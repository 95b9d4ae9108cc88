"""Validation helpers for frozen config dataclasses.

Configs validate themselves in ``__post_init__`` with these checks. A numeric field may be a
traced array when a sweep vmaps over it; checks skip traced values (sweeps validate every
grid point concretely before tracing), so a config can be rebuilt inside ``jit``/``vmap``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np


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
    non-finite number (``inf``/``nan``; in an array or tuple too). Traced values are skipped.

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


__all__ = [
    "POLICY_SUM_TOL",
    "check_choice",
    "check_divisible",
    "check_finite_fields",
    "check_hidden_sizes",
    "check_policy_rows",
    "check_positive_int",
    "check_range",
    "is_concrete",
]
