"""Wrappers (envs/wrappers/) and the gymnax adapter (envs/gymnax_adapter.py)."""

from __future__ import annotations

import sys

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.wrappers.utils import RunningMeanStd

from envs.classic_control import CartPole, MountainCarContinuous, Pendulum
from envs.gymnax_adapter import GymnaxAdapter, from_gymnax
from envs.spaces import Box, Discrete
from envs.wrappers import (
    AutoReset,
    ClipAction,
    EpisodeStatistics,
    NormalizeObservation,
    PartialObservation,
    RescaleAction,
    TimeLimit,
    VecEnv,
    cartpole_no_velocity,
    gaussian_noise,
)

CARTPOLE, PENDULUM = CartPole(), Pendulum()


def rollout(env, params, key, num_steps, action_fn):
    """Jitted ``lax.scan`` rollout: returns (reset obs, per-step outputs stacked on axis 0)."""
    key_reset, key_steps = jax.random.split(key)
    obs0, state = env.reset(key_reset, params)

    def body(state, key):
        key_action, key_step = jax.random.split(key)
        action = action_fn(key_action)
        obs, state, reward, term, trunc, info = env.step(key_step, state, action, params)
        return state, (obs, reward, term, trunc, info, state)

    _, out = jax.lax.scan(body, state, jax.random.split(key_steps, num_steps))
    return obs0, out


def near_terminal(state):
    """A CartPole state that terminates on its next step."""
    return state.replace(x=jnp.float32(2.39), x_dot=jnp.float32(5.0))


# --------------------------------------------------------------------------- AutoReset


@pytest.fixture(scope="module")
def autoreset_step():
    return jax.jit(AutoReset(CARTPOLE).step)


def test_autoreset_keeps_final_obs_and_resets(autoreset_step):
    env = AutoReset(CARTPOLE)
    _, state = env.reset(jax.random.key(0))
    # Done step: final_obs is the obs the base env reached; the returned obs/state are a reset.
    start = state.replace(env_state=near_terminal(state.env_state))
    base_obs, _, base_r, base_term, base_trunc, _ = CARTPOLE.step(
        jax.random.key(0), start.env_state, 1
    )
    obs, new, reward, term, trunc, info = autoreset_step(jax.random.key(1), start, 1)
    assert bool(term) and not bool(trunc) and bool(base_term)
    np.testing.assert_allclose(info["final_obs"], base_obs, rtol=1e-6)
    assert float(reward) == float(base_r) == 1.0
    assert int(new.env_state.time) == 0
    np.testing.assert_allclose(obs, CARTPOLE.get_obs(new.env_state))
    assert np.all(np.abs(obs) <= 0.05)
    # Not-done step: nothing is reset and final_obs == obs.
    obs2, new2, _, term2, trunc2, info2 = autoreset_step(jax.random.key(2), new, 0)
    base_obs2, base_state2, *_ = CARTPOLE.step(jax.random.key(0), new.env_state, 0)
    assert not bool(term2 | trunc2)
    np.testing.assert_allclose(obs2, base_obs2, rtol=1e-6)
    np.testing.assert_allclose(info2["final_obs"], obs2)
    assert int(new2.env_state.time) == int(base_state2.time) == 1


def test_vecenv_autoreset_row_equals_single_env(autoreset_step):
    num = 4
    venv = VecEnv(AutoReset(CARTPOLE), num)
    _, state = venv.reset(jax.random.key(0))
    # envs 0 and 2 terminate on this step, 1 and 3 do not
    env_state = jax.jit(
        jax.vmap(lambda s, t: jax.tree.map(lambda a, b: jnp.where(t, a, b), near_terminal(s), s))
    )(state.env_state, jnp.array([True, False, True, False]))
    state = state.replace(env_state=env_state)
    actions = jnp.array([1, 0, 1, 1])
    key = jax.random.key(5)
    obs, new, reward, term, trunc, info = jax.jit(venv.step)(key, state, actions)
    assert obs.shape == info["final_obs"].shape == (num, 4) and term.shape == (num,)
    np.testing.assert_array_equal(term, [True, False, True, False])
    keys = jax.random.split(key, num)
    for i in range(num):
        single = jax.tree.map(lambda x, i=i: x[i], state)
        o, s, r, te, tr, inf = autoreset_step(keys[i], single, actions[i])
        np.testing.assert_allclose(obs[i], o, rtol=1e-6)
        np.testing.assert_allclose(info["final_obs"][i], inf["final_obs"], rtol=1e-6)
        assert bool(term[i]) == bool(te) and float(reward[i]) == float(r)
    # the two reset envs got independent initial states
    assert not np.allclose(obs[0], obs[2])


# --------------------------------------------------------------------------- VecEnv


def test_vecenv_shapes_and_independence():
    num = 3
    venv = VecEnv(CARTPOLE, num)
    key = jax.random.key(7)
    obs, state = venv.reset(key)
    assert obs.shape == (num, 4) and state.x.shape == (num,)
    keys = jax.random.split(key, num)
    for i in range(num):
        np.testing.assert_array_equal(obs[i], CARTPOLE.reset(keys[i])[0])
    assert len({tuple(np.asarray(o)) for o in obs}) == num
    actions = jnp.array([0, 1, 1])
    obs2, state2, reward, term, trunc, info = jax.jit(venv.step)(key, state, actions)
    assert obs2.shape == (num, 4) and reward.shape == term.shape == trunc.shape == (num,)
    for i in range(num):
        single = jax.tree.map(lambda x, i=i: x[i], state)
        np.testing.assert_allclose(obs2[i], CARTPOLE.step(keys[i], single, actions[i])[0], 1e-6)
    assert venv.observation_space().shape == (4,) and venv.action_space().n == 2  # per-env
    with pytest.raises(ValueError, match="num_envs"):
        VecEnv(CARTPOLE, 0)
    with pytest.raises(ValueError, match="wraps an Environment"):
        VecEnv("CartPole-v1", 2)


# --------------------------------------------------------------------------- EpisodeStatistics


@pytest.mark.parametrize("env_name", ["CartPole", "Pendulum"])
def test_episode_statistics_vs_python_loop(env_name):
    num, steps = 4, 60
    if env_name == "CartPole":  # variable lengths through termination
        base, params = CARTPOLE, CARTPOLE.default_params

        def action_fn(key):
            return jax.random.randint(key, (num,), 0, 2)
    else:  # non-unit rewards, lengths through (a short) truncation
        base, params = PENDULUM, PENDULUM.default_params.replace(max_steps_in_episode=7)

        def action_fn(key):
            return jax.random.uniform(key, (num, 1), minval=-2.0, maxval=2.0)

    env = VecEnv(EpisodeStatistics(AutoReset(base)), num)
    run = jax.jit(lambda key: rollout(env, params, key, steps, action_fn))
    _, (_, reward, term, trunc, info, _) = run(jax.random.key(3))
    reward, done = np.asarray(reward), np.asarray(term | trunc)
    ret, length, finished = np.zeros(num), np.zeros(num, int), 0
    for t in range(steps):
        ret += reward[t]
        length += 1
        for i in np.flatnonzero(done[t]):
            np.testing.assert_allclose(info["episode_return"][t, i], ret[i], rtol=1e-5)
            assert info["episode_length"][t, i] == length[i]
            ret[i], length[i], finished = 0.0, 0, finished + 1
    assert finished >= num  # every env finished at least one episode
    if env_name == "Pendulum":
        assert np.all(np.asarray(info["episode_length"])[done] == 7)


# --------------------------------------------------------------------------- TimeLimit


def test_time_limit_truncates_and_restarts():
    env = AutoReset(TimeLimit(PENDULUM, 5))
    run = jax.jit(lambda key: rollout(env, None, key, 12, lambda k: jnp.zeros(1)))
    _, (_, _, term, trunc, _, state) = run(jax.random.key(0))
    assert not np.any(term)
    np.testing.assert_array_equal(np.flatnonzero(trunc), [4, 9])
    np.testing.assert_array_equal(state.env_state.time[:6], [1, 2, 3, 4, 0, 1])
    with pytest.raises(ValueError, match="max_steps"):
        TimeLimit(PENDULUM, 0)


# --------------------------------------------------------------------------- NormalizeObservation


def test_normalize_observation_matches_gymnasium_running_stats():
    num, steps = 3, 15
    params = PENDULUM.default_params.replace(max_steps_in_episode=6)
    raw_env = VecEnv(AutoReset(PENDULUM), num)
    norm_env = NormalizeObservation(raw_env)

    def action_fn(key):
        return jax.random.uniform(key, (num, 1), minval=-2.0, maxval=2.0)

    run = jax.jit(
        lambda key: (
            rollout(raw_env, params, key, steps, action_fn),
            rollout(norm_env, params, key, steps, action_fn),
        )
    )
    (raw0, raw), (norm0, norm) = run(jax.random.key(0))
    raw_obs, norm_obs, norm_info, norm_state = raw[0], norm[0], norm[4], norm[5]
    rms = RunningMeanStd(shape=(3,))  # Gymnasium's reference, float64
    rms.update(np.asarray(raw0, np.float64))
    np.testing.assert_allclose(norm0, (raw0 - rms.mean) / np.sqrt(rms.var + 1e-8), atol=1e-5)
    for t in range(steps):
        rms.update(np.asarray(raw_obs[t], np.float64))
        np.testing.assert_allclose(norm_state.mean[t], rms.mean, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(norm_state.var[t], rms.var, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(norm_state.count[t], rms.count, rtol=1e-6)
        scale = np.sqrt(rms.var + 1e-8)
        np.testing.assert_allclose(norm_obs[t], (raw_obs[t] - rms.mean) / scale, atol=1e-4)
        expected_final = (raw[4]["final_obs"][t] - rms.mean) / scale
        np.testing.assert_allclose(norm_info["final_obs"][t], expected_final, atol=1e-4)
    assert norm_env.observation_space(params).shape == (3,)


def test_normalize_observation_per_env_and_frozen():
    per_env = VecEnv(NormalizeObservation(PENDULUM), 2)
    _, state = per_env.reset(jax.random.key(0))
    assert state.mean.shape == (2, 3) and state.count.shape == (2,)
    frozen = NormalizeObservation(PENDULUM, update=False)
    obs, state = frozen.reset(jax.random.key(0))
    np.testing.assert_allclose(obs, PENDULUM.reset(jax.random.key(0))[0], atol=1e-4)  # (x-0)/1
    np.testing.assert_array_equal(state.mean, 0.0)


# --------------------------------------------------------------------------- actions


def test_rescale_and_clip_action():
    mcc = MountainCarContinuous()
    rescaled = RescaleAction(PENDULUM, low=0.0, high=1.0)
    clipped_rescaled = ClipAction(RescaleAction(PENDULUM))
    clipped = ClipAction(mcc)

    @jax.jit
    def run(key):
        _, p_state = PENDULUM.reset(key)
        _, m_state = mcc.reset(key)

        def reward(env, state, action):
            return env.step(key, state, jnp.array([action]))[2]

        return {
            "rescaled": reward(rescaled, p_state, 0.75),  # 0 + 0.75 * 4 - 2 = 1.0
            "rescaled_ref": reward(PENDULUM, p_state, 1.0),
            "clip_rescale": reward(clipped_rescaled, p_state, 3.0),  # clip to 1 -> 2.0
            "clip_rescale_ref": reward(PENDULUM, p_state, 2.0),
            "clip_rescale_half": reward(clipped_rescaled, p_state, -0.5),  # -> -1.0
            "clip_rescale_half_ref": reward(PENDULUM, p_state, -1.0),
            "clipped": reward(clipped, m_state, 3.0),  # MCC's cost uses the unclipped action
            "clipped_ref": reward(mcc, m_state, 1.0),
            "unclipped": reward(mcc, m_state, 3.0),
        }

    r = run(jax.random.key(0))
    for name in ("rescaled", "clip_rescale", "clip_rescale_half", "clipped"):
        np.testing.assert_allclose(r[name], r[name + "_ref"], rtol=1e-6, err_msg=name)
    np.testing.assert_allclose(r["clipped"], -0.1, rtol=1e-6)
    np.testing.assert_allclose(r["unclipped"], -0.9, rtol=1e-6)
    assert rescaled.action_space() == Box(0.0, 1.0, (1,), jnp.float32)
    assert clipped_rescaled.action_space().shape == (1,)
    with pytest.raises(ValueError, match="Box action space"):
        RescaleAction(CARTPOLE)
    with pytest.raises(ValueError, match="Box action space"):
        ClipAction(CARTPOLE)
    with pytest.raises(ValueError, match="low < high"):
        RescaleAction(PENDULUM, low=1.0, high=1.0)


# --------------------------------------------------------------------------- PartialObservation


@pytest.mark.default_emitters
def test_partial_observation_hides_cartpole_velocities():
    env = VecEnv(AutoReset(PartialObservation(CARTPOLE, cartpole_no_velocity)), 2)
    assert env.observation_space().shape == (2,)

    def action_fn(key):
        return jax.random.randint(key, (2,), 0, 2)

    run = jax.jit(lambda key: rollout(env, None, key, 30, action_fn))
    obs0, (obs, _, term, trunc, info, state) = run(jax.random.key(0))
    assert obs0.shape == (2, 2) and obs.shape == info["final_obs"].shape == (30, 2, 2)
    cart = state.env_state.env_state  # AutoResetState -> PartialObservationState -> CartPole
    np.testing.assert_array_equal(obs, np.stack([cart.x, cart.theta], axis=-1))
    assert np.any(term | trunc)  # final_obs went through obs_fn on reset steps too
    with pytest.raises(ValueError, match="callable"):
        PartialObservation(CARTPOLE, "no_velocity")


def test_partial_observation_gaussian_noise():
    std, num = 0.5, 512
    inner = PartialObservation(PENDULUM, gaussian_noise(std))
    batched_outside = PartialObservation(VecEnv(PENDULUM, num), gaussian_noise(std))

    @jax.jit
    def run(key):
        obs_a, state_a = VecEnv(inner, num).reset(key)
        obs_b, state_b = batched_outside.reset(key)
        clean_a = jax.vmap(PENDULUM.get_obs)(state_a.env_state)
        clean_b = jax.vmap(PENDULUM.get_obs)(state_b.env_state)
        return obs_a - clean_a, obs_b - clean_b

    for noise in run(jax.random.key(0)):
        noise = np.asarray(noise)
        assert noise.shape == (num, 3)
        assert abs(noise.mean()) < 0.05 and abs(noise.std() - std) < 0.05
        assert not np.allclose(noise[0], noise[1])  # independent per env


# --------------------------------------------------------------------------- composition


def test_full_stack_composes_under_jit():
    env = NormalizeObservation(
        VecEnv(
            EpisodeStatistics(
                AutoReset(
                    PartialObservation(ClipAction(RescaleAction(PENDULUM)), gaussian_noise(0.1))
                )
            ),
            3,
        )
    )
    assert env.unwrapped is PENDULUM and env.default_params == PENDULUM.default_params
    assert env.observation_space().shape == (3,) and env.action_space() == Box(
        -1.0, 1.0, (1,), jnp.float32
    )
    run = jax.jit(lambda key: rollout(env, None, key, 5, lambda k: jnp.full((3, 1), 2.0)))
    obs0, (obs, reward, term, trunc, info, _) = run(jax.random.key(0))
    assert obs0.shape == (3, 3) and obs.shape == (5, 3, 3) and reward.shape == (5, 3)
    assert set(info) == {"final_obs", "episode_return", "episode_length"}
    assert np.all(np.isfinite(obs))


# --------------------------------------------------------------------------- gymnax adapter


@flax.struct.dataclass
class _CounterState:
    count: jax.Array
    time: jax.Array


@flax.struct.dataclass
class _CounterParams:
    goal: int = 3
    max_steps_in_episode: int = 5


class _FakeGymnaxBase:
    """gymnax-style env: counts +1 (action 1) or stays (0); the goal is ``count == goal``."""

    name = "Counter"
    default_params = _CounterParams()

    def reset_env(self, key, params):
        return jnp.array([0.0]), _CounterState(jnp.int32(0), jnp.int32(0))

    def step_env(self, key, state, action, params):
        state = _CounterState(state.count + action, state.time + 1)
        done = self.is_terminal(state, params)
        return jnp.array([state.count], jnp.float32), state, 1.0, done, {"discount": 1.0 - done}

    def observation_space(self, params):
        return Box(0.0, 10.0, (1,))

    def action_space(self, params):
        return Discrete(2)


class _FakeGymnaxEnv(_FakeGymnaxBase):
    """gymnax >= 1.0: ``step_env``'s flag is the true termination; ``is_truncated`` exists."""

    def is_terminal(self, state, params):
        return state.count >= params.goal

    def is_truncated(self, state, params):
        return state.time >= params.max_steps_in_episode


class _FakeOldGymnaxEnv(_FakeGymnaxBase):
    """gymnax < 1.0: ``done`` folds in the time limit and there is no ``is_truncated``."""

    def is_terminal(self, state, params):
        return (state.count >= params.goal) | (state.time >= params.max_steps_in_episode)


@pytest.mark.parametrize("fake", [_FakeGymnaxEnv, _FakeOldGymnaxEnv])
def test_gymnax_adapter_maps_terminated_and_truncated(fake):
    env = GymnaxAdapter(fake())
    assert env.splits_truncation == (fake is _FakeGymnaxEnv)
    params = env.default_params

    def flags(actions):
        _, state = env.reset(jax.random.key(0), params)
        out = []
        for a in actions:
            _, state, reward, term, trunc, info = env.step(jax.random.key(0), state, a, params)
            assert reward.dtype == jnp.float32 and "discount" in info
            out.append((bool(term), bool(trunc)))
        return out

    assert flags([1, 1, 1])[-1] == (True, False)  # goal reached at step 3
    assert flags([0, 0, 0, 0, 0])[-1] == (False, True)  # time limit at step 5
    # goal and limit at the same step: 1.x reports the termination; < 1.0 cannot tell them
    # apart and reports truncation (documented in envs/gymnax_adapter.py)
    both = (True, False) if env.splits_truncation else (False, True)
    assert flags([0, 0, 1, 1, 1])[-1] == both
    with pytest.raises(ValueError, match="gymnax environment"):
        GymnaxAdapter(CARTPOLE)


def test_from_gymnax_without_gymnax_raises_clear_import_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnax", None)
    with pytest.raises(ImportError, match="pip install gymnax"):
        from_gymnax("CartPole-v1")


def test_from_gymnax_cartpole_matches_gymnax_step():
    gymnax = pytest.importorskip("gymnax")
    env, params = from_gymnax("CartPole-v1")
    gx_env, _ = gymnax.make("CartPole-v1")
    assert env.observation_space(params).shape == (4,) and env.action_space(params).n == 2
    _, state = env.reset(jax.random.key(0), params)
    step, gx_step = jax.jit(env.step), jax.jit(gx_env.step)
    for t in range(40):
        key = jax.random.key(t)
        obs, new, _, term, trunc, _ = step(key, state, t % 2, params)
        _, _, _, gx_term, gx_trunc, gx_info = gx_step(key, state, t % 2, params)
        np.testing.assert_allclose(obs, gx_info["final_observation"])
        assert bool(term) == bool(gx_term) and bool(trunc) == bool(gx_trunc & ~gx_term)
        state = new if not (term | trunc) else env.reset(key, params)[1]


def test_rescale_action_can_be_built_inside_jit():
    """Sweeps build trainers (and so wrappers) inside a trace: the bounds check must not
    turn a tracer into a bool. Inside and outside jit give the same step."""
    env = Pendulum()
    params = env.default_params

    def run(a):
        wrapped = RescaleAction(env)
        _, state = wrapped.reset(jax.random.key(0), params)
        return wrapped.step(jax.random.key(1), state, a[None], params)[2]

    np.testing.assert_allclose(jax.jit(run)(jnp.float32(0.5)), run(jnp.float32(0.5)), rtol=1e-6)
