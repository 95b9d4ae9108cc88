"""Learning curves with 95% bootstrap bands and aggregate bar charts, from run directories.

Both read the tidy metrics table of one or several runs (:mod:`jaxrl.workflow.runs`): one curve per
(run, configuration), the mean over seeds of ``metric`` against ``x`` (default
``episode_return`` against ``env_steps``) with its 95% percentile-bootstrap band; bars show
the final score per configuration (mean over the last 10% of updates, per seed), its mean
and IQM over seeds, with 95% bootstrap intervals. Runs that diverged (the ``diverged`` column)
are left out of both, and the legend says how many per configuration; a configuration
with no usable run (every seed diverged, or no episode finished) gets a legend entry and a
text in place of its bar that say so, and empty axes say why they are empty.

    jaxrl plot runs/ppo-a runs/ppo-b --out plots/
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxrl.workflow.atomic_io import atomic_write
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.stats import aggregate, bootstrap_ci
from jaxrl.workflow.summary import INDEX_COLUMNS, final_scores, format_value, iqm_ci, no_usable_runs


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
        parts = [
            f"{n}={format_value(_item(np.asarray(columns[n])[first]))}"
            for n in grid
            if n in columns
        ]
        name = " ".join(parts)
        if several or not name:
            name = f"{run.path.name} {name}".strip()
        out[int(c)] = name
    return out


def _item(x):
    return x.item() if isinstance(x, np.generic) else x


def check_column(columns: dict[str, np.ndarray], name: str, flag: str, source: str) -> None:
    """``ValueError`` with a did-you-mean when the table has no column ``name``."""
    if name in columns:
        return
    import difflib

    near = difflib.get_close_matches(name, list(columns), n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    raise ValueError(
        f"{flag} {name!r}: {source} has no such column{hint}; columns: {', '.join(columns)}"
    )


def without_diverged(columns: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict]:
    """The rows of runs that never diverged, and ``{config: number of diverged seeds}``."""
    if "diverged" not in columns:
        return columns, {}
    config, seed = np.asarray(columns["config"]), np.asarray(columns["seed"])
    flag = np.asarray(columns["diverged"]).astype(bool)
    run = config.astype(np.int64) * (int(seed.max()) + 1) + seed
    bad = np.unique(run[flag])
    keep = ~np.isin(run, bad)
    counts = {}
    for r in bad:
        c = int(config[np.argmax(run == r)])
        counts[c] = counts.get(c, 0) + 1
    return {k: np.asarray(v)[keep] for k, v in columns.items()}, counts


def curves(columns: dict[str, np.ndarray], metric: str, x: str) -> dict[int, tuple]:
    """``config id -> (x [U], values [S, U])`` from a tidy table."""
    for name in (*INDEX_COLUMNS, metric, x):
        if name not in columns:
            raise ValueError(f"Metrics have no column {name!r}; columns: {', '.join(columns)}")
    config, seed, update = (np.asarray(columns[k]) for k in INDEX_COLUMNS)
    out = {}
    for c in np.unique(config):
        rows = config == c
        seeds, s_idx = np.unique(seed[rows], return_inverse=True)
        updates, u_idx = np.unique(update[rows], return_inverse=True)
        # (NaN where a seed has not reached an update yet: a running run)
        y = np.full((seeds.size, updates.size), np.nan)
        xs = np.full((seeds.size, updates.size), np.nan)
        y[s_idx, u_idx] = np.asarray(columns[metric], np.float64)[rows]
        xs[s_idx, u_idx] = np.asarray(columns[x], np.float64)[rows]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out[int(c)] = (np.nanmean(xs, 0), y)
    return out


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    atomic_write(path, buf.getvalue())
    return path


def _say(ax, text: str) -> None:
    """``text`` in the middle of empty axes."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.3")


def _nothing(bars: list, metric: str) -> str:
    """What empty axes say: the reasons of the configurations, or that there are none."""
    reasons = sorted({why for _, _, why in bars if why is not None})
    return "; ".join(reasons) if reasons else f"no runs with {metric} values"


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
    tables, total_diverged = [], 0
    for run in runs:
        columns = run.read_metrics()
        check_column(columns, metric, "--metric", str(run.path))
        check_column(columns, x, "--x", str(run.path))
        labels = _labels(run, columns, several)
        columns, diverged = without_diverged(columns)
        for c, k in diverged.items():
            if c in np.asarray(columns["config"]):  # (else the label says no usable runs)
                labels[c] = f"{labels[c]}, {k} diverged excluded"
        tables.append((run, columns, labels, diverged))
        total_diverged += sum(diverged.values())

    fig, ax = plt.subplots(figsize=(7, 4.5))
    bars = []  # (label, scores [S], why there is no score or None)
    drawn = 0  # curves with at least one value
    for _, columns, labels, diverged in tables:
        scored = {}
        if len(columns["config"]):
            configs, scores = final_scores(columns, metric, fraction)
            scored = {int(c): scores[i] for i, c in enumerate(configs)}
            for c, (xs, y) in curves(columns, metric, x).items():
                window = smooth if smooth is not None else max(1, y.shape[1] // 50)
                y = _smooth(y, window)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean = np.nanmean(y, axis=0)
                if np.isnan(mean).all():  # (a legend entry without a line)
                    ax.plot([], [], " ", label=f"{labels[c]}: no finished episodes")
                    continue
                drawn += 1
                (line,) = ax.plot(xs, mean, label=f"{labels[c]} (n={y.shape[0]})")
                if y.shape[0] > 1:
                    lo, hi = bootstrap_ci(y, axis=0)
                    ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        for c in sorted(labels):
            scores, bad = scored.get(c, np.zeros(0)), diverged.get(c, 0)
            why = no_usable_runs(scores.size + bad, int(np.sum(~np.isnan(scores))), bad)
            if c not in scored:  # every seed diverged
                ax.plot([], [], " ", label=f"{labels[c]}: {why}")
            bars.append((labels[c], scores, why))
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    note = f" ({total_diverged} diverged runs left out)" if total_diverged else ""
    ax.set_title(f"{metric}: mean over seeds, 95% bootstrap band{note}")
    ax.grid(alpha=0.3)
    if not drawn:
        _say(ax, _nothing(bars, metric))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    paths = [_save(fig, out / "learning_curves.png")]
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 0.5 * len(bars) + 1.5), sharey=True)
    pos = np.arange(len(bars))
    for ax, kind in zip(axes, ("mean", "IQM"), strict=True):
        ax.set_title(f"final {metric}: {kind} (95% CI)")
        ax.grid(alpha=0.3, axis="x")
        ok = [i for i, (_, _, why) in enumerate(bars) if why is None]
        if ok:
            centre, lo, hi = np.asarray([_bar(bars[i][1], kind) for i in ok]).T
            err = np.stack([np.maximum(centre - lo, 0), np.maximum(hi - centre, 0)])
            ax.barh(pos[ok], centre, xerr=np.nan_to_num(err), capsize=3, color="C0", alpha=0.8)
        for i, (_, _, why) in enumerate(bars):
            if why is not None:  # (a text where the bar would be)
                ax.text(
                    0.02,
                    i,
                    why,
                    transform=ax.get_yaxis_transform(),
                    va="center",
                    fontsize=8,
                    color="0.3",
                )
        if not bars:
            _say(ax, _nothing(bars, metric))
    if bars:
        axes[0].set_yticks(pos, [label for label, _, _ in bars], fontsize=8)
        axes[0].set_ylim(len(bars) - 0.5, -0.5)  # (the first configuration on top)
    paths.append(_save(fig, out / "aggregate.png"))
    plt.close(fig)
    return paths


__all__ = ["curves", "plot_runs"]
