"""Every learner config rejects non-finite numbers and budgets too small to ever update."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest

from jaxrl.agents import a2c, ddpg, dqn, ppo, reinforce, sac, td3
from jaxrl.algorithms import algorithm_names, get_algorithm
from jaxrl.config import POLICY_SUM_TOL, check_finite_fields, check_policy_rows
from jaxrl.tabular import TabularConfig

CONFIGS = {name: get_algorithm(name).config_cls for name in algorithm_names()}


def _numeric_fields(cls) -> list[tuple[str, str]]:
    """``(field, 'float' | 'int')`` for every numeric field of ``cls``."""
    out = []
    for f in dataclasses.fields(cls):
        kind = str(f.type)
        if "float" in kind:
            out.append((f.name, "float"))
        elif kind.startswith("int") and "tuple" not in kind:
            out.append((f.name, "int"))
    return out


CASES = [
    (name, field, kind) for name, cls in CONFIGS.items() for field, kind in _numeric_fields(cls)
]


def test_every_config_has_float_fields():
    for name, cls in CONFIGS.items():
        assert any(kind == "float" for _, kind in _numeric_fields(cls)), name


@pytest.mark.parametrize(("name", "field", "kind"), CASES, ids=[f"{n}.{f}" for n, f, _ in CASES])
def test_non_finite_numbers_raise_naming_the_field(name, field, kind):
    cls = CONFIGS[name]
    cls()  # the defaults are valid
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError, match=field):
            cls(**{field: bad})
    if kind == "float":  # a grid axis (validated concretely before a sweep traces it)
        with pytest.raises(ValueError, match=f"{field} must be finite"):
            cls(**{field: np.array([0.5, np.inf], np.float32)})


def test_learning_rate_inf_is_rejected_for_every_deep_learner():
    """The reported defect: ``learning_rate=inf`` trained NaNs with exit code 0."""
    for cls in (ppo.PPOConfig, a2c.A2CConfig, dqn.DQNConfig, sac.SACConfig, td3.TD3Config):
        with pytest.raises(ValueError, match="learning_rate must be finite"):
            cls(learning_rate=float("inf"))
    with pytest.raises(ValueError, match="alpha must be finite"):
        TabularConfig(alpha=float("inf"))
    with pytest.raises(ValueError, match="hidden_sizes"):
        ppo.PPOConfig(hidden_sizes=(64, math.inf))


def test_traced_values_are_not_checked():
    """Checks skip traced values (``jaxrl eval`` builds policies from traced configs); sweeps
    and learners never build a config under a trace (``jaxrl.config.with_numeric``)."""
    out = jax.jit(lambda lr: ppo.PPOConfig(learning_rate=lr).learning_rate)(np.float32(np.inf))
    assert np.isinf(out)


def test_check_finite_fields_accepts_none_strings_and_bools():
    @dataclasses.dataclass(frozen=True)
    class C:
        a: float | None = None
        b: str = "x"
        c: bool = True
        d: tuple[int, ...] = (1, 2)

    check_finite_fields(C())
    with pytest.raises(ValueError, match="a must be finite"):
        check_finite_fields(C(a=float("nan")))


# --------------------------------------------------------------------------- budgets


@pytest.mark.parametrize("cls", [dqn.DQNConfig, ddpg.DDPGConfig, td3.TD3Config, sac.SACConfig])
def test_off_policy_budget_must_exceed_learning_starts(cls):
    both = r"total_timesteps \(\d+\) must exceed learning_starts \(\d+\)"
    with pytest.raises(ValueError, match=both):
        cls(total_timesteps=5_000, learning_starts=5_000)
    with pytest.raises(ValueError, match=both):
        cls(total_timesteps=1_000, learning_starts=5_000)
    # 90 steps in updates of 4 * 10: the run ends after 80 env steps, before 85
    with pytest.raises(ValueError, match=both):
        cls(num_envs=4, train_frequency=10, total_timesteps=90, learning_starts=85)
    config = cls(num_envs=4, train_frequency=10, total_timesteps=120, learning_starts=85)
    assert config.num_updates * config.steps_per_update > config.learning_starts


def test_on_policy_budget_must_fit_one_batch():
    with pytest.raises(ValueError, match=r"total_timesteps \(100\).*num_envs \* unroll_length"):
        ppo.PPOConfig(num_envs=4, unroll_length=128, total_timesteps=100)
    with pytest.raises(ValueError, match=r"total_timesteps \(100\).*num_envs \* unroll_length"):
        a2c.A2CConfig(num_envs=16, unroll_length=8, total_timesteps=100)
    with pytest.raises(ValueError, match=r"total_episodes \(8\).*num_envs \(16\)"):
        reinforce.ReinforceConfig(num_envs=16, total_episodes=8)
    assert ppo.PPOConfig(num_envs=4, unroll_length=128, total_timesteps=512).num_updates == 1


def test_tabular_step_budget_must_fit_one_update():
    with pytest.raises(ValueError, match=r"num_steps \(500\).*steps_per_update \(1000\)"):
        TabularConfig(num_steps=500, steps_per_update=1000)
    assert TabularConfig(num_steps=1000, steps_per_update=1000).num_updates == 1


def test_policy_rows_share_one_check_and_tolerance():
    check_policy_rows("policy", [[0.5, 0.5 + 0.5 * POLICY_SUM_TOL]])
    with pytest.raises(ValueError, match=r"policy: rows must sum to 1 \(tol 1e-05\); row 1"):
        check_policy_rows("policy", [[0.5, 0.5], [0.5, 0.5 + 2 * POLICY_SUM_TOL]])
    with pytest.raises(ValueError, match="finite and non-negative"):
        check_policy_rows("pi", [[1.5, -0.5]])
    # the tabular config uses it for the policy td0 / mc evaluate
    with pytest.raises(ValueError, match=r"rows must sum to 1 \(tol"):
        TabularConfig(algorithm="td0", policy=np.array([[0.5, 0.5 + 2 * POLICY_SUM_TOL]]))
    TabularConfig(algorithm="td0", policy=np.array([[0.5, 0.5 + 0.5 * POLICY_SUM_TOL]]))
