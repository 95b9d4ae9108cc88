"""``--grid FIELD=V1,V2,...``: hyperparameter grids from the command line and run files.

Values are numbers (ints for int fields) or, for tuple fields, ``64x64`` (``x`` between
entries); the grid is checked by :func:`jaxrl.workflow.sweep.validate_grid`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from jaxrl.workflow.sweep import validate_grid


def _number(field: str, token: str, integer: bool) -> float | int:
    try:
        value = float(token)
    except ValueError:
        raise ValueError(f"--grid {field}: {token!r} is not a number") from None
    if integer:
        if not value.is_integer():
            raise ValueError(f"--grid {field}: {token!r} is not an integer (the field is an int)")
        return int(value)
    return value


def _grid_value(field: str, token: Any, default: Any) -> Any:
    """One grid value: a number, or for a tuple field ``64x64`` (``x`` between entries;
    ``()`` or an empty token for the empty tuple)."""
    if isinstance(default, tuple):
        if isinstance(token, (list, tuple)):  # from a YAML file
            items = list(token)
        else:
            text = str(token).strip()
            items = [] if text in ("", "()") else text.split("x")
        integer = all(isinstance(v, int) and not isinstance(v, bool) for v in default)
        return tuple(_number(field, str(v).strip(), integer) for v in items)
    integer = isinstance(default, int) and not isinstance(default, bool)
    return _number(field, str(token), integer)


def parse_grid(
    entries: Sequence[str], base: Mapping[str, Any], config: Any
) -> dict[str, tuple[Any, ...]]:
    """``FIELD=V1,V2,...`` entries (replacing ``base``'s values of that field) as
    ``{field: values}``, validated. A field given twice on the command line is an error."""
    raw: dict[str, list[Any]] = {
        k: list(vs) if isinstance(vs, (list, tuple)) else [vs] for k, vs in base.items()
    }
    seen: set[str] = set()
    for entry in entries:
        name, sep, values = entry.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not values.strip() or not name:
            raise ValueError(f"--grid expects FIELD=V1,V2,..., got {entry!r}")
        if name in seen:
            raise ValueError(
                f"--grid {name} is given twice; list all its values once: --grid {name}=V1,V2,..."
            )
        seen.add(name)
        raw[name] = [v.strip() for v in values.split(",") if v.strip()]
    grid = {}
    for name, tokens in raw.items():
        default = getattr(config, name, None)
        grid[name] = tuple(_grid_value(name, t, default) for t in tokens)
        if len(set(grid[name])) != len(grid[name]):
            raise ValueError(f"--grid {name}: repeated value in {list(grid[name])}")
    validate_grid(config, grid)
    return grid


__all__ = ["parse_grid"]
