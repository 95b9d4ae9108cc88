"""Named gridworlds from textbooks and Gymnasium, each a validated :class:`TabularMDP`.

Each problem is defined once, as its *spec* (the keyword arguments of
:func:`~envs.tabular.gridworld.gridworld`); :func:`_gridworld_problem` turns the spec into the
public factory of the same name and signature, and :func:`problem_grid_info` returns the
matching :class:`~envs.tabular.gridworld.GridInfo`.
Actions are ``0 up, 1 right, 2 down, 3 left`` except FrozenLake (Gymnasium's order
``0 left, 1 down, 2 right, 3 up``) and the king's-move windy gridworld.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

from envs.tabular.gridworld import COMPASS, KING, GridInfo, grid_info, gridworld
from envs.tabular.mdp import TabularMDP

RUSSELL_NORVIG_4X3 = ("...+", ".#.-", "S...")
SUTTON_BARTO_4X4 = ("T...", "....", "....", "...T")
SUTTON_BARTO_5X5 = (".A.B.", ".....", "...b.", ".....", ".a...")
LECTURE_4X4 = ("...G", "....", "....", "S...")
CLIFF_WALKING = ("............", "............", "............", "SCCCCCCCCCCG")
WINDY = (
    "..........",
    "..........",
    "..........",
    "S......G..",
    "..........",
    "..........",
    "..........",
)
WINDY_WIND = (0, 0, 0, 1, 1, 1, 2, 2, 1, 0)
FROZEN_LAKE_MAPS = {  # Gymnasium 1.x, gymnasium/envs/toy_text/frozen_lake.py
    "4x4": ("SFFF", "FHFH", "FFFH", "HFFG"),
    "8x8": (
        "SFFFFFFF",
        "FFFFFFFF",
        "FFFHFFFF",
        "FFFFFHFF",
        "FFFHFFFF",
        "FHHFFFHF",
        "FHFFHFHF",
        "FFFHFFFG",
    ),
}
FROZEN_LAKE_ACTIONS = ("left", "down", "right", "up")


def _gridworld_problem(spec: Callable[..., dict]) -> Callable[..., TabularMDP]:
    """The factory ``problem(**kw) = gridworld(**spec(**kw))``, with the spec's name, signature
    and docstring; ``problem.spec`` is the spec (for :func:`problem_grid_info`)."""

    @functools.wraps(spec)
    def problem(*args, **kwargs) -> TabularMDP:
        return gridworld(**spec(*args, **kwargs))

    problem.__annotations__ = {**spec.__annotations__, "return": "TabularMDP"}
    problem.spec = spec
    return problem


@_gridworld_problem
def russell_norvig_4x3(living_reward: float = -0.04, slip: float = 0.2) -> dict:
    """Russell & Norvig's 4x3 world (AIMA 4th ed., 2020, Sec. 17.1, Fig. 17.1; 3rd ed. Fig. 17.1).

    Rows top to bottom, wall at (1, 1), terminals +1 at (0, 3) and -1 at (1, 3), start
    (2, 0). Moves succeed with ``1 - slip`` (0.8) and go sideways with ``slip / 2`` each.
    Every move from a non-terminal cell earns ``living_reward``; entering a terminal
    additionally earns its +1/-1. Gamma 1. With the defaults the optimal values are
    0.812 0.868 0.918 / 0.762 (wall) 0.660 / 0.705 0.655 0.611 0.388 (Fig. 17.3).
    11 states (walls are not states), row-major: top row 0..3, middle 4..6, bottom 7..10.
    """
    return dict(
        layout=RUSSELL_NORVIG_4X3,
        terminal="+-",
        rewards={"+": 1.0, "-": -1.0},
        step_reward=living_reward,
        slip=slip,
        gamma=1.0,
    )


@_gridworld_problem
def sutton_barto_4x4() -> dict:
    """Sutton & Barto (2018) Example 4.1, p. 76: 4x4 grid, terminal corners (states 0 and 15).

    Reward -1 on every transition, deterministic moves, bumping leaves the state unchanged,
    gamma 1, ``init`` uniform over the 14 non-terminal cells. The equiprobable random policy
    has v = 0 -14 -20 -22 / -14 -18 -20 -20 / -20 -20 -18 -14 / -22 -20 -14 0 (Fig. 4.1).
    """
    return dict(layout=SUTTON_BARTO_4X4, terminal="T", step_reward=-1.0, gamma=1.0)


@_gridworld_problem
def sutton_barto_5x5() -> dict:
    """Sutton & Barto (2018) Example 3.5, p. 60 (values: Fig. 3.2 and Example 3.8, Fig. 3.5).

    5x5 grid; from A = (0, 1) every action -> A' = (4, 1) with +10, from B = (0, 3) ->
    B' = (2, 3) with +5; moves off the grid stay put with -1; otherwise 0. Gamma 0.9,
    continuing (no terminal), ``init`` uniform. Random-policy top row 3.3 8.8 4.4 5.3 1.5;
    optimal top row 22.0 24.4 22.0 19.4 17.5.
    """
    return dict(
        layout=SUTTON_BARTO_5X5,
        teleports={"A": ("a", 10.0), "B": ("b", 5.0)},
        bump_reward=-1.0,
        gamma=0.9,
    )


@_gridworld_problem
def lecture_gridworld(
    goal_reward: float = 1.0, step_reward: float = -0.01, slip: float = 0.0, gamma: float = 0.9
) -> dict:
    """The small gridworld used in many RL lectures: our choice is a 4x4 grid, no walls.

    Start at the bottom-left (3, 0); entering the top-right cell (0, 3) earns ``goal_reward``
    (+1, exactly) and ends the episode; every other move earns ``step_reward`` (-0.01).
    Deterministic unless ``slip > 0``; gamma 0.9 (parameter). States ``row * 4 + col``.
    """
    return dict(
        layout=LECTURE_4X4,
        terminal="G",
        rewards={"G": goal_reward - step_reward},
        step_reward=step_reward,
        slip=slip,
        gamma=gamma,
    )


@_gridworld_problem
def cliff_walking(is_slippery: bool = False, gamma: float = 1.0) -> dict:
    """Cliff walking: Sutton & Barto (2018) Example 6.6, p. 132; Gymnasium ``CliffWalking-v1``.

    4x12 grid, states ``row * 12 + col`` (48, as Gymnasium), start 36 = (3, 0), goal 47 =
    (3, 11) terminal (Gymnasium ends the episode there; its ``P`` is not absorbing). -1 per
    step; stepping into the cliff (3, 1..10) gives -100 and returns to the start. Actions 0 up,
    1 right, 2 down, 3 left (Gymnasium's). ``is_slippery``: Gymnasium v1's slippery variant
    (intended and both perpendicular moves 1/3 each). The cliff cells are states (unreachable),
    as in Gymnasium. Gamma 1 (undiscounted, as in the book).
    """
    return dict(
        layout=CLIFF_WALKING,
        terminal="G",
        pits={"C": ("S", -100.0)},
        step_reward=-1.0,
        slip=2 / 3 if is_slippery else 0.0,
        gamma=gamma,
    )


@_gridworld_problem
def windy_gridworld(
    stochastic: bool = False, king_moves: bool = False, stay_action: bool = False
) -> dict:
    """Windy gridworld: Sutton & Barto (2018) Example 6.5, p. 130; Exercises 6.9 and 6.10.

    7x10 grid, start (3, 0), goal (3, 7) terminal, -1 per step, gamma 1. Column winds
    0 0 0 1 1 1 2 2 1 0 push the agent up by the wind of the column it leaves; the result is
    clipped to the grid. The shortest episode takes 15 steps.

    * ``king_moves`` (Ex. 6.9): 8 actions ``up, right, down, left, up_right, down_right,
      down_left, up_left`` (shortest episode: 7 steps); ``stay_action`` appends a 9th, no move.
    * ``stochastic`` (Ex. 6.10): where the wind is non-zero it is ``w - 1, w, w + 1`` with
      probability 1/3 each (columns without wind stay calm, "if there is any").

    States ``row * 10 + col``; start 30, goal 37.
    """
    actions = KING if king_moves else COMPASS
    if stay_action:
        actions = (*actions, "stay")
    return dict(
        layout=WINDY,
        terminal="G",
        step_reward=-1.0,
        wind=WINDY_WIND,
        stochastic_wind=stochastic,
        actions=actions,
        gamma=1.0,
    )


@_gridworld_problem
def frozen_lake(
    map_name: str = "4x4",
    is_slippery: bool = True,
    desc: Sequence[str] | None = None,
    success_rate: float = 1.0 / 3.0,
    reward_schedule: tuple[float, float, float] = (1.0, 0.0, 0.0),
    gamma: float = 0.99,
) -> dict:
    """FrozenLake as Gymnasium's ``FrozenLake-v1`` (gymnasium 1.x ``toy_text/frozen_lake.py``).

    Same maps, arguments (``map_name``, ``is_slippery``, ``desc``, ``success_rate``,
    ``reward_schedule`` = rewards for entering G, H, F/S), action order (0 left, 1 down,
    2 right, 3 up) and states (``row * ncols + col``). Slippery: the intended move with
    ``success_rate`` (1/3), each perpendicular move with ``(1 - success_rate) / 2``. Holes and
    goal are terminal; reaching the goal gives 1. Start: the ``S`` cell. Gymnasium defines no
    discount: ``gamma`` defaults to 0.99.
    """
    if desc is None:
        if map_name not in FROZEN_LAKE_MAPS:
            raise ValueError(
                f"frozen_lake: map_name must be one of {sorted(FROZEN_LAKE_MAPS)}, got {map_name!r}"
            )
        desc = FROZEN_LAKE_MAPS[map_name]
    if len(reward_schedule) != 3:
        raise ValueError(
            f"frozen_lake: reward_schedule is (goal, hole, frozen), got {reward_schedule}"
        )
    if not 0.0 <= float(success_rate) <= 1.0:
        raise ValueError(f"frozen_lake: success_rate must be in [0, 1], got {success_rate}")
    goal, hole, frozen = (float(x) for x in reward_schedule)
    present = {ch for row in desc for ch in row}
    rewards = {
        ch: r for ch, r in (("G", goal), ("H", hole), ("F", frozen), ("S", frozen)) if ch in present
    }
    return dict(
        layout=tuple(desc),
        terminal="".join(ch for ch in "GH" if ch in present),
        rewards=rewards,
        slip=1.0 - float(success_rate) if is_slippery else 0.0,
        actions=FROZEN_LAKE_ACTIONS,
        gamma=gamma,
    )


@_gridworld_problem
def frozen_lake_8x8(**kwargs) -> dict:
    """``FrozenLake8x8-v1``: :func:`frozen_lake` with ``map_name="8x8"``."""
    return frozen_lake.spec(**{"map_name": "8x8", **kwargs})


def problem_grid_info(name: str, **kwargs) -> GridInfo:
    """:class:`GridInfo` of a gridworld (its function's name, or a name ``envs.make`` knows it
    by, such as ``"CliffWalking-v1"``) built with the same ``kwargs``.

    >>> info = problem_grid_info("russell_norvig_4x3")
    >>> info.cells[4]  # state 4 is (row 1, col 0)
    array([1, 0])
    """
    from envs.registry import _REGISTRY  # (the registry's aliases: "FrozenLake-v1", ...)

    target = _REGISTRY.get(name)
    attr = target.partition(":")[2] if isinstance(target, str) else name
    problem = globals().get(attr) if attr in GRID_PROBLEMS else None
    if problem is None:
        raise ValueError(
            f"problem_grid_info: {name!r} is not a gridworld; known: {list(GRID_PROBLEMS)}"
        )
    spec = problem.spec(**kwargs)
    return grid_info(spec["layout"], spec.get("actions", COMPASS))


GRID_PROBLEMS = (
    "russell_norvig_4x3",
    "sutton_barto_4x4",
    "sutton_barto_5x5",
    "lecture_gridworld",
    "cliff_walking",
    "windy_gridworld",
    "frozen_lake",
    "frozen_lake_8x8",
)

__all__ = [
    "GRID_PROBLEMS",
    "cliff_walking",
    "frozen_lake",
    "frozen_lake_8x8",
    "lecture_gridworld",
    "problem_grid_info",
    "russell_norvig_4x3",
    "sutton_barto_4x4",
    "sutton_barto_5x5",
    "windy_gridworld",
]
