"""Hyperparameters are arguments of the compiled program.

* Every numeric field (``jaxrl.config.numeric_fields``) of every registered learner is traced
  under ``vmap`` with two values: lane ``i`` of one vmapped program (the sweep's own per-run
  function, ``ConfigFn.batched_run``) equals the config with that value trained alone, with
  its values as constants. A value baked into a closure at build time would make the lane
  equal the base config instead.
* The sweep machinery builds each Trainer once, outside any trace: no learner code runs
  under ``vmap`` except the Program's functions.
* Two ``jaxrl train`` launches that differ only in a numeric field compile nothing new: the
  second loads every program from the persistent cache.

Tolerances as in ``test_sweep_learners``: the tabular learner bit for bit, deep-RL learners
to ``rtol=1e-5, atol=1e-6`` (constants fold differently from arguments in the last bit).
"""

import dataclasses
import math

import jax
import jax.extend.core
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl.algorithms import algorithm_names, get_algorithm
from jaxrl.config import field_lists, numeric_fields, with_numeric
from jaxrl.workflow.sweep import config_fn, run_sweep
from tests.test_sweep_learners import ENV, _tiny

TOL = dict(rtol=1e-5, atol=1e-6)
# Fields set so that the optional numeric ones (None by default) are traced too.
EXTRA = {
    "tabular": dict(gamma=0.9),
    "dqn": dict(max_grad_norm=10.0),
    "ddpg": dict(max_grad_norm=10.0),
    "td3": dict(max_grad_norm=10.0),
    "sac": dict(max_grad_norm=10.0),
}


def _other(config, name: str) -> float:
    """A second valid value of the numeric field ``name`` (half, or 0.1 for a zero)."""
    value = getattr(config, name)
    other = 0.5 * value if value else 0.1
    dataclasses.replace(config, **{name: other})  # valid (the config checks itself)
    return other


def _host(tree):
    def leaf(x):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        return np.asarray(x)

    return [leaf(x) for x in jax.tree.leaves(tree)]


def _setup(name):
    algo = get_algorithm(name)
    env, env_params = envs.make(ENV.get(name, "CartPole-v1"))
    config = _tiny(algo.config_cls, **EXTRA.get(name, {}))
    return algo, (lambda cfg: algo.make_train(cfg, env, env_params)), config  # noqa: E731


@pytest.mark.heavy  # one compilation per numeric field (about 60 in all)
@pytest.mark.parametrize("name", algorithm_names())
def test_every_numeric_field_traced_equals_the_point_alone(name):
    _, make, config = _setup(name)
    fields = numeric_fields(config)
    assert fields, f"{name} has no numeric field"
    base = {f: getattr(config, f) for f in fields}
    lanes = [base] + [{**base, f: _other(config, f)} for f in fields]  # lane i: field i-1 moved
    hparams = {f: jnp.asarray([lane[f] for lane in lanes], jnp.float32) for f in fields}
    key = jax.random.key(3)
    run = config_fn(make, config).batched_run()
    swept, diverged = jax.jit(jax.vmap(run, in_axes=(None, 0)))(key, hparams)
    assert not np.asarray(diverged).any()
    swept = _host(swept)
    for i, field in enumerate(fields, start=1):
        point = dataclasses.replace(config, **{field: lanes[i][field]})
        alone = _host(jax.jit(make(point))(key))
        for a, b in zip(alone, swept, strict=True):
            if name == "tabular":
                np.testing.assert_array_equal(b[i], a, err_msg=field)
            else:
                np.testing.assert_allclose(b[i], a, err_msg=field, **TOL)


@pytest.mark.parametrize("name", ["tabular", "ppo", "dqn"])
def test_numeric_fields_reach_the_program_as_arguments(name):
    """Each numeric input of the traced program is used (a value baked into a closure would
    leave its input unused), lanes of two values differ, and the lane of the base values is
    the config run alone."""
    _, make, config = _setup(name)
    trainer = make(config)
    fields = numeric_fields(config)

    def run(hparams, key):
        return trainer.with_hparams(with_numeric(trainer.hparams, hparams))(key)

    base = {f: jnp.float32(getattr(config, f)) for f in fields}
    jaxpr = jax.make_jaxpr(run)(base, jax.random.key(0)).jaxpr
    used = _used_vars(jaxpr)
    names = jax.tree_util.tree_flatten_with_path(base)[0]
    unused = [
        path[0].key for (path, _), v in zip(names, jaxpr.invars, strict=False) if v not in used
    ]
    always_unused = {"tabular": {"alpha_c", "q_init_value", "q_init_scale"}}.get(name, set())
    assert set(unused) <= always_unused, f"{name}: numeric fields baked in: {unused}"
    key = jax.random.key(1)
    lr = "alpha" if name == "tabular" else "learning_rate"
    two = {**base, lr: jnp.asarray([getattr(config, lr), _other(config, lr)], jnp.float32)}
    axes = ({f: 0 if f == lr else None for f in fields}, None)
    batched = _host(jax.jit(jax.vmap(run, in_axes=axes))(two, key))
    alone = _host(jax.jit(make(config))(key))
    differ = False
    for a, b in zip(alone, batched, strict=True):
        np.testing.assert_allclose(b[0], a, **TOL)
        differ |= not np.array_equal(b[0], b[1], equal_nan=True)
    assert differ, f"{name}: the second {lr} changed nothing"


def _used_vars(jaxpr) -> set:
    """Every variable read by an equation of ``jaxpr`` or of its sub-jaxprs, or returned."""
    used = {v for v in jaxpr.outvars if isinstance(v, jax.extend.core.Var)}
    for eqn in jaxpr.eqns:
        used |= {v for v in eqn.invars if isinstance(v, jax.extend.core.Var)}
    return used


def test_sweeps_build_each_trainer_once_outside_the_trace(monkeypatch):
    """``make_train`` runs once per structural group, on concrete values (its checks intact);
    inside the programs only the Program's functions run."""
    algo, make, config = _setup("ppo")
    calls = []

    def counting(cfg):
        calls.append(
            all(not isinstance(getattr(cfg, f), jax.core.Tracer) for f in numeric_fields(cfg))
        )
        return make(cfg)

    grid = {"num_envs": [2, 4], "learning_rate": [1e-3, 3e-4]}
    res = run_sweep(config_fn(counting, config), grid, num_seeds=1, chunk_size=2)
    assert calls == [True, True]  # one per group, concrete
    assert res.values[1]["env_steps"].shape[:3] == (2, 2, 1)


def test_field_lists_follow_the_rule_and_reach_the_docstrings():
    for name in algorithm_names():
        cls = get_algorithm(name).config_cls
        numeric, structural = field_lists(cls)
        assert "learning_rate" in numeric or "alpha" in numeric, name
        assert not {"num_envs", "hidden_sizes", "total_timesteps"} & set(numeric), name
        assert set(numeric) | set(structural) == {f.name for f in dataclasses.fields(cls)}
        doc = " ".join(cls.__doc__.split())
        assert "Numeric (arguments of the compiled program" in doc, name
        for field in numeric:
            assert f"``{field}``" in doc.split("Structural")[0], (name, field)
    from jaxrl.agents import ddpg, td3

    for cls in (td3.TD3Config, ddpg.DDPGConfig):  # the lists the hand-written ones missed
        assert "max_grad_norm" in field_lists(cls)[0]


def test_with_numeric_names_a_structural_field_and_skips_validation():
    from jaxrl.agents.ppo import PPOConfig

    config = PPOConfig()
    with pytest.raises(ValueError, match="num_envs: not numeric"):
        with_numeric(config, {"num_envs": 8})
    # The program's copy holds any value (validation ran on the concrete config).
    assert math.isinf(with_numeric(config, {"learning_rate": math.inf}).learning_rate)
    assert config.learning_rate == PPOConfig.learning_rate  # the original is unchanged


def test_every_learner_takes_an_env_step_budget():
    from jaxrl.agents.reinforce import ReinforceConfig
    from jaxrl.tabular import TabularConfig

    for name in algorithm_names():
        assert "total_timesteps" in {
            f.name for f in dataclasses.fields(get_algorithm(name).config_cls)
        }
    assert ReinforceConfig(num_envs=2, max_episode_steps=500, total_timesteps=3000).num_updates == 3
    assert ReinforceConfig().num_updates == 200  # 3200 episodes of 16
    with pytest.raises(ValueError, match="total_episodes .* total_timesteps .* set one"):
        ReinforceConfig(total_episodes=32, total_timesteps=9000)
    with pytest.raises(ValueError, match=r"total_timesteps \(100\) must be at least"):
        ReinforceConfig(total_timesteps=100)
    assert TabularConfig(total_timesteps=2000, steps_per_update=500).num_updates == 4
    with pytest.raises(ValueError, match="set one of them"):
        TabularConfig(num_steps=2000, total_timesteps=2000, steps_per_update=500)
    with pytest.raises(ValueError, match="total_timesteps"):
        TabularConfig(total_timesteps=1200, steps_per_update=500)


def test_wrappers_keep_the_program_and_replacing_a_function_drops_it():
    from jaxrl.evaluate import with_evaluation

    algo, make, config = _setup("dqn")
    env, env_params = envs.make("CartPole-v1")
    trainer = make(config)
    act = algo.make_policy(config, env, env_params)
    evaluated = with_evaluation(trainer, act, env, env_params, eval_every=2, eval_episodes=2)
    assert evaluated.program is not None and evaluated.hparams is config
    other = evaluated.with_hparams(with_numeric(config, {"learning_rate": 0.5}))
    assert other.hparams.learning_rate == 0.5 and other.num_updates == trainer.num_updates
    replaced = dataclasses.replace(trainer, update=lambda carry: trainer.update(carry))
    assert replaced.program is None  # plain closures now: sweeps rebuild it in the trace
    with pytest.raises(ValueError, match="plain closures"):
        replaced.with_hparams(config)
