"""Gridworlds from text maps: walls, starts, terminals, slip, wind, teleports and pits.

A layout is a list of equal-length rows (or one string with newlines). Characters:

* ``#`` is a wall (not a state);
* ``S`` (``start=``) marks start cells: ``init`` is uniform over them (if there are none,
  uniform over all non-terminal cells);
* every other character is a free cell; the options below give characters a meaning.

States are the non-wall cells in row-major order (so with no walls, ``s = row * ncols + col``,
as in Gymnasium's toy-text envs). :func:`grid_info` / :class:`GridInfo` map states to
``(row, col)`` for plotting.

Default actions: ``0 up, 1 right, 2 down, 3 left`` (Sutton & Barto's figures, Gymnasium's
CliffWalking). Other orders and king's moves via ``actions=`` (see :data:`DIRECTIONS`).

Dynamics of action ``a`` from a cell (in this order):

1. *Teleport* cells (``teleports={"A": ("a", 10.0)}``): every action moves to the unique
   ``a`` cell with reward ``10`` (Sutton & Barto 2018, Example 3.5, p. 60).
2. *Slip*: the intended direction is taken with probability ``1 - slip``, each of the two
   perpendicular directions with ``slip / 2`` (Russell & Norvig 2020, Sec. 17.1: 0.8/0.1/0.1).
3. *Wind* (``wind=[...]`` upward shift per column, of the column being left; Sutton & Barto
   Example 6.5, p. 130). With ``stochastic_wind`` a non-zero wind is ``w - 1, w, w + 1`` with
   probability 1/3 each (Exercise 6.10). The target is clipped to the grid.
4. Moving off the grid or into a wall leaves the agent in place (a *bump*).
5. *Pits* (``pits={"C": ("S", -100.0)}``): landing on a ``C`` cell sends the agent to the
   unique ``S`` cell, and the transition's reward is exactly ``-100`` (cliff walking,
   Example 6.6, p. 132).

Reward of a normal move: ``step_reward`` (paid on every move from a non-terminal cell)
``+ bump_reward`` (if it bumped; Example 3.5 uses -1 for "off the grid")
``+ rewards[c]`` (for the character ``c`` of the cell landed on, terminal or not).
Teleport and pit rewards replace this sum. Terminal cells (``terminal="GH"``) are absorbing
with zero reward afterwards (:func:`~envs.tabular.make_mdp`).

When two outcomes of ``(s, a)`` reach the same ``s'`` with different rewards, the dense model
stores their probability-weighted mean in ``R[s, a, s']`` (expected rewards are exact; a
sampled reward is then that mean).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from envs.tabular.mdp import TabularMDP, make_mdp
from envs.tabular.sparse import SparseMDP

WALL = "#"

DIRECTIONS: dict[str, tuple[int, int]] = {
    "up": (-1, 0),
    "right": (0, 1),
    "down": (1, 0),
    "left": (0, -1),
    "up_right": (-1, 1),
    "down_right": (1, 1),
    "down_left": (1, -1),
    "up_left": (-1, -1),
    "stay": (0, 0),
}
"""Action names accepted by ``actions=`` and their ``(d_row, d_col)``."""

COMPASS = ("up", "right", "down", "left")
KING = (*COMPASS, "up_right", "down_right", "down_left", "up_left")

Layout = str | Sequence[str]


class GridInfo(NamedTuple):
    """How a gridworld's states sit on the grid (for plotting and tests)."""

    layout: tuple[str, ...]  # the rows of the text map
    cells: np.ndarray  # [S, 2] int (row, col) of each state
    state_index: np.ndarray  # [rows, cols] int state of each cell, -1 for walls
    action_names: tuple[str, ...]  # [A]
    action_deltas: np.ndarray  # [A, 2] int (d_row, d_col) of each action

    @property
    def shape(self) -> tuple[int, int]:
        return self.state_index.shape

    def to_grid(self, values) -> np.ndarray:
        """``[S]`` per-state values -> ``[rows, cols]`` array, NaN at walls."""
        values = np.asarray(values, np.float64)
        if values.shape != (len(self.cells),):
            raise ValueError(f"to_grid needs [S]={len(self.cells)} values, got {values.shape}")
        grid = np.full(self.shape, np.nan)
        grid[self.cells[:, 0], self.cells[:, 1]] = values
        return grid

    def cells_with(self, char: str) -> np.ndarray:
        """States whose layout character is ``char`` (``[n]`` int)."""
        return np.array([s for s, (r, c) in enumerate(self.cells) if self.layout[r][c] == char])


def parse_layout(layout: Layout) -> tuple[str, ...]:
    """Rows of a text map: a multi-line string (dedented, blank lines dropped) or a sequence."""
    if isinstance(layout, str):
        rows = [line.strip() for line in textwrap.dedent(layout).splitlines() if line.strip()]
    else:
        rows = [str(row) for row in layout]
    if not rows or not rows[0]:
        raise ValueError("gridworld: layout is empty")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"gridworld: layout rows must have equal length; row 0 has {width}, "
                f"row {i} ({row!r}) has {len(row)}"
            )
        if any(ch.isspace() for ch in row):
            raise ValueError(f"gridworld: layout row {i} ({row!r}) contains whitespace")
    if all(ch == WALL for row in rows for ch in row):
        raise ValueError("gridworld: layout has no free cell")
    return tuple(rows)


def _action_deltas(actions: Sequence[str]) -> np.ndarray:
    if isinstance(actions, str) or not actions:
        raise ValueError(
            f"gridworld: actions must be a non-empty sequence of names, got {actions!r}"
        )
    unknown = [a for a in actions if a not in DIRECTIONS]
    if unknown:
        raise ValueError(f"gridworld: unknown actions {unknown}; known: {sorted(DIRECTIONS)}")
    return np.array([DIRECTIONS[a] for a in actions], np.int64)


def grid_info(layout: Layout, actions: Sequence[str] = COMPASS) -> GridInfo:
    """The :class:`GridInfo` of a layout (for a named problem, see ``problem_grid_info``)."""
    rows = parse_layout(layout)
    free = np.array([[ch != WALL for ch in row] for row in rows])
    state_index = np.full(free.shape, -1, np.int64)
    state_index[free] = np.arange(free.sum())
    return GridInfo(
        layout=rows,
        cells=np.argwhere(free),
        state_index=state_index,
        action_names=tuple(actions),
        action_deltas=_action_deltas(actions),
    )


def _unique_cell(info: GridInfo, char: str, what: str) -> int:
    found = info.cells_with(char)
    if len(found) != 1:
        raise ValueError(
            f"gridworld: {what} {char!r} must mark exactly one cell, found {len(found)}"
        )
    return int(found[0])


def _check_chars(info: GridInfo, chars, what: str) -> None:
    present = {ch for row in info.layout for ch in row}
    for ch in chars:
        if len(ch) != 1 or ch == WALL:
            raise ValueError(
                f"gridworld: {what} keys must be single non-wall characters, got {ch!r}"
            )
        if ch not in present:
            raise ValueError(f"gridworld: {what} character {ch!r} does not appear in the layout")


def _outcomes(move: np.ndarray, slip: float, wind: int, stochastic_wind: bool):
    """``[(prob, d_row, d_col)]`` of one action before clipping (slip, then wind)."""
    d_row, d_col = (int(x) for x in move)
    dirs = [(1.0 - slip, d_row, d_col)]
    if slip > 0:
        dirs += [(slip / 2, d_col, d_row), (slip / 2, -d_col, -d_row)]  # rotations by +-90 deg
    winds = [(1.0, wind)]
    if stochastic_wind and wind != 0:
        winds = [(1 / 3, wind - 1), (1 / 3, wind), (1 / 3, wind + 1)]
    return [(p * q, dr - w, dc) for p, dr, dc in dirs for q, w in winds if p * q > 0]


def gridworld_with_info(
    layout: Layout,
    *,
    terminal: str = "",
    rewards: Mapping[str, float] | None = None,
    step_reward: float = 0.0,
    bump_reward: float = 0.0,
    slip: float = 0.0,
    teleports: Mapping[str, tuple[str, float]] | None = None,
    pits: Mapping[str, tuple[str, float]] | None = None,
    wind: Sequence[int] | None = None,
    stochastic_wind: bool = False,
    actions: Sequence[str] = COMPASS,
    start: str = "S",
    gamma: float = 1.0,
) -> tuple[TabularMDP, GridInfo]:
    """Build a gridworld MDP and its :class:`GridInfo`; see the module docstring for the rules.

    Args:
      layout: text map (rows of equal length; ``#`` walls).
      terminal: characters of terminal cells.
      rewards: ``{char: r}`` added on entering a cell with that character.
      step_reward: reward of every move from a non-terminal cell.
      bump_reward: added when a move hits the edge or a wall (and stays put).
      slip: probability of moving perpendicular (``slip / 2`` each side), in ``[0, 1]``.
      teleports: ``{char: (dest_char, r)}``: from such a cell every action -> dest, reward r.
      pits: ``{char: (dest_char, r)}``: landing on such a cell -> dest, reward exactly r.
      wind: ``[cols]`` upward shift applied when leaving a cell of that column.
      stochastic_wind: non-zero wind varies by -1/0/+1 with probability 1/3 each.
      actions: action names (keys of :data:`DIRECTIONS`), in action-index order.
      start: character of start cells.
      gamma: discount.
    """
    info = grid_info(layout, actions)
    rows, cols = info.shape
    rewards = dict(rewards or {})
    teleports = dict(teleports or {})
    pits = dict(pits or {})
    _check_chars(info, terminal, "terminal")
    _check_chars(info, rewards, "rewards")
    _check_chars(info, teleports, "teleports")
    _check_chars(info, pits, "pits")
    if not 0.0 <= float(slip) <= 1.0:
        raise ValueError(f"gridworld: slip must be in [0, 1], got {slip!r}")
    if wind is None:
        wind = [0] * cols
    wind = [int(w) for w in wind]
    if len(wind) != cols:
        raise ValueError(f"gridworld: wind needs one value per column ({cols}), got {len(wind)}")
    for table, what in ((teleports, "teleports"), (pits, "pits")):
        for ch, dest in table.items():
            if not (isinstance(dest, tuple | list) and len(dest) == 2):
                raise ValueError(f"gridworld: {what}[{ch!r}] must be (dest_char, reward)")
    tele_dest = {
        ch: (_unique_cell(info, d, "teleport destination"), float(r))
        for ch, (d, r) in teleports.items()
    }
    pit_dest = {
        ch: (_unique_cell(info, d, "pit destination"), float(r)) for ch, (d, r) in pits.items()
    }

    S, A = len(info.cells), len(actions)
    P = np.zeros((S, A, S))
    PR = np.zeros((S, A, S))  # probability-weighted reward, divided by P at the end
    char = [info.layout[r][c] for r, c in info.cells]
    for s, (r, c) in enumerate(info.cells):
        if char[s] in terminal:
            P[s, :, s] = 1.0  # make_mdp makes terminals absorbing anyway
            continue
        if char[s] in tele_dest:
            dest, rew = tele_dest[char[s]]
            P[s, :, dest] = 1.0
            PR[s, :, dest] = rew
            continue
        for a, move in enumerate(info.action_deltas):
            for p, dr, dc in _outcomes(move, float(slip), wind[c], stochastic_wind):
                r2 = min(max(r + dr, 0), rows - 1)
                c2 = min(max(c + dc, 0), cols - 1)
                bumped = (r2, c2) != (r + dr, c + dc) or info.state_index[r2, c2] < 0
                if info.state_index[r2, c2] < 0:
                    r2, c2 = r, c
                s2 = int(info.state_index[r2, c2])
                if char[s2] in pit_dest:
                    s2, rew = pit_dest[char[s2]]
                else:
                    rew = step_reward + bump_reward * bumped + rewards.get(char[s2], 0.0)
                P[s, a, s2] += p
                PR[s, a, s2] += p * rew
    R = np.where(P > 0, PR / np.where(P > 0, P, 1.0), 0.0)
    is_terminal = np.array([ch in terminal for ch in char])
    starts = np.array([ch == start for ch in char], np.float64)
    init = starts / starts.sum() if starts.any() else None
    return make_mdp(P, R, gamma, terminal=is_terminal, init=init), info


def gridworld(layout: Layout, **kwargs) -> TabularMDP:
    """Like :func:`gridworld_with_info`, returning only the :class:`TabularMDP`."""
    return gridworld_with_info(layout, **kwargs)[0]


@partial(jax.jit, static_argnames=("rows", "cols"))
def _open_grid_sparse(rows: int, cols: int, slip, goal_reward, gamma) -> SparseMDP:
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    S = rows * cols
    s = jnp.arange(S, dtype=jnp.int32)
    r, c = s // cols, s % cols
    d = jnp.asarray(_action_deltas(COMPASS), jnp.int32)  # [A, 2]
    # outcomes per action: intended, then the two perpendicular slips (as _outcomes)
    dr = jnp.stack([d[:, 0], d[:, 1], -d[:, 1]], axis=-1)  # [A, 3]
    dc = jnp.stack([d[:, 1], d[:, 0], -d[:, 0]], axis=-1)
    r2 = jnp.clip(r[:, None, None] + dr, 0, rows - 1)
    c2 = jnp.clip(c[:, None, None] + dc, 0, cols - 1)
    slip = jnp.asarray(slip, dtype)
    probs = jnp.broadcast_to(jnp.stack([1 - slip, slip / 2, slip / 2]), (S, 4, 3))
    live = probs > 0
    next_states = jnp.where(live, r2 * cols + c2, s[:, None, None])  # padding points at s
    goal = (rows // 2) * cols + cols // 2
    rewards = jnp.where(live & (next_states == goal), jnp.asarray(goal_reward, dtype), 0.0)
    return SparseMDP(
        next_states=next_states.astype(jnp.int32),
        probs=probs,
        rewards=rewards.astype(dtype),
        gamma=jnp.asarray(gamma, dtype),
        terminal=jnp.zeros((S,), bool),
        init=jnp.full((S,), 1.0 / S, dtype),
    )


def open_grid_sparse(
    rows: int, cols: int | None = None, slip: float = 0.2, goal_reward: float = 1.0, gamma=0.99
) -> SparseMDP:
    """A wall-free ``rows x cols`` slippery grid as a :class:`SparseMDP` (``K = 3``), on device.

    The same MDP as ``gridworld(layout, rewards={"G": goal_reward}, slip=slip, gamma=gamma)``
    for a layout of ``.`` cells with ``G`` at ``(rows // 2, cols // 2)``: compass actions,
    perpendicular slips, bumps stay put, ``goal_reward`` on every entry of the goal (a
    continuing task, no terminal states), ``init`` uniform. Slow-mixing (a random walk needs
    ``~rows^2`` steps to cross it), so ``gamma`` near 1 is hard for value iteration. Built by
    one jitted program without Python loops over states (``rows = cols = 4096`` gives
    ``S = 2^24``); successor slots of zero probability point at ``s``.
    """
    cols = rows if cols is None else cols
    for name, v in (("rows", rows), ("cols", cols)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"open_grid_sparse: {name} must be a positive Python int, got {v!r}")
    if not 0.0 <= float(slip) <= 1.0:
        raise ValueError(f"open_grid_sparse: slip must be in [0, 1], got {slip!r}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"open_grid_sparse: gamma must be in [0, 1], got {gamma!r}")
    if not np.isfinite(float(goal_reward)):
        raise ValueError(f"open_grid_sparse: goal_reward must be finite, got {goal_reward!r}")
    return _open_grid_sparse(rows, cols, slip, goal_reward, gamma)


__all__ = [
    "COMPASS",
    "DIRECTIONS",
    "KING",
    "GridInfo",
    "grid_info",
    "gridworld",
    "gridworld_with_info",
    "open_grid_sparse",
    "parse_layout",
]
