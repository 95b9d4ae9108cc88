"""The tidy metrics table of a run and its summary: final scores, divergence, evaluation.

The table has one row per (configuration, seed, update): ``config`` (index into the grid's
``itertools.product``), one column per grid field, ``seed``, ``update`` (1-based), then the
metrics (``env_steps`` first), with ``diverged`` (cumulative: the run had a non-finite loss or
parameter at or before this update) when the sweep reports it.

:func:`summarize` gives, per configuration, the final score of every seed (mean of
``episode_return`` over the last 10% of the configuration's updates) and its mean, 95%
bootstrap CI and IQM over the seeds that neither diverged nor failed to finish an episode in
that window; diverged runs are counted and listed, never averaged in.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from jaxrl.workflow.stats import aggregate

INDEX_COLUMNS = ("config", "seed", "update")


def plain(value: Any) -> Any:
    """A value as plain YAML/JSON data (tuples and arrays -> lists, NumPy scalars -> Python);
    anything else is a ``ValueError``."""
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (str, int, float, bool, type(None))):
        return value
    raise ValueError(f"Cannot store {value!r} ({type(value).__name__}) in a run config")


def _point_column(points: list[tuple], j: int) -> np.ndarray:
    values = [p[j] for p in points]
    if any(isinstance(v, (tuple, list)) for v in values):  # a tuple field: one label per row
        return np.asarray([format_value(v) for v in values])
    return np.asarray(values)


def tidy_metrics(
    grid: Mapping[str, Sequence[Any]],
    num_seeds: int,
    metrics: Mapping[str, np.ndarray],
    num_updates: int | Sequence[int] | None = None,
    runs: Sequence[int] | np.ndarray | None = None,
    start: int = 0,
) -> dict[str, np.ndarray]:
    """Columns of the tidy table for a block of runs and updates.

    Args:
      grid: ``{field: values}``; configurations are its product in ``itertools.product`` order.
      metrics: ``{name: [R, L]}`` for the runs ``runs`` (flat indices, configuration-major,
        seed-minor; default ``0 .. R - 1``, which must then be every run) and updates
        ``start + 1 .. start + L``.
      num_updates: updates each configuration really has (an int for all, or ``[P]``);
        rows past a configuration's count (NaN padding of a shorter group) are left out.

    Returns ``config``, one column per grid field, ``seed``, ``update``, ``env_steps``, then
    the other metrics, ``diverged`` last (renamed ``metric_<name>`` where a name clashes with an index or grid
    column). Rows are ordered by update, then run (the order a run produces them), so the
    rows of updates ``1 .. a`` followed by those of ``a + 1 .. b`` are the rows of ``1 .. b``.
    """
    points = list(itertools.product(*grid.values()))
    total, length = np.shape(next(iter(metrics.values())))
    if runs is None:
        if total != len(points) * num_seeds:
            raise ValueError(f"{total} runs, expected {len(points)} configs x {num_seeds} seeds")
        runs = np.arange(total)
    runs = np.asarray(runs, np.int64)
    if runs.shape != (total,):
        raise ValueError(f"runs has {runs.size} entries for metrics of {total} runs")
    config_of_run = runs // num_seeds
    counts = np.broadcast_to(
        np.asarray(length + start if num_updates is None else num_updates, np.int64),
        (len(points),),
    )
    update = start + np.arange(1, length + 1)
    keep = update[:, None] <= counts[config_of_run][None, :]  # [L, R]
    grid_of = lambda per_run: np.broadcast_to(per_run[None, :], keep.shape)[keep]  # noqa: E731
    config = grid_of(config_of_run)
    cols: dict[str, np.ndarray] = {"config": config}
    for j, name in enumerate(grid):
        cols[name] = _point_column(points, j)[config]
    cols["seed"] = grid_of(runs % num_seeds)
    cols["update"] = np.broadcast_to(update[:, None], keep.shape)[keep]
    for name in sorted(metrics, key=lambda k: (k != "env_steps", k == "diverged", k)):
        col = name if name not in cols else f"metric_{name}"
        cols[col] = np.asarray(metrics[name]).T[keep]
    return cols


def concat_columns(blocks: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate tidy blocks with the same columns (in their order)."""
    if not blocks:
        return {}
    return {k: np.concatenate([np.asarray(b[k]) for b in blocks]) for k in blocks[0]}


def sort_rows(columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The table's rows sorted by (config, seed, update), whatever the chunking was."""
    order = np.lexsort(tuple(np.asarray(columns[k]) for k in reversed(INDEX_COLUMNS)))
    return {k: np.asarray(v)[order] for k, v in columns.items()}


def cumulative_diverged(nonfinite: np.ndarray, before: np.ndarray | None = None) -> np.ndarray:
    """``diverged[r, u]``: run ``r`` had a non-finite value at update ``u`` or earlier
    (``before [R]``: already diverged before this block). ``nonfinite``: ``[R, L]`` bool."""
    out = np.logical_or.accumulate(np.asarray(nonfinite, bool), axis=1)
    if before is not None:
        out = out | np.asarray(before, bool)[:, None]
    return out


# -- summary -----------------------------------------------------------------------------


def iqm_ci(x: np.ndarray, num_resamples: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the interquartile mean of ``x`` ``[seeds]``."""
    from jaxrl.workflow.stats import iqm

    x = np.asarray(x, np.float64)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, x.size, size=(num_resamples, x.size))
    lo, hi = np.percentile(iqm(x[idx], axis=1), [2.5, 97.5])
    return float(lo), float(hi)


def _per_run(columns: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    config, seed = np.asarray(columns["config"]), np.asarray(columns["seed"])
    configs, seeds = np.unique(config), np.unique(seed)
    return config, configs, seeds


def final_scores(
    columns: Mapping[str, np.ndarray], metric: str = "episode_return", fraction: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Per (config, seed): the NaN-ignoring mean of ``metric`` over the last ``fraction`` of
    that configuration's updates. Returns ``(config_ids [C], scores [C, S])``."""
    config, configs, seeds = _per_run(columns)
    seed, update = np.asarray(columns["seed"]), np.asarray(columns["update"])
    value = np.asarray(columns[metric], np.float64)
    scores = np.full((configs.size, seeds.size), np.nan)
    for i, c in enumerate(configs):
        rows = config == c
        total = int(update[rows].max())
        last = rows & (update > total - max(1, round(total * fraction)))
        for j, s in enumerate(seeds):
            v = value[last & (seed == s)]
            if np.any(~np.isnan(v)):
                scores[i, j] = np.nanmean(v)
    return configs, scores


def last_values(columns: Mapping[str, np.ndarray], metric: str) -> np.ndarray:
    """Per (config, seed): the last non-NaN value of ``metric`` (e.g. the final evaluation)
    ``[C, S]``, NaN where there is none."""
    config, configs, seeds = _per_run(columns)
    seed, update = np.asarray(columns["seed"]), np.asarray(columns["update"])
    value = np.asarray(columns[metric], np.float64)
    out = np.full((configs.size, seeds.size), np.nan)
    for i, c in enumerate(configs):
        for j, s in enumerate(seeds):
            rows = (config == c) & (seed == s) & ~np.isnan(value)
            if rows.any():
                out[i, j] = value[rows][np.argmax(update[rows])]
    return out


def diverged_runs(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """``[C, S]`` bool: the run diverged (no ``diverged`` column: none did)."""
    config, configs, seeds = _per_run(columns)
    out = np.zeros((configs.size, seeds.size), bool)
    if "diverged" not in columns:
        return out
    seed, flag = np.asarray(columns["seed"]), np.asarray(columns["diverged"]).astype(bool)
    for i, c in enumerate(configs):
        for j, s in enumerate(seeds):
            out[i, j] = bool(flag[(config == c) & (seed == s)].any())
    return out


def _stats(scores: np.ndarray) -> dict[str, float]:
    agg = aggregate(scores[None], axis=1)
    lo, hi = iqm_ci(scores)
    return {
        "mean": float(agg.mean[0]),
        "stderr": float(agg.stderr[0]),
        "ci_low": float(agg.ci_low[0]),
        "ci_high": float(agg.ci_high[0]),
        "iqm": float(agg.iqm[0]),
        "iqm_ci_low": lo,
        "iqm_ci_high": hi,
    }


def summarize(
    columns: Mapping[str, np.ndarray],
    grid_names: tuple[str, ...],
    metric: str = "episode_return",
    fraction: float = 0.1,
) -> list[dict[str, Any]]:
    """Per configuration: ``num_seeds`` (all seeds), ``finished`` (seeds, not diverged, that
    finished an episode in the final window), ``diverged`` (count) and ``diverged_seeds``, the
    final ``metric``'s mean, stderr, 95% bootstrap CI, IQM with its CI over the finished seeds,
    and, with an ``eval_return`` column, the same statistics of the last evaluation under
    ``"eval"``."""
    if metric not in columns:
        return []
    configs, scores = final_scores(columns, metric, fraction)
    _, _, seeds = _per_run(columns)
    diverged = diverged_runs(columns)
    scores = np.where(diverged, np.nan, scores)
    evals = None
    if "eval_return" in columns:
        evals = np.where(diverged, np.nan, last_values(columns, "eval_return"))
    config = np.asarray(columns["config"])
    rows = []
    for i, c in enumerate(configs):
        first = int(np.argmax(config == c))
        row = {
            "config": int(c),
            **{n: plain(np.asarray(columns[n])[first]) for n in grid_names},
            "num_seeds": int(seeds.size),
            "finished": int(np.sum(~np.isnan(scores[i]))),
            "diverged": int(diverged[i].sum()),
            "diverged_seeds": [int(s) for s in seeds[diverged[i]]],
            **_stats(scores[i]),
        }
        if evals is not None:
            row["eval"] = {"evaluated": int(np.sum(~np.isnan(evals[i]))), **_stats(evals[i])}
        rows.append(row)
    return rows


def format_value(v: Any) -> str:
    """A grid value as written on the command line (tuples as ``64x64``)."""
    if isinstance(v, (tuple, list)):
        return "x".join(format_value(x) for x in v)
    if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
        return f"{v:g}"
    return str(v)


def no_usable_runs(num_seeds: int, usable: int, diverged: int) -> str | None:
    """Why a configuration has no statistic (``None``: it has ``usable`` seeds): ``"no usable
    runs (2 diverged)"``, ``"no usable runs (1 diverged, 1 without a finished episode)"`` or
    ``"no finished episodes"``."""
    if usable > 0:
        return None
    if not diverged:
        return "no finished episodes"
    rest = num_seeds - diverged
    return f"no usable runs ({diverged} diverged" + (
        f", {rest} without a finished episode)" if rest else ")"
    )


def _ci(r: Mapping[str, float], why: str | None) -> tuple[str, str]:
    if why is not None:
        return why, "-"
    return (
        f"{r['mean']:.4g} [{r['ci_low']:.4g}, {r['ci_high']:.4g}]",
        f"{r['iqm']:.4g} [{r['iqm_ci_low']:.4g}, {r['iqm_ci_high']:.4g}]",
    )


def format_summary(rows: list[dict[str, Any]], grid_names: tuple[str, ...], metric: str) -> str:
    """A Markdown table of :func:`summarize` rows, with a line on diverged runs; a
    configuration without usable seeds says why in its cells (:func:`no_usable_runs`)."""
    if not rows:
        return f"no runs to summarize (no {metric} values)"
    with_eval = any("eval" in r for r in rows)
    head = ["config", *grid_names, "seeds", "finished", "diverged"]
    head += [f"final {metric} mean [95% CI]", "IQM [95% CI]"]
    if with_eval:
        head += ["eval_return mean [95% CI]", "eval IQM [95% CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        n, bad = r["num_seeds"], r["diverged"]
        cells = [str(r["config"]), *(format_value(r[name]) for name in grid_names)]
        cells += [str(n), str(r["finished"]), str(bad)]
        cells += _ci(r, no_usable_runs(n, r["finished"], bad))
        if with_eval:
            ev = r.get("eval")
            why = no_usable_runs(n, ev["evaluated"], bad) if ev else None
            cells += list(_ci(ev, why)) if ev else ["-", "-"]
        lines.append("| " + " | ".join(cells) + " |")
    total = sum(r["num_seeds"] for r in rows)
    bad = sum(r["diverged"] for r in rows)
    if bad:
        lines.append(f"{bad} of {total} runs diverged (non-finite loss or parameters): excluded.")
    return "\n".join(lines)


def count_diverged(rows: list[dict[str, Any]]) -> int:
    return sum(int(r.get("diverged", 0)) for r in rows)


__all__ = [
    "INDEX_COLUMNS",
    "concat_columns",
    "count_diverged",
    "cumulative_diverged",
    "diverged_runs",
    "final_scores",
    "format_summary",
    "format_value",
    "iqm_ci",
    "last_values",
    "no_usable_runs",
    "plain",
    "sort_rows",
    "summarize",
    "tidy_metrics",
]
