"""Plots and text tables for gridworld values and policies (shared by the tabular experiments).

* :func:`plot_grid_values` -- a value heatmap with policy arrows on one matplotlib axis;
* :func:`save_grid_figure` -- one or more such panels side by side, saved as a PNG;
* :func:`grid_table` -- values (or arrows) as a text table for the terminal.

Grids come from :class:`envs.tabular.GridInfo` (``problem_grid_info(name)``): ``cells[s]`` is
the ``(row, col)`` of state ``s`` and ``action_deltas[a]`` the ``(d_row, d_col)`` of action
``a``. Arrows are drawn for every action within ``tie_tol`` of the best ``q`` (so ties show as
several arrows, as in Sutton & Barto's figures), or for a given deterministic ``policy``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ARROWS = {
    (-1, 0): "^",
    (0, 1): ">",
    (1, 0): "v",
    (0, -1): "<",
    (0, 0): "o",
    (-1, 1): "/",
    (1, 1): "\\",
    (1, -1): "/",
    (-1, -1): "\\",
}


def best_actions(q: np.ndarray, tie_tol: float = 1e-4) -> list[list[int]]:
    """Per state, the actions whose ``q`` is within ``tie_tol * max(1, |best|)`` of the best."""
    q = np.asarray(q, np.float64)
    best = q.max(-1, keepdims=True)
    near = q >= best - tie_tol * np.maximum(1.0, np.abs(best))
    return [list(np.flatnonzero(row)) for row in near]


def _actions_per_state(info, policy=None, q=None, tie_tol=1e-4) -> list[list[int]]:
    if q is not None:
        return best_actions(q, tie_tol)
    if policy is not None:
        return [[int(a)] for a in np.asarray(policy)]
    return [[] for _ in range(len(info.cells))]


def plot_grid_values(
    ax,
    info,
    values,
    *,
    policy=None,
    q=None,
    terminal=None,
    title: str = "",
    fmt: str = "{:.2f}",
    tie_tol: float = 1e-4,
    cmap: str = "viridis",
) -> None:
    """Draw ``values [S]`` as a heatmap on ``ax``, with arrows for ``policy [S]`` or ``q [S, A]``.

    Walls are grey; terminal states (``terminal [S]`` bool) get no arrow and a bold label.
    """
    values = np.asarray(values, np.float64)
    grid = info.to_grid(values)
    masked = np.ma.masked_invalid(grid)
    colormap = plt.get_cmap(cmap).copy()
    colormap.set_bad("0.6")
    im = ax.imshow(masked, cmap=colormap)
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    terminal = np.zeros(len(values), bool) if terminal is None else np.asarray(terminal, bool)
    actions = _actions_per_state(info, policy, q, tie_tol)
    lo, hi = np.nanmin(grid), np.nanmax(grid)
    for s, (r, c) in enumerate(info.cells):
        frac = 0.5 if hi == lo else (values[s] - lo) / (hi - lo)
        color = "black" if frac > 0.6 else "white"
        label = fmt.format(values[s])
        ax.text(
            c,
            r + 0.28,
            label,
            ha="center",
            va="center",
            fontsize=7,
            color=color,
            fontweight="bold" if terminal[s] else "normal",
        )
        if terminal[s]:
            continue
        for a in actions[s]:
            dr, dc = (int(x) for x in info.action_deltas[a])
            if dr == 0 and dc == 0:
                ax.plot(c, r - 0.08, "o", ms=3, color=color)
                continue
            norm = max(1.0, float(np.hypot(dr, dc)))
            ax.arrow(
                c - 0.15 * dc / norm,
                r - 0.08 - 0.15 * dr / norm,
                0.3 * dc / norm,
                0.3 * dr / norm,
                head_width=0.12,
                head_length=0.1,
                length_includes_head=True,
                color=color,
                lw=0.8,
            )
    ax.set_xticks(range(info.shape[1]))
    ax.set_yticks(range(info.shape[0]))
    ax.set_title(title, fontsize=9)


def save_grid_figure(path: str | Path, info, panels: Sequence[dict], suptitle: str = "") -> Path:
    """Save panels side by side; each panel is the keyword arguments of :func:`plot_grid_values`
    (``values`` required, plus ``policy``/``q``/``terminal``/``title``/``fmt``)."""
    rows, cols = info.shape
    width = max(3.0, 0.55 * cols + 1.4)
    height = max(2.6, 0.55 * rows + 1.0)
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), height), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        plot_grid_values(ax, info, **panel)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def grid_table(
    info, values=None, *, policy=None, q=None, terminal=None, fmt="{:7.3f}", tie_tol: float = 1e-4
) -> str:
    """Values (``values [S]``) or arrows (``policy``/``q``) laid out on the grid as text."""
    rows, cols = info.shape
    terminal = np.zeros(len(info.cells), bool) if terminal is None else np.asarray(terminal, bool)
    if values is not None:
        cells = [fmt.format(v) for v in np.asarray(values, np.float64)]
        width = max(len(x) for x in cells)
        wall = "#".center(width)
    else:
        actions = _actions_per_state(info, policy, q, tie_tol)
        cells = [
            "T"
            if terminal[s]
            else "".join(ARROWS.get(tuple(info.action_deltas[a]), "?") for a in acts)
            for s, acts in enumerate(actions)
        ]
        width = max(2, max(len(x) for x in cells))
        wall = "#"
    lines = []
    for r in range(rows):
        row = []
        for c in range(cols):
            s = info.state_index[r, c]
            row.append((wall if s < 0 else cells[s]).rjust(width))
        lines.append(" ".join(row))
    return "\n".join(lines)


__all__ = ["best_actions", "grid_table", "plot_grid_values", "save_grid_figure"]
