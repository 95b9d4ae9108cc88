"""Shared pieces of the tabular reproductions (``experiments/tabular/*.py``).

* :func:`history_fn` -- a :func:`jaxrl.workflow.sweep.run_sweep` function that also records a quantity
  of the carry after every episode (e.g. the value table, for RMS-error curves);
* :func:`summarize` -- :func:`jaxrl.workflow.stats.aggregate` over seeds, in column chunks (the
  bootstrap's ``[..., resamples, seeds]`` temporary stays small);
* :func:`band` -- a mean curve with its 95% bootstrap confidence band;
* :func:`on_grid` -- per-seed step functions (e.g. "episodes completed by time step t")
  resampled on a common x grid, so seeds with different episode lengths can be averaged;
* :func:`save_outputs` -- the figure (PNG), a JSON summary and CSV tables under
  ``results/<name>/``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxrl.tabular import make_train  # noqa: E402
from jaxrl.workflow.stats import aggregate  # noqa: E402

COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:gray")


def history_fn(env, env_params, base_config, record: Callable[[Any], Any]):
    """``fn(key, hparams) -> (result, history)`` for :func:`jaxrl.workflow.sweep.run_sweep`.

    ``history`` stacks ``record(carry)`` after each training update (``[E, ...]``); the first
    entry ``record(init carry)`` is prepended, so ``history[e]`` is after ``e`` episodes.
    """

    def fn(key, hparams):
        trainer = make_train(dataclasses.replace(base_config, **hparams), env, env_params)
        carry0 = trainer.init(key)

        def body(carry, _):
            carry, metrics = trainer.update(carry)
            return carry, (metrics, record(carry))

        carry, (metrics, hist) = jax.lax.scan(body, carry0, None, length=trainer.num_updates)
        hist = jax.tree.map(
            lambda h0, h: jax.numpy.concatenate([h0[None], h]), record(carry0), hist
        )
        return trainer.finalize(carry, metrics), hist

    fn.base_config = base_config
    return fn


def summarize(x: np.ndarray, axis: int = 0, num_resamples: int = 2000, max_elems: int = 20_000_000):
    """:func:`jaxrl.workflow.stats.aggregate` along ``axis`` (seeds), chunked over the other axes."""
    x = np.moveaxis(np.asarray(x, np.float64), axis, -1)
    lead = x.shape[:-1]
    flat = x.reshape(-1, x.shape[-1])
    step = max(1, max_elems // (num_resamples * flat.shape[-1]))
    parts = [
        aggregate(flat[i : i + step], axis=-1, num_resamples=num_resamples)
        for i in range(0, len(flat), step)
    ]
    fields = [  # a scalar field (``num_diverged=0``) is broadcast to its chunk's shape
        np.concatenate([np.broadcast_to(getattr(p, f), p.mean.shape) for p in parts]).reshape(lead)
        for f in parts[0]._fields
    ]
    return type(parts[0])(*fields)


def band(ax, x, agg, label: str, color: str, **kw) -> None:
    """Plot ``agg.mean`` against ``x`` with the 95% bootstrap band."""
    ax.plot(x, agg.mean, color=color, label=label, **kw)
    ax.fill_between(x, agg.ci_low, agg.ci_high, color=color, alpha=0.25, linewidth=0)


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Moving average over the last axis (``window`` episodes, shorter at the start)."""
    if window <= 1:
        return np.asarray(x, np.float64)
    c = np.cumsum(np.asarray(x, np.float64), axis=-1)
    out = c.copy()
    out[..., window:] = c[..., window:] - c[..., :-window]
    n = np.minimum(np.arange(1, x.shape[-1] + 1), window)
    return out / n


def on_grid(x_steps: np.ndarray, y: np.ndarray, grid: np.ndarray, before=np.nan) -> np.ndarray:
    """Right-continuous step functions ``y_i(t) = y[i, k]`` for ``x[i, k] <= t < x[i, k+1]``.

    ``x_steps [N, K]`` increasing per row, ``y [N, K]`` (or ``[K]``, shared); returns
    ``[N, len(grid)]`` with ``before`` where ``t < x[i, 0]``.
    """
    y = np.broadcast_to(y, x_steps.shape)
    out = np.full((len(x_steps), len(grid)), before, np.float64)
    for i in range(len(x_steps)):
        k = np.searchsorted(x_steps[i], grid, side="right") - 1
        ok = k >= 0
        out[i, ok] = y[i, k[ok]]
    return out


def save_outputs(name: str, out: Path | None, fig, summary: dict, tables: dict) -> Path:
    """Write ``<out>/<name>.png``, ``summary.json`` and ``<table>.csv`` (columns -> rows)."""
    out = Path("results") / name if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
    for tname, cols in tables.items():
        keys = list(cols)
        rows = zip(*[np.asarray(cols[k]).ravel() for k in keys], strict=True)
        with open(out / f"{tname}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(keys)
            w.writerows(rows)
    print(f"saved {out}/{name}.png, summary.json, {', '.join(t + '.csv' for t in tables)}")
    return out


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray | np.generic | jax.Array):
        return _jsonable(np.asarray(x).tolist())
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


class Timer:
    """``with Timer("what"):`` prints the wall time of a block."""

    def __init__(self, what: str):
        self.what = what

    def __enter__(self):
        self.t = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t
        print(f"  {self.what}: {self.seconds:.1f} s")


__all__ = [
    "COLORS",
    "Timer",
    "band",
    "history_fn",
    "on_grid",
    "save_outputs",
    "smooth",
    "summarize",
]
