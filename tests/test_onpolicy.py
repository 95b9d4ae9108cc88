"""On-policy agents (REINFORCE, A2C, PPO): learning, truncation, invariances, pmean, configs."""

from __future__ import annotations

import dataclasses

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.core import Environment
from envs.spaces import Box, Discrete
from jaxrl.agents import a2c, ppo, reinforce
from jaxrl.agents import on_policy as ro
from jaxrl.running_stats import init_stats, update_stats

CARTPOLE, CARTPOLE_PARAMS = envs.make("CartPole-v1")
PENDULUM, PENDULUM_PARAMS = envs.make("Pendulum-v1")


def tail_mean(episode_return: np.ndarray, frac: float = 0.1) -> float:
    """Mean over seeds of the mean episode return in the last ``frac`` of the updates."""
    er = np.asarray(episode_return)
    k = max(1, int(er.shape[-1] * frac))
    return float(np.mean(np.nanmean(er[..., -k:], axis=-1)))


def as_numpy(x) -> np.ndarray:
    if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    return np.asarray(x)


def assert_trees_equal(a, b, exact: bool = True):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        if exact:
            np.testing.assert_array_equal(as_numpy(x), as_numpy(y))
        else:
            np.testing.assert_allclose(as_numpy(x), as_numpy(y), rtol=1e-5, atol=1e-6)


def float_leaves(tree):
    return [x for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]


# --------------------------------------------------------------------------- learning


@pytest.mark.slow
def test_ppo_learns_cartpole():
    # 30k steps (58 updates): tail means 250 and 274 at seed pairs key(0) and key(10).
    config = ppo.PPOConfig(total_timesteps=30_000)
    trainer = ppo.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
    _, metrics = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(0), 2))
    assert metrics["env_steps"].shape == (2, config.num_updates)
    np.testing.assert_array_equal(
        metrics["env_steps"][0], config.batch_size * np.arange(1, config.num_updates + 1)
    )
    assert tail_mean(metrics["episode_return"]) >= 195


@pytest.mark.slow
def test_a2c_learns_cartpole():
    # 50k steps: tail means 227 and 300 at seed pairs key(1) and key(11)
    config = a2c.A2CConfig(total_timesteps=50_000)
    trainer = a2c.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
    _, metrics = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(1), 2))
    assert tail_mean(metrics["episode_return"]) >= 150


@pytest.mark.slow
def test_reinforce_with_baseline_improves_cartpole():
    # episodes are cut (bootstrapped) at 200 steps: enough to see learning, 2.5x cheaper;
    # 240 episodes: tail means 95 and 117, 4.7x and 4.5x the first (seed pairs key(2), key(12))
    config = reinforce.ReinforceConfig(num_envs=8, max_episode_steps=200, total_episodes=240)
    trainer = reinforce.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
    carry, metrics = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(2), 2))
    first = float(np.nanmean(metrics["episode_return"][:, :3]))
    assert first < 40  # a random policy lasts about 22 steps
    assert tail_mean(metrics["episode_return"]) >= 3 * first
    # env_steps counts the steps of the learned-from episodes
    lengths = np.asarray(metrics["episode_length"]) * config.num_envs
    np.testing.assert_allclose(metrics["env_steps"], np.cumsum(lengths, axis=1), rtol=1e-5)


# --------------------------------------------------------------------------- truncation


@flax.struct.dataclass
class ConstState:
    time: jax.Array


@flax.struct.dataclass
class ConstParams:
    max_steps: int = 10


class ConstantReward(Environment):
    """Reward 1 per step, a constant observation; episodes end only by a time limit."""

    @property
    def default_params(self) -> ConstParams:
        return ConstParams()

    def reset(self, key, params=None):
        return jnp.ones(1, jnp.float32), ConstState(jnp.zeros((), jnp.int32))

    def step(self, key, state, action, params=None):
        p = self._params(params)
        time = state.time + 1
        return (
            jnp.ones(1, jnp.float32),
            ConstState(time),
            jnp.ones((), jnp.float32),
            jnp.zeros((), bool),
            time >= p.max_steps,
            {},
        )

    def observation_space(self, params=None):
        return Box(0.0, 1.0, (1,))

    def action_space(self, params=None):
        return Discrete(2)


def test_truncation_bootstraps_value():
    # The time is not observed, so V(s) is one number: 1 / (1 - gamma) = 5 if time-limit
    # ends are bootstrapped, about 3.2 (the average remaining return) if treated as terminal.
    env = ConstantReward()
    config = a2c.A2CConfig(
        num_envs=4,
        unroll_length=16,
        total_timesteps=4 * 16 * 200,
        learning_rate=1e-2,
        gamma=0.8,
        gae_lambda=0.9,
        ent_coef=0.0,
        hidden_sizes=(8,),
    )
    train = a2c.make_train(config, env)
    network = ro.build_actor_critic(config, env.observation_space(), env.action_space())

    @jax.jit  # training and the value of the trained critic in one program
    def trained_value(key):
        params = train(key)[0].params
        return network.apply(params, jnp.ones(1), method=lambda m, o: m.value(o))

    np.testing.assert_allclose(trained_value(jax.random.key(0)), 5.0, atol=0.3)


# Two one-epoch updates of 2 envs x 8 steps in 2 minibatches.
MINIMAL_PPO = ppo.PPOConfig(
    num_envs=2,
    unroll_length=8,
    num_minibatches=2,
    update_epochs=1,
    total_timesteps=32,
    hidden_sizes=(8,),
)


def test_ppo_runs_on_discrete_observations():
    """FrozenLake's Discrete states reach the networks one-hot encoded."""
    env, params = envs.make("FrozenLake-v1", is_slippery=False)
    train = ppo.make_train(MINIMAL_PPO, env, params)
    act = ppo.make_policy(MINIMAL_PPO, env, params)

    @jax.jit  # training and acting in one program
    def train_and_act(key):
        carry, metrics = train(key)
        return carry, metrics, act(carry, jnp.array([0, 5, 15]))

    carry, metrics, action = train_and_act(jax.random.key(0))
    assert carry.obs.shape == (2, 16)
    assert np.isfinite(np.asarray(metrics["value_loss"])).all()
    assert action.shape == (3,) and bool(jnp.all((action >= 0) & (action < 4)))


# --------------------------------------------------------------------------- invariances

TINY_PPO = ppo.PPOConfig(
    num_envs=2,
    unroll_length=8,
    num_minibatches=2,
    update_epochs=2,
    total_timesteps=48,
    hidden_sizes=(8,),  # one layer: a smaller program to compile than the default two
)


def tiny_ppo_run(key, lr, gamma):
    config = dataclasses.replace(TINY_PPO, learning_rate=lr, gamma=gamma)
    return ppo.make_train(config, CARTPOLE, CARTPOLE_PARAMS)


@pytest.fixture(scope="module")
def tiny_single():
    return jax.jit(lambda key, lr, gamma: tiny_ppo_run(key, lr, gamma)(key))


def test_vmapped_seeds_and_hyperparameters_equal_single_runs(tiny_single):
    keys = jax.random.split(jax.random.key(3), 2)
    lrs, gammas = jnp.array([1e-3, 3e-4]), jnp.array([0.99, 0.9])
    batch = jax.jit(jax.vmap(lambda k, lr, g: tiny_ppo_run(k, lr, g)(k)))(keys, lrs, gammas)
    for i in range(2):
        single = tiny_single(keys[i], lrs[i], gammas[i])
        assert_trees_equal(
            float_leaves(jax.tree.map(lambda x, i=i: x[i], batch)),
            float_leaves(single),
            exact=False,
        )
    # different hyperparameters really train differently
    assert not np.allclose(batch[1]["value_loss"][0], batch[1]["value_loss"][1])


@pytest.mark.default_emitters
def test_segmented_run_equals_fused(tiny_single):
    key, lr, gamma = jax.random.key(4), jnp.float32(1e-3), jnp.float32(0.99)
    fused = tiny_single(key, lr, gamma)
    init = jax.jit(lambda k, lr, g: tiny_ppo_run(k, lr, g).init(k))
    update = jax.jit(lambda c, lr, g: tiny_ppo_run(key, lr, g).update(c))
    carry, metrics = init(key, lr, gamma), []
    for _ in range(TINY_PPO.num_updates):
        carry, m = update(carry, lr, gamma)
        metrics.append(m)
    metrics = jax.tree.map(lambda *xs: jnp.stack(xs), *metrics)
    assert_trees_equal((carry, metrics), fused)

    # make_policy acts with the trained carry (or its params: no obs normalisation here)
    act = ppo.make_policy(TINY_PPO, CARTPOLE, CARTPOLE_PARAMS)

    @jax.jit  # the three calls in one program
    def acts(carry):
        obs = jnp.zeros((3, 4))
        sampled = act(carry, jnp.zeros((1000, 4)), jax.random.key(1))
        return act(carry.params, obs, None), act(carry, obs, None), sampled

    greedy, greedy_from_carry, sampled = acts(carry)
    assert greedy.shape == (3,) and greedy.dtype == jnp.int32
    np.testing.assert_array_equal(greedy, greedy_from_carry)
    assert 0.3 < float(jnp.mean(sampled)) < 0.7  # still a near-uniform policy


@pytest.mark.default_emitters
def test_reinforce_segmented_equals_fused_without_baseline():
    config = reinforce.ReinforceConfig(
        num_envs=2, max_episode_steps=30, total_episodes=6, baseline=False, hidden_sizes=(16,)
    )
    trainer = reinforce.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
    key = jax.random.key(5)
    fused_carry, fused_metrics = jax.jit(trainer)(key)
    carry, run_one, metrics = jax.jit(trainer.init)(key), jax.jit(lambda c: trainer.run(c, 1)), []
    for _ in range(config.num_updates):
        carry, m = run_one(carry)
        metrics.append(m)
    assert carry.value_params is None
    assert_trees_equal(carry, fused_carry)
    assert_trees_equal(jax.tree.map(lambda *xs: jnp.concatenate(xs), *metrics), fused_metrics)
    assert int(fused_carry.update_step) == 3


def test_first_episode_mask():
    done = jnp.array([[0, 0], [1, 0], [0, 0], [1, 1]], bool)
    mask = ro.first_episode_mask(done)
    np.testing.assert_array_equal(mask, [[1, 1], [1, 1], [0, 1], [0, 1]])


# --------------------------------------------------------------------------- shared loop


def test_every_on_policy_learner_runs_the_one_loop():
    """REINFORCE, A2C, PPO and PQN build their trainers and policies on one path:
    ``jaxrl.agents.on_policy.make_on_policy_train`` with the shared update."""
    from jaxrl.agents import pqn
    from jaxrl.agents.on_policy import loop

    configs = {
        reinforce: reinforce.ReinforceConfig(num_envs=2, max_episode_steps=8, total_episodes=2),
        a2c: a2c.A2CConfig(num_envs=2, unroll_length=4, total_timesteps=8),
        ppo: TINY_PPO,
        pqn: pqn.PQNConfig(num_envs=2, rollout_len=4, num_minibatches=2, total_timesteps=8),
    }
    for module, config in configs.items():
        trainer = module.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
        assert trainer.program.update.func is loop._program_update, module.__name__
        assert trainer.hparams is config  # the numeric fields reach the program as arguments
        assert trainer.num_updates == config.num_updates
        agent = trainer.program.update.args[0].context(config).agent
        assert agent.fresh_episodes == (module is reinforce)
        assert agent.config.rollout_length * agent.config.num_envs == (
            config.num_envs * config.max_episode_steps if module is reinforce else config.batch_size
        )


def test_a2c_config_is_ppos_one_epoch_one_minibatch_case():
    config = a2c.A2CConfig(num_envs=3, unroll_length=5, total_timesteps=40)
    assert (config.update_epochs, config.num_minibatches) == (1, 1)
    assert config.minibatch_size == config.batch_size == 15 and config.num_updates == 2


def test_per_env_targets_equal_column_by_column():
    from jaxrl.returns import gae_advantages, lambda_returns

    rng = np.random.default_rng(1)
    T, N = 7, 3
    reward, value, next_value = (jnp.asarray(rng.normal(size=(T, N)), jnp.float32) for _ in "rvn")
    terminated = jnp.asarray(rng.random((T, N)) < 0.2)
    truncated = jnp.asarray(rng.random((T, N)) < 0.2)

    def column(n):
        r, nv, term, trunc = reward[:, n], next_value[:, n], terminated[:, n], truncated[:, n]
        adv = gae_advantages(r, value[:, n], nv, term, trunc, 0.9, 0.8)
        return adv, lambda_returns(r, nv, term, trunc, 0.9, 0.8)

    @jax.jit  # the batched targets and the N single-column ones in one program
    def targets():
        adv = ro.gae(reward, value, next_value, terminated, truncated, 0.9, 0.8)
        ret = ro.lambda_targets(reward, next_value, terminated, truncated, 0.9, 0.8)
        return adv, ret, [column(n) for n in range(N)]

    adv, ret, columns = targets()
    assert adv.shape == ret.shape == (T, N)
    for n, (col_adv, col_ret) in enumerate(columns):
        np.testing.assert_allclose(adv[:, n], col_adv, rtol=1e-6)
        np.testing.assert_allclose(ret[:, n], col_ret, rtol=1e-6)


# --------------------------------------------------------------------------- data parallel

PMEAN_PPO = dataclasses.replace(
    MINIMAL_PPO, normalize_observations=True, reward_scaling=0.1, pmean_axis="d"
)


def test_pmean_replicas_stay_identical_on_continuous_env():
    trainer = ppo.make_train(PMEAN_PPO, PENDULUM, PENDULUM_PARAMS)
    run = jax.vmap(trainer, in_axes=None, axis_size=2, axis_name="d")
    carry, metrics = jax.jit(run)(jax.random.key(6))
    # each replica stepped its own envs ...
    assert not np.allclose(carry.obs[0], carry.obs[1])
    # ... but parameters, optimizer state and observation statistics agree exactly
    for tree in (carry.params, carry.opt_state, carry.obs_stats):
        for leaf in jax.tree.leaves(tree):
            np.testing.assert_array_equal(leaf[0], leaf[1])
    assert carry.params["params"]["policy"]["log_std"].shape == (2, 1)
    assert int(metrics["env_steps"][0, -1]) == 2 * PMEAN_PPO.total_timesteps
    act = ppo.make_policy(PMEAN_PPO, PENDULUM, PENDULUM_PARAMS)
    replica0 = jax.tree.map(lambda x: x[0], carry)
    action = jax.jit(act)(replica0, jnp.zeros((5, 3)))  # one program (eager: op by op)
    assert action.shape == (5, 1) and bool(jnp.all(jnp.abs(action) <= 2.0))
    with pytest.raises(ValueError, match="pass the training carry"):
        act(replica0.params, jnp.zeros(3), None)


def test_pmean_update_equals_global_batch():
    # The same data, split over two replicas, gives the single-device update on the union.
    rng = np.random.default_rng(0)
    b = 32
    batch = ro.Batch(
        obs=jnp.asarray(rng.normal(size=(b, 4)), jnp.float32),
        action=jnp.asarray(rng.integers(0, 2, size=b), jnp.int32),
        log_prob=jnp.full(b, np.log(0.5), jnp.float32),
        value=jnp.zeros(b),
        advantage=jnp.asarray(rng.normal(size=b), jnp.float32),
        target=jnp.asarray(rng.normal(size=b), jnp.float32),
    )
    full = ppo.PPOConfig(
        num_envs=4,
        unroll_length=8,
        num_minibatches=1,
        update_epochs=2,
        total_timesteps=64,
        hidden_sizes=(16,),
    )
    half = dataclasses.replace(full, num_envs=2, pmean_axis="d")
    network = ro.build_actor_critic(full, CARTPOLE.observation_space(), CARTPOLE.action_space())
    optimizer = ro.actor_critic_optimizer(full, full.update_epochs)
    params = jax.jit(network.init)(jax.random.key(0), batch.obs[0])

    def step(config, batch):
        key = jax.random.key(1)
        out = ppo.ppo_update(key, params, optimizer.init(params), batch, network, optimizer, config)
        return out[0]

    expected = jax.jit(lambda bt: step(full, bt))(batch)
    halves = jax.tree.map(lambda x: x.reshape((2, b // 2) + x.shape[1:]), batch)
    got = jax.jit(jax.vmap(lambda bt: step(half, bt), axis_name="d"))(halves)
    assert_trees_equal(jax.tree.map(lambda x: x[1], got), expected, exact=False)

    obs = jnp.asarray(rng.normal(size=(b, 3)) * 3.0 + 1.0, jnp.float32)

    @jax.jit  # both statistics in one program
    def full_and_split(obs):
        stats = update_stats(init_stats((3,)), obs[:5])
        pm = jax.vmap(lambda o: ro.update_obs_stats(stats, o, "d"), axis_name="d")
        return update_stats(stats, obs), pm(obs.reshape(2, b // 2, 3))

    stats_full, stats_split = full_and_split(obs)
    assert_trees_equal(jax.tree.map(lambda x: x[0], stats_split), stats_full, exact=False)


# --------------------------------------------------------------------------- configs


def test_bad_configs_raise_clear_errors():
    with pytest.raises(ValueError, match="num_minibatches"):
        ppo.PPOConfig(num_envs=3, unroll_length=5, num_minibatches=4)
    with pytest.raises(ValueError, match="total_timesteps"):
        ppo.PPOConfig(total_timesteps=100)
    with pytest.raises(ValueError, match="gamma"):
        ppo.PPOConfig(gamma=1.5)
    with pytest.raises(ValueError, match="activation"):
        a2c.A2CConfig(activation="sigmoid")
    with pytest.raises(ValueError, match="hidden_sizes"):
        a2c.A2CConfig(hidden_sizes=[64, 64])
    with pytest.raises(ValueError, match="init_log_std"):
        ppo.make_train(ppo.PPOConfig(init_log_std=-0.5), CARTPOLE, CARTPOLE_PARAMS)
    with pytest.raises(ValueError, match="init_log_std"):
        reinforce.make_train(
            reinforce.ReinforceConfig(init_log_std=-0.5), CARTPOLE, CARTPOLE_PARAMS
        )
    with pytest.raises(ValueError, match="total_episodes"):
        reinforce.ReinforceConfig(num_envs=16, total_episodes=8)
    with pytest.raises(ValueError, match="batch_size \\* num_minibatches"):
        ppo.PPOConfig.from_brax(
            num_envs=48, batch_size=10, unroll_length=5, num_minibatches=4, num_updates_per_batch=2
        )
    with pytest.raises(ValueError, match="given twice"):
        ppo.PPOConfig.from_brax(4, 4, 4, 4, 1, gamma=0.9, discounting=0.9)


def test_from_brax_step_arithmetic():
    # brax's Ant settings (REFERENCES.md)
    config = ppo.PPOConfig.from_brax(
        num_envs=4096,
        batch_size=2048,
        unroll_length=5,
        num_minibatches=32,
        num_updates_per_batch=4,
        num_timesteps=50_000_000,
        discounting=0.97,
        entropy_cost=1e-2,
        reward_scaling=10.0,
        normalize_observations=True,
    )
    assert config.batch_size == 2048 * 5 * 32  # env steps per update
    assert config.minibatch_size == 2048 * 5
    assert config.num_unrolls == 16 and config.update_epochs == 4
    assert (config.gamma, config.ent_coef, config.total_timesteps) == (0.97, 1e-2, 50_000_000)


def test_orthogonal_init_is_orthogonal_and_scaled():
    from jaxrl.nets import orthogonal

    for shape in [(4, 64), (3, 3, 2, 8)]:
        w = np.asarray(orthogonal(2.0)(jax.random.key(0), shape)).reshape(-1, shape[-1])
        gram = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T
        np.testing.assert_allclose(gram, 4.0 * np.eye(min(w.shape)), atol=1e-5)
