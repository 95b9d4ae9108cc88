"""Off-policy agents: TD targets, the shared loop, batch/segment invariance, config errors,
and cheap learning tests (DQN on CartPole, SAC on Pendulum)."""

from __future__ import annotations

import dataclasses

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import envs
from envs.core import Environment
from envs.spaces import Box, Discrete
from jaxrl.agents import ddpg, dqn, sac, td3
from jaxrl.agents.exploration import epsilon_greedy, uniform_actions
from jaxrl.agents.off_policy import bootstrap_target, wrap_env
from jaxrl.agents.optim import clip_by_global_norm, make_optimizer
from jaxrl.evaluate import evaluate, with_evaluation
from jaxrl.replay import Transition

# --------------------------------------------------------------------------- a toy env


@flax.struct.dataclass
class CountState:
    t: jax.Array  # [] int32


@flax.struct.dataclass
class CountParams:
    max_steps: int = 3


class CountEnv(Environment):
    """obs = [t, 1]; reward = t + 1 (so each transition is identifiable); action 1 (or a
    continuous action > 0) terminates; otherwise the episode is truncated at ``max_steps``."""

    def __init__(self, continuous: bool = False):
        self.continuous = continuous

    @property
    def default_params(self):
        return CountParams()

    def reset(self, key, params=None):
        state = CountState(jnp.zeros((), jnp.int32))
        return self._obs(state), state

    def step(self, key, state, action, params=None):
        p = self._params(params)
        quit_ = action[0] > 0.0 if self.continuous else action == 1
        new = CountState(state.t + 1)
        truncated = (new.t >= p.max_steps) & ~quit_
        reward = new.t.astype(jnp.float32)
        return self._obs(new), new, reward, quit_, truncated, {}

    def _obs(self, state):
        return jnp.stack([state.t.astype(jnp.float32), jnp.ones((), jnp.float32)])

    def observation_space(self, params=None):
        return Box(-jnp.inf, jnp.inf, (2,), jnp.float32)

    def action_space(self, params=None):
        return Box(-2.0, 2.0, (1,), jnp.float32) if self.continuous else Discrete(2)


TINY = dict(
    num_envs=2,
    batch_size=8,
    buffer_size=16,
    learning_starts=8,
    train_frequency=2,
    hidden_sizes=(16,),
)


# --------------------------------------------------------------------------- TD targets


def test_q_learning_targets_hand_computed():
    r = jnp.array([1.0, 1.0, -2.0])
    terminated = jnp.array([True, False, False])  # row 1: truncated or mid-episode: bootstrap
    q_target = jnp.array([[1.0, 2.0], [3.0, 5.0], [4.0, -1.0]])
    q_online = jnp.array([[0.0, 9.0], [7.0, 0.0], [0.0, 1.0]])
    gamma = 0.9
    plain = jax.vmap(dqn.q_learning_target, in_axes=(0, 0, 0, None))(r, terminated, q_target, gamma)
    np.testing.assert_allclose(plain, [1.0, 1.0 + 0.9 * 5.0, -2.0 + 0.9 * 4.0], rtol=1e-6)
    double = jax.jit(jax.vmap(dqn.double_q_learning_target, in_axes=(0, 0, 0, 0, None)))(
        r, terminated, q_target, q_online, gamma
    )
    # argmax of the online net picks a=1, a=0, a=1 -> target-net values 2 (cut), 3, -1.
    np.testing.assert_allclose(double, [1.0, 1.0 + 0.9 * 3.0, -2.0 - 0.9], rtol=1e-6)
    np.testing.assert_allclose(
        bootstrap_target(r, terminated, jnp.array([7.0, 7.0, 0.0]), 0.5), [1.0, 4.5, -2.0]
    )


def test_td_losses():
    td = jnp.array([0.5, -2.0])
    np.testing.assert_allclose(dqn.td_loss(td, "mse"), (0.25 + 4.0) / 2)
    np.testing.assert_allclose(dqn.td_loss(td, "huber"), (0.125 + 1.5) / 2)


def test_linear_schedule():
    t = jnp.array([0, 50, 100, 200])
    np.testing.assert_allclose(
        dqn.linear_schedule(1.0, 0.1, 100.0, t), [1.0, 0.55, 0.1, 0.1], rtol=1e-6
    )


def test_epsilon_greedy_distribution():
    """pi(a) = eps / A + (1 - eps) [a = argmax q]; eps = 1 draws exactly uniform_actions'
    actions from the same key (the warm-up shares the explore key)."""
    q = jnp.tile(jnp.array([0.0, 3.0, 1.0, 3.0]), (20_000, 1))  # ties go to the first max
    key = jax.random.key(3)
    for eps in (0.0, 0.3):
        actions = np.asarray(jax.jit(epsilon_greedy)(key, q, eps))
        freq = np.bincount(actions, minlength=4) / len(actions)
        want = np.full(4, eps / 4) + (1 - eps) * np.array([0, 1, 0, 0])
        np.testing.assert_allclose(freq, want, atol=0.015)
    uniform = uniform_actions(Discrete(4), key, 20_000)
    np.testing.assert_array_equal(epsilon_greedy(key, q, 1.0), uniform)
    np.testing.assert_allclose(np.bincount(np.asarray(uniform)) / 20_000, 0.25, atol=0.015)
    box = uniform_actions(Box(-2.0, 2.0, (3,), jnp.float32), key, 5)
    assert box.shape == (5, 3) and np.all(np.abs(np.asarray(box)) <= 1.0)


def _random_draws(fn, *args) -> int:
    """PRNG calls (``random_split`` / ``random_bits`` equations) in the jaxpr of ``fn``."""

    def walk(jaxpr) -> int:
        count = 0
        for eqn in jaxpr.eqns:
            count += eqn.primitive.name in ("random_split", "random_bits", "random_fold_in")
            for param in eqn.params.values():
                for sub in param if isinstance(param, (list, tuple)) else [param]:
                    inner = getattr(sub, "jaxpr", sub)
                    if hasattr(inner, "eqns"):
                        count += walk(inner)
        return count

    return walk(jax.make_jaxpr(fn)(*args).jaxpr)


def test_dqn_update_draws_few_random_numbers():
    """One DQN iteration makes 6 PRNG calls besides the env's: one split for all its keys,
    one [N, A] Gumbel draw each for exploration and warm-up (the same key, hence the same
    bits), the replay sample's randint (split + 2 draws). The per-step and per-piece splits
    and the separate coin flip and randint of epsilon-greedy made 15."""
    env = CountEnv()
    config = dqn.DQNConfig(**TINY, total_timesteps=24)
    trainer = dqn.make_train(config, env, env.default_params)
    carry = jax.eval_shape(trainer.init, jax.random.key(0))  # traced, not compiled
    venv = wrap_env(env, config.num_envs)
    action = jnp.zeros((config.num_envs,), jnp.int32)
    env_draws = _random_draws(venv.step, carry.key, carry.env_state, action, env.default_params)
    assert _random_draws(trainer.update, carry) - env_draws <= 6


def test_clip_by_global_norm_matches_optax():
    """Same clipping as optax.clip_by_global_norm: unclipped updates bit for bit, clipped
    ones within 1e-6 relative (float32 rounding: measured <= 3 ulp); same (empty) state;
    max_norm may be vmapped. (The reference runs jitted, max_norm as an argument: one
    compilation instead of one per eager op.)"""
    rng = np.random.default_rng(0)
    shapes = [(64, 64), (64,), (4, 64), (2,), ()]
    tree = {
        f"leaf{i}": jnp.asarray(rng.normal(size=s) * 10.0 ** (i - 2), jnp.float32)
        for i, s in enumerate(shapes)
    }
    reference = jax.jit(lambda m, t: optax.clip_by_global_norm(m).update(t, optax.EmptyState()))
    for max_norm in (1e-2, 1.0, 1e4):
        ours, state = jax.jit(clip_by_global_norm(max_norm).update)(tree, optax.EmptyState())
        ref, _ = reference(max_norm, tree)
        assert state == optax.EmptyState()
        _leaves_equal(ours, ref, exact=max_norm == 1e4)
        for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(ref), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6)
    norms = jnp.array([1e-2, 1e4])
    clip = lambda m: clip_by_global_norm(m).update(tree, optax.EmptyState())[0]  # noqa: E731
    swept = jax.jit(jax.vmap(clip))(norms)
    np.testing.assert_array_equal(swept["leaf0"][1], tree["leaf0"])
    clipped_norm = np.sqrt(sum(np.sum(np.asarray(x[0], np.float64) ** 2) for x in swept.values()))
    np.testing.assert_allclose(clipped_norm, 1e-2, rtol=1e-5)


# --------------------------------------------------------------------------- the shared loop

AGENTS = {
    # name: (module, config class, continuous actions, extra config, runs to compare)
    "dqn": (dqn, dqn.DQNConfig, False, {"gamma": 0.5}, ("fused", "segmented")),
    "ddpg": (ddpg, ddpg.DDPGConfig, True, {}, ()),  # TD3's code path: batched run only
    "td3": (td3, td3.TD3Config, True, {}, ("fused",)),
    "sac": (sac, sac.SACConfig, True, {"normalize_observations": True}, ("fused",)),
}


def _numeric(tree):
    return jax.tree.map(
        lambda x: jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x,
        tree,
    )


def _leaves_equal(a, b, exact=True):
    for x, y in zip(jax.tree.leaves(_numeric(a)), jax.tree.leaves(_numeric(b)), strict=True):
        if exact:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        else:
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)


def _tiny_runs(name):
    """``name`` on the toy env, 6 updates (the 16-slot buffer wraps): a vmapped batch of two
    seeds, and (compile budget permitting) seed 1 alone, fused and as init + 3 + 3 updates."""
    module, config_cls, continuous, extra, compare = AGENTS[name]
    env = CountEnv(continuous)
    config = config_cls(**TINY, total_timesteps=24, **extra)
    trainer = module.make_train(config, env, env.default_params)
    keys = jax.random.split(jax.random.key(7), 2)
    batched = jax.jit(jax.vmap(trainer))(keys)
    fused = jax.jit(trainer)(keys[1]) if "fused" in compare else None
    segmented = None
    if "segmented" in compare:
        run3 = jax.jit(lambda c: trainer.run(c, 3))
        carry, m1 = run3(jax.jit(trainer.init)(keys[1]))
        carry, m2 = run3(carry)
        segmented = (carry, jax.tree.map(lambda a, b: jnp.concatenate([a, b]), m1, m2))
    return module, config, env, batched, fused, segmented


def _check_buffer_and_metrics(name, carry, metrics):
    data = jax.tree.map(np.asarray, carry.buffer.data)
    assert int(carry.buffer.size) == 16 and int(carry.buffer.pos) == 24 % 16
    obs, act, rew, nxt, term = data
    # next_obs is the obs the step reached (t + 1), never the auto-reset obs (t = 0) ...
    np.testing.assert_array_equal(nxt[:, 0], obs[:, 0] + 1)
    np.testing.assert_array_equal(rew, obs[:, 0] + 1)
    # ... terminated only where the agent quit; the time limit (t + 1 == 3) is not terminal.
    quit_ = act[:, 0] > 0 if act.ndim == 2 else act == 1
    np.testing.assert_array_equal(term, quit_)
    assert not term[(nxt[:, 0] == 3) & ~quit_].any()
    if act.ndim == 2:  # continuous agents act in [-1, 1] (RescaleAction maps it to [-2, 2])
        assert np.all(np.abs(act) <= 1.0)
    # Reward t + 1 per step: an episode of length L in {1, 2, 3} returns f(L) = L (L + 1) / 2,
    # so an update's mean return lies between f(mean length) (Jensen) and the chord
    # 1 + 2.5 (mean length - 1), and equals f(length) when it saw one episode.
    ret, length = np.asarray(metrics["episode_return"]), np.asarray(metrics["episode_length"])
    episodes = np.asarray(metrics["episodes"])
    seen = episodes > 0
    assert seen.any()
    assert np.all(ret[seen] >= length[seen] * (length[seen] + 1) / 2 - 1e-5)
    assert np.all(ret[seen] <= 1.0 + 2.5 * (length[seen] - 1.0) + 1e-5)
    one = episodes == 1
    np.testing.assert_allclose(ret[one], length[one] * (length[one] + 1) / 2)
    assert np.isnan(ret[episodes == 0]).all()
    np.testing.assert_array_equal(np.asarray(metrics["env_steps"]), 4 * np.arange(1, 7))
    # Learning starts once 8 env steps are in the buffer: from update 2 on.
    loss = np.asarray(metrics["loss" if name == "dqn" else "critic_loss"])
    assert np.isnan(loss[0]) and np.isfinite(loss[1:]).all()


def _check_policy(module, config, env, carry):
    act = module.make_policy(config, env, env.default_params)
    obs = jnp.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]])
    # greedy and exploring actions in one program
    greedy, explore = jax.jit(lambda c: (act(c, obs), act(c, obs, jax.random.key(0))))(carry)
    space = env.action_space(env.default_params)
    assert greedy.shape == explore.shape == (3, *space.shape)
    assert all(bool(space.contains(a)) for a in list(greedy) + list(explore))
    assert not np.array_equal(np.asarray(greedy), np.asarray(explore)) or space.shape == ()


@pytest.mark.parametrize("name", list(AGENTS))
def test_agent_loop(name):
    """One compile budget per agent: batch invariance, segmentation, buffer contents
    (final_obs, terminated vs truncated), metrics and the evaluation policy."""
    module, config, env, batched, fused, segmented = _tiny_runs(name)
    batched_carry, batched_metrics = batched
    assert batched_metrics["env_steps"].shape == (2, 6)
    seed1 = jax.tree.map(lambda x: x[1], batched)
    first_leaf = np.asarray(jax.tree.leaves(batched_carry.learner)[0])
    assert not np.array_equal(first_leaf[0], first_leaf[1])  # the two seeds differ
    if fused is not None:  # seed i of the vmapped batch equals seed i alone
        _leaves_equal(seed1, fused, exact=False)
    if segmented is not None:  # init + update x 3 + update x 3 equals the fused run bit for bit
        _leaves_equal(segmented, fused, exact=True)
    carry, metrics = seed1
    _check_buffer_and_metrics(name, carry, metrics)
    _check_policy(module, config, env, carry)


def test_dqn_loss_is_td_error_of_hand_computed_target():
    """One DQN update on a fixed batch: the reported loss equals the MSE against
    r + gamma (1 - terminated) max_a Q_target(s', a), bootstrapping through truncation."""
    env = CountEnv()
    config = dqn.DQNConfig(**TINY, total_timesteps=16, gamma=0.5)
    qnet = dqn._network(config, env, env.default_params)
    optimizer = make_optimizer(1e-3, None)
    online = jax.jit(qnet.init)(jax.random.key(0), jnp.zeros(2))
    target_params = jax.tree.map(lambda x: x + 0.1, online)  # distinct target network
    state = dqn.DQNState(online, target_params, optimizer.init(online), jnp.zeros((), jnp.int32))
    batch = Transition(
        obs=jnp.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]]),
        action=jnp.array([0, 1, 0]),
        reward=jnp.array([1.0, 2.0, 3.0]),
        next_obs=jnp.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]]),
        terminated=jnp.array([False, True, False]),  # row 2 is a truncation: bootstraps
    )
    learn = jax.jit(lambda s, b: dqn._learn(config, qnet, optimizer, s, b, None))
    new_state, m = learn(state, batch)
    q = np.asarray(qnet.apply(online, batch.obs))
    q_next = np.asarray(qnet.apply(target_params, batch.next_obs))
    target = np.array([1.0, 2.0, 3.0]) + 0.5 * np.array([1, 0, 1]) * q_next.max(-1)
    want = np.mean((q[np.arange(3), [0, 1, 0]] - target) ** 2)
    np.testing.assert_allclose(m["loss"], want, rtol=1e-5)
    assert int(new_state.step) == 1  # target_update_period 50: target unchanged
    _leaves_equal(new_state.target_params, target_params)


def test_vmap_over_numeric_config_fields():
    """learning_rate, gamma and epsilon may be tracers; lane i equals the concrete run."""
    env = CountEnv()
    base = dqn.DQNConfig(**TINY, total_timesteps=16)
    grid = {
        "learning_rate": jnp.array([1e-2, 1e-3]),
        "gamma": jnp.array([0.9, 0.5]),
        "end_e": jnp.array([0.5, 0.0]),
    }

    def run(learning_rate, gamma, end_e):
        config = dataclasses.replace(base, learning_rate=learning_rate, gamma=gamma, end_e=end_e)
        return dqn.make_train(config, env, env.default_params)(jax.random.key(0))[0].learner

    swept = jax.jit(jax.vmap(run))(*grid.values())
    single = jax.jit(run)(*(float(v[1]) for v in grid.values()))
    _leaves_equal(jax.tree.map(lambda x: x[1], swept), single, exact=False)
    assert not np.allclose(*jax.tree.leaves(swept.params)[0])  # the lanes differ


# --------------------------------------------------------------------------- config errors


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (dqn.DQNConfig, {"buffer_size": 64, "batch_size": 128}, "buffer_size"),
        (sac.SACConfig, {"gamma": 1.5}, "gamma"),
        (td3.TD3Config, {"learning_rate": -1.0}, "learning_rate"),
        (ddpg.DDPGConfig, {"tau": 0.0}, "tau"),
        (dqn.DQNConfig, {"start_e": 2.0}, "start_e"),
        (dqn.DQNConfig, {"exploration_fraction": 0.0}, "exploration_fraction"),
        (dqn.DQNConfig, {"loss": "l1"}, "loss"),
        (dqn.DQNConfig, {"target_update_period": 0}, "target_update_period"),
        (sac.SACConfig, {"activation": "sigmoid"}, "activation"),
        (sac.SACConfig, {"num_envs": 0}, "num_envs"),
        (sac.SACConfig, {"init_alpha": 0.0}, "init_alpha"),
        (td3.TD3Config, {"policy_delay": 0}, "policy_delay"),
        (td3.TD3Config, {"noise_clip": -0.1}, "noise_clip"),
        (sac.SACConfig, {"total_timesteps": 4, "num_envs": 8}, "total_timesteps"),
        (sac.SACConfig, {"hidden_sizes": (64, 0)}, "hidden_sizes"),
        (sac.SACConfig, {"learning_starts": -1}, "learning_starts"),
    ],
)
def test_bad_config_raises_naming_field(cls, kwargs, field):
    with pytest.raises(ValueError, match=field):
        cls(**kwargs)


def test_wrong_action_space_raises():
    cartpole, cp_params = envs.make("CartPole-v1")
    pendulum, pe_params = envs.make("Pendulum-v1")
    for module, config in [
        (sac, sac.SACConfig()),
        (td3, td3.TD3Config()),
        (ddpg, ddpg.DDPGConfig()),
    ]:
        with pytest.raises(ValueError, match="continuous"):
            module.make_train(config, cartpole, cp_params)
    with pytest.raises(ValueError, match="discrete"):
        dqn.make_train(dqn.DQNConfig(), pendulum, pe_params)
    with pytest.raises(ValueError, match="carry"):
        sac.make_policy(sac.SACConfig(normalize_observations=True), pendulum, pe_params)(
            {}, jnp.zeros(3)
        )


# --------------------------------------------------------------------------- learning


def _greedy_return(act, carry, env, params, key, num_episodes, max_steps):
    """Mean undiscounted return of the greedy policy (``key=None``) on the base env."""
    policy = lambda obs, _key: act(carry, obs)  # noqa: E731
    result = jax.jit(lambda k: evaluate(policy, env, params, k, num_episodes, max_steps))(key)
    return float(jnp.mean(result.returns))


def _trained_greedy_return(trainer, act, env, params, num_episodes, max_steps):
    """``run(key, eval_key) -> (greedy return, metrics)``: training and the evaluation of its
    greedy policy as one program (one compilation; ``vmap`` it over seeds)."""

    def run(key, eval_key):
        carry, metrics = trainer(key)
        policy = lambda obs, _key: act(carry, obs)  # noqa: E731
        result = evaluate(policy, env, params, eval_key, num_episodes, max_steps)
        return jnp.mean(result.returns), metrics

    return run


# The two long learning runs compile at LLVM -O1 (the suite compiles at -O0): they run ~3x
# faster for ~1.1x the compile time. -O1 rounds differently, so the returns quoted below are
# measured at -O1.
FAST_RUN = {"xla_backend_optimization_level": 1}


@pytest.mark.slow
def test_dqn_learns_cartpole():
    env, params = envs.make("CartPole-v1")
    # After rl-zoo's fast CartPole DQN: 128 grad steps every 64 x 4 env steps (MSE loss and a
    # target copy every 5 grad steps here). 40k steps, compiled at -O1: greedy returns
    # 500/500, 500/500 and 211/222 at seed pairs key(0), key(1), key(2) (at -O0: 500/228
    # at key(0)).
    config = dqn.DQNConfig(
        num_envs=4,
        total_timesteps=40_000,
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=50_000,
        learning_starts=1_000,
        train_frequency=64,
        grad_updates_per_step=128,
        target_update_period=5,
        exploration_fraction=0.16,
        end_e=0.04,
        hidden_sizes=(64, 64),
    )
    trainer = dqn.make_train(config, env, params)
    act = dqn.make_policy(config, env, params)
    run = jax.vmap(_trained_greedy_return(trainer, act, env, params, 8, 500))
    eval_keys = jax.vmap(jax.random.key)(jnp.arange(2))  # seed i is evaluated with key(i)
    returns, _ = jax.jit(run, compiler_options=FAST_RUN)(
        jax.random.split(jax.random.key(0), 2), eval_keys
    )
    returns = np.asarray(returns).tolist()
    # DQN on CartPole oscillates; both seeds must clearly learn (random play scores ~22)
    # and their mean must reach the classic "solved" bar of 195.
    assert min(returns) >= 100.0 and np.mean(returns) >= 195.0, returns


@pytest.mark.slow
def test_sac_improves_on_pendulum():
    env, params = envs.make("Pendulum-v1")
    config = sac.SACConfig(
        total_timesteps=5_000,
        learning_starts=1_000,
        batch_size=64,
        hidden_sizes=(64, 64),
        learning_rate=1e-3,
    )
    trainer = sac.make_train(config, env, params)
    act = sac.make_policy(config, env, params)
    run = _trained_greedy_return(trainer, act, env, params, 8, 200)
    ret, metrics = jax.jit(run, compiler_options=FAST_RUN)(jax.random.key(0), jax.random.key(1))
    ret = float(ret)
    first = np.nanmean(np.asarray(metrics["episode_return"])[:1_000])  # random-action episodes
    assert first < -900.0  # Pendulum-v1 under random actions scores about -1200
    # (-200 is reached by about 5k steps with 128-unit nets; these 64-unit ones at 5k steps,
    # compiled at -O1: -158, -156, -158, -157 at keys 0-3)
    assert ret > -500.0, ret


def test_dqn_learns_frozen_lake_from_one_hot_observations():
    """Discrete observations are one-hot encoded (this crashed with ScopeParamShapeError);
    greedy DQN reaches the optimal return 1.0 on non-slippery FrozenLake-v1, both in the
    program's own evaluation (with_evaluation) and in evaluate() afterwards."""
    env, params = envs.make("FrozenLake-v1", is_slippery=False, max_steps_in_episode=30)
    config = dqn.DQNConfig(
        num_envs=4,
        total_timesteps=8_000,
        learning_rate=3e-3,
        gamma=0.9,
        batch_size=64,
        buffer_size=8_000,
        learning_starts=1_000,
        train_frequency=4,
        grad_updates_per_step=4,
        target_update_period=25,
        exploration_fraction=0.5,
        hidden_sizes=(64,),
    )
    act = dqn.make_policy(config, env, params)
    trainer = with_evaluation(
        dqn.make_train(config, env, params), act, env, params, 250, eval_episodes=2, max_steps=30
    )
    carry, metrics = jax.jit(trainer)(jax.random.key(0))
    assert carry.buffer.data.obs.shape == (8_000, 16)  # one-hot states in the buffer
    eval_return = np.asarray(metrics["eval_return"])
    assert np.isfinite(eval_return).sum() == 2  # updates 250 and 500 (the last)
    assert eval_return[-1] == 1.0
    assert _greedy_return(act, carry, env, params, jax.random.key(1), 4, 30) == 1.0
