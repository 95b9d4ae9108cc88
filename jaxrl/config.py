"""Validation helpers for frozen config dataclasses.

Configs validate themselves in ``__post_init__`` with these checks. A numeric field may be a
traced array when a sweep vmaps over it; checks skip traced values (sweeps validate every
grid point concretely before tracing), so a config can be rebuilt inside ``jit``/``vmap``.
"""

from __future__ import annotations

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


__all__ = ["check_choice", "check_divisible", "check_positive_int", "check_range", "is_concrete"]
