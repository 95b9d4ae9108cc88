"""jaxrl.workflow.sweep on the real learners (tiny budgets): every registered learner through
``run_sweep(config_fn(...))`` returns its full result (typed keys included); a structural x
numeric PPO grid equals each point run alone; SegmentedSweep over ``num_minibatches`` groups
in segments equals the fused run.

Tolerances: vmapped deep-RL programs equal the same program run alone only to about 1e-6
(XLA may reduce a vmapped matmul in another order), so those comparisons use ``rtol=1e-5,
atol=1e-6``; the tabular learner is compared bit for bit. A segmented run and the fused run of
the same chunk are the same batched computation and are compared bit for bit.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl.algorithms import algorithm_names, get_algorithm
from jaxrl.workflow.sweep import SegmentedSweep, config_fn, run_sweep, to_host

# Tiny budgets: fields a learner's config lacks are ignored.
TINY = dict(
    num_envs=2,
    unroll_length=4,
    rollout_len=4,
    num_minibatches=2,
    update_epochs=1,
    total_timesteps=32,
    hidden_sizes=(8,),
    batch_size=4,
    buffer_size=32,
    learning_starts=8,
    train_frequency=4,
    target_update_period=4,
    max_episode_steps=10,
    total_episodes=4,
    num_episodes=4,
)
ENV = {"tabular": "chain", "ddpg": "Pendulum-v1", "td3": "Pendulum-v1", "sac": "Pendulum-v1"}
TOL = dict(rtol=1e-5, atol=1e-6)


def _algorithm(name):
    try:
        return get_algorithm(name)
    except ImportError as exc:  # a learner whose module cannot be imported here
        pytest.skip(f"{name}: {exc}")


def _tiny(config_cls, **extra):
    fields = {f.name for f in dataclasses.fields(config_cls)}
    if fields & {"total_episodes", "num_episodes"}:  # sized in episodes (a budget of steps too)
        fields.discard("total_timesteps")
    return config_cls(**{k: v for k, v in {**TINY, **extra}.items() if k in fields})


def _leaf_shapes(tree):
    """Host shapes/dtypes of ``tree``'s leaves (typed keys: their key data)."""
    fix = lambda s: (  # noqa: E731
        jax.eval_shape(jax.random.key_data, s)
        if jax.dtypes.issubdtype(s.dtype, jax.dtypes.prng_key)
        else s
    )
    return [(fix(s).shape, np.dtype(fix(s).dtype)) for s in jax.tree.leaves(tree)]


@pytest.mark.parametrize("name", algorithm_names())
def test_run_sweep_returns_every_learners_full_result(name):
    algo = _algorithm(name)
    env, env_params = envs.make(ENV.get(name, "CartPole-v1"))
    config = _tiny(algo.config_cls)
    make = lambda cfg: algo.make_train(cfg, env, env_params)  # noqa: E731
    field = "learning_rate" if hasattr(config, "learning_rate") else "alpha"
    value = getattr(config, field)
    grid = {field: [value, value / 2]}
    res = run_sweep(config_fn(make, config), grid, num_seeds=2, chunk_size=4)  # no memory probe
    # The divergence flag reduces over Trainer.params (not the whole carry: replay buffers).
    assert callable(make(config).params), f"{name}'s Trainer does not expose params"
    expected = jax.eval_shape(make(config), jax.random.key(0))
    assert jax.tree.structure(res.values) == jax.tree.structure(expected)
    got = [(x.shape, x.dtype) for x in jax.tree.leaves(res.values)]
    assert got == [((2, 2, *s), d) for s, d in _leaf_shapes(expected)]
    assert res.diverged.shape == (2, 2) and not res.diverged.any()
    if name == "tabular":  # bit for bit: seed 1 at the second grid point, alone
        key = jax.random.fold_in(jax.random.key(0), 1)
        point = dataclasses.replace(config, **{field: value / 2})
        alone = jax.tree.map(to_host, jax.jit(make(point))(key))
        for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(res.values), strict=True):
            np.testing.assert_array_equal(b[1, 1], a)


def _ppo():
    from jaxrl.agents import ppo

    env, env_params = envs.make("CartPole-v1")
    base = ppo.PPOConfig(
        num_envs=4,
        unroll_length=4,
        num_minibatches=2,
        update_epochs=1,
        total_timesteps=64,
        hidden_sizes=(8,),
    )
    return ppo, base, (lambda cfg: ppo.make_train(cfg, env, env_params))


def test_structural_and_numeric_grid_equals_each_point_alone():
    ppo, base, make = _ppo()
    grid = {"num_envs": [4, 8], "learning_rate": [1e-3, 3e-4]}
    res = run_sweep(config_fn(make, base), grid, num_seeds=2, base_seed=7, chunk_size=4)
    carry, metrics = res.values
    assert metrics["env_steps"].shape == (2, 2, 2, 4)  # 4 updates with 4 envs, 2 with 8
    assert res.mask[1]["env_steps"][0].all() and not res.mask[1]["env_steps"][1, ..., 2:].any()
    assert not res.diverged.any()
    for i, n in enumerate(grid["num_envs"]):
        # One run alone (no vmap); learning_rate as an argument: one compile per num_envs.
        alone = jax.jit(
            lambda key, lr, n=n: make(dataclasses.replace(base, num_envs=n, learning_rate=lr))(key)
        )
        u = make(dataclasses.replace(base, num_envs=n)).num_updates
        for j, lr in enumerate(grid["learning_rate"]):
            point_carry, _ = res.select(num_envs=n, learning_rate=lr)  # leaves [seed, ...]
            for k in range(2):
                key = jax.random.fold_in(jax.random.key(7), k)
                a_carry, a_metrics = alone(key, jnp.float32(lr))
                for name, v in a_metrics.items():
                    np.testing.assert_allclose(metrics[name][i, j, k, :u], v, **TOL)
                    assert not res.mask[1][name][i, j, k, u:].any()
                a_params = jax.tree.leaves(a_carry.params)
                b_params = jax.tree.leaves(point_carry.params)
                for a, b in zip(a_params, b_params, strict=True):
                    np.testing.assert_allclose(b[k], a, **TOL)


@pytest.mark.default_emitters
def test_segmented_sweep_over_num_minibatches_equals_fused_run():
    _, base, make = _ppo()
    grid = {"num_minibatches": [2, 4], "learning_rate": [1e-3]}
    seg = SegmentedSweep(make, base, grid, num_seeds=3, chunk_size=2)  # a group has 3 runs
    assert seg.plan.num_chunks == 4 and seg.groups == [
        {"num_minibatches": 2},
        {"num_minibatches": 4},
    ]
    for c in range(seg.plan.num_chunks):
        inputs = seg.inputs(c)
        assert seg.chunk_num_updates(c) == 4
        carry = seg.init(inputs)
        carry, m1 = seg.run(carry, inputs, 0, 2)
        carry, m2 = seg.run(carry, inputs, 2, 2)
        f_carry, f_metrics = seg.run_fused(inputs)
        for name, v in f_metrics.items():
            got = jnp.concatenate([m1[name], m2[name]], axis=1)
            np.testing.assert_array_equal(to_host(got), to_host(v))
        for a, b in zip(jax.tree.leaves(carry), jax.tree.leaves(f_carry), strict=True):
            np.testing.assert_array_equal(to_host(a), to_host(b))
        assert not np.asarray(f_metrics["nonfinite"]).any()
