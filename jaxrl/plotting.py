"""Learning curves with 95% bootstrap bands and aggregate bar charts, from run directories.

Both read the tidy metrics table of one or several runs (:mod:`jaxrl.runs`): one curve per
(run, configuration), the mean over seeds of ``metric`` against ``x`` (default
``episode_return`` against ``env_steps``) with its 95% percentile-bootstrap band; bars show
the final score per configuration (mean over the last 10% of updates, per seed), its mean
and IQM over seeds, with 95% bootstrap intervals.

    jaxrl plot runs/ppo-a runs/ppo-b --out plots/
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxrl.runs import INDEX_COLUMNS, RunDir, atomic_write, final_scores, iqm_ci
from jaxrl.stats import aggregate, bootstrap_ci


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing NaN-ignoring moving average along the last axis."""
    if window <= 1:
        return y
    valid = ~np.isnan(y)
    csum = np.cumsum(np.where(valid, y, 0.0), axis=-1)
    ccount = np.cumsum(valid, axis=-1)
    pad = lambda a: np.concatenate([np.zeros_like(a[..., :window]), a], -1)  # noqa: E731
    s = pad(csum)[..., window:] - pad(csum)[..., :-window]
    n = pad(ccount)[..., window:] - pad(ccount)[..., :-window]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def _labels(run: RunDir, columns: dict[str, np.ndarray], several: bool) -> dict[int, str]:
    """``config id -> label`` from the grid columns (and the run name for several runs)."""
    grid = list(run.read_spec().get("grid") or {}) if run.config.is_file() else []
    config = np.asarray(columns["config"])
    out = {}
    for c in np.unique(config):
        first = int(np.argmax(config == c))
        parts = [f"{n}={np.asarray(columns[n])[first]:g}" for n in grid if n in columns]
        name = " ".join(parts)
        if several or not name:
            name = f"{run.path.name} {name}".strip()
        out[int(c)] = name
    return out


def curves(columns: dict[str, np.ndarray], metric: str, x: str) -> dict[int, tuple]:
    """``config id -> (x [U], values [S, U])`` from a tidy table."""
    for name in (*INDEX_COLUMNS, metric, x):
        if name not in columns:
            raise ValueError(f"Metrics have no column {name!r}; columns: {', '.join(columns)}")
    config, seed, update = (np.asarray(columns[k]) for k in INDEX_COLUMNS)
    out = {}
    for c in np.unique(config):
        rows = config == c
        seeds, updates = np.unique(seed[rows]), np.unique(update[rows])
        order = np.lexsort((update[rows], seed[rows]))
        shape = (seeds.size, updates.size)
        y = np.asarray(columns[metric], np.float64)[rows][order].reshape(shape)
        xs = np.asarray(columns[x], np.float64)[rows][order].reshape(shape)
        out[int(c)] = (xs.mean(0), y)
    return out


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    atomic_write(path, buf.getvalue())
    return path


def _bar(scores: np.ndarray, kind: str) -> tuple[float, float, float]:
    """(centre, ci_low, ci_high) of the mean or the IQM of ``scores`` ``[S]``."""
    agg = aggregate(scores[None], axis=1)
    if kind == "mean":
        return agg.mean[0], agg.ci_low[0], agg.ci_high[0]
    return (agg.iqm[0], *iqm_ci(scores))


def plot_runs(
    run_dirs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike | None = None,
    metric: str = "episode_return",
    x: str = "env_steps",
    smooth: int | None = None,
    fraction: float = 0.1,
) -> list[Path]:
    """Draw ``learning_curves.png`` and ``aggregate.png`` for the runs; returns the paths.

    Args:
      out_dir: default ``RUN_DIR/plots`` for one run, ``./plots`` for several.
      smooth: trailing moving-average window over updates, per seed (default: 1/50 of the run).
      fraction: final score = mean over the last ``fraction`` of updates.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [RunDir(p) for p in run_dirs]
    if not runs:
        raise ValueError("plot needs at least one run directory")
    several = len(runs) > 1
    out = Path(out_dir) if out_dir is not None else (Path("plots") if several else runs[0].plots)
    tables = [(run, run.read_metrics()) for run in runs]

    fig, ax = plt.subplots(figsize=(7, 4.5))
    bars = []  # (label, scores [S])
    for run, columns in tables:
        labels = _labels(run, columns, several)
        configs, scores = final_scores(columns, metric, fraction)
        bars += [(labels[int(c)], scores[i]) for i, c in enumerate(configs)]
        for c, (xs, y) in curves(columns, metric, x).items():
            window = smooth if smooth is not None else max(1, y.shape[1] // 50)
            y = _smooth(y, window)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(y, axis=0)
            (line,) = ax.plot(xs, mean, label=f"{labels[c]} (n={y.shape[0]})")
            if y.shape[0] > 1:
                lo, hi = bootstrap_ci(y, axis=0)
                ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    ax.set_title(f"{metric}: mean over seeds, 95% bootstrap band")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths = [_save(fig, out / "learning_curves.png")]
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 0.5 * len(bars) + 1.5), sharey=True)
    pos = np.arange(len(bars))
    for ax, kind in zip(axes, ("mean", "IQM"), strict=True):
        centre, lo, hi = np.asarray([_bar(s, kind) for _, s in bars]).T
        centre, lo, hi = (np.nan_to_num(np.asarray(v), nan=0.0) for v in (centre, lo, hi))
        err = np.stack([np.maximum(centre - lo, 0), np.maximum(hi - centre, 0)])
        ax.barh(pos, centre, xerr=err, capsize=3, color="C0", alpha=0.8)
        ax.set_title(f"final {metric}: {kind} (95% CI)")
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(pos, [label for label, _ in bars], fontsize=8)
    axes[0].invert_yaxis()
    paths.append(_save(fig, out / "aggregate.png"))
    plt.close(fig)
    return paths


__all__ = ["curves", "plot_runs"]
