"""Classic control: our JAX envs stepped side by side with Gymnasium's, plus jit/vmap checks."""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.classic_control import CartPole, CartPoleParams, CartPoleState, Pendulum
from envs.classic_control.acrobot import wrap

ENV_IDS = [
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "MountainCarContinuous-v0",
    "Pendulum-v1",
]
RTOL = ATOL = 1e-5  # float32 (ours) vs float64 (Gymnasium), from identical states


@functools.cache
def compiled(env_id: str):
    env, params = envs.make(env_id)
    return env, params, jax.jit(env.step), jax.jit(env.reset)


STATE_FIELDS = {
    "CartPole-v1": ("x", "x_dot", "theta", "theta_dot"),
    "Acrobot-v1": ("theta1", "theta2", "dtheta1", "dtheta2"),
    "MountainCar-v0": ("position", "velocity"),
    "MountainCarContinuous-v0": ("position", "velocity"),
    "Pendulum-v1": ("theta", "theta_dot"),
}


def policy(env_id: str, s: np.ndarray, rng: np.random.Generator, smart: bool):
    """Random actions, or (smart) a heuristic that reaches the other kind of episode end."""
    if env_id == "CartPole-v1":  # balance -> reaches the 500-step limit
        return int(s[2] + 0.5 * s[3] > 0) if smart else int(rng.integers(2))
    if env_id == "Acrobot-v1":  # pump energy -> reaches the goal
        return (2 if s[3] > 0 else 0) if smart else int(rng.integers(3))
    if env_id == "MountainCar-v0":
        return (2 if s[1] > 0 else 0) if smart else int(rng.integers(3))
    if env_id == "MountainCarContinuous-v0":  # |a| > 1 exercises clipping and the a^2 cost
        a = (1.2 if s[1] > 0 else -1.2) if smart else rng.uniform(-1.5, 1.5)
        return np.array([a], np.float32)
    return rng.uniform(-3.0, 3.0, (1,)).astype(np.float32)  # Pendulum: beyond max_torque


# Episodes to run (smart policy or not) and the kinds of episode end that must occur.
SCHEDULE = {
    "CartPole-v1": ((False, True), {"terminated", "truncated"}),
    "Acrobot-v1": ((False, True), {"terminated", "truncated"}),
    "MountainCar-v0": ((False, True), {"terminated", "truncated"}),
    "MountainCarContinuous-v0": ((False, True), {"terminated", "truncated"}),
    "Pendulum-v1": ((False, False), {"truncated"}),
}


def gymnasium_transitions(env_id: str):
    """Step Gymnasium (with its TimeLimit) through the SCHEDULE's episodes.

    Before every step the state is rounded to float32 and written back to
    ``env.unwrapped.state``, so our float32 env can start from exactly the same state.
    Returns per-step arrays: start state, steps taken before, action, Gymnasium's results and
    its next state.
    """
    reference = gym.make(env_id)
    rng = np.random.default_rng(0)
    smart_schedule, _ = SCHEDULE[env_id]
    rows = []
    for episode, smart in enumerate(smart_schedule):
        reference.reset(seed=episode)
        for t in range(reference.spec.max_episode_steps):
            state = np.asarray(reference.unwrapped.state, np.float32)
            reference.unwrapped.state = state.astype(np.float64)
            action = policy(env_id, state, rng, smart)
            obs, reward, term, trunc, _ = reference.step(action)
            next_state = np.asarray(reference.unwrapped.state, np.float64)
            rows.append((state, t, action, obs, reward, term, trunc, next_state))
            if term or trunc:
                break
    return [np.stack(column) for column in zip(*rows, strict=True)]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_matches_gymnasium_side_by_side(env_id):
    env, params, _, _ = compiled(env_id)
    limit = gym.spec(env_id).max_episode_steps
    assert int(params.max_steps_in_episode) == limit
    transitions = gymnasium_transitions(env_id)
    states, times, actions, ref_obs, ref_reward, ref_term, ref_trunc, ref_next = transitions
    _, template = env.reset(jax.random.key(0), params)
    fields = dict(zip(STATE_FIELDS[env_id], states.T, strict=True))
    batch = jax.vmap(lambda f, t: template.replace(**f, time=t))(fields, times.astype(np.int32))
    keys = jax.random.split(jax.random.key(1), len(times))
    obs, new, reward, term, trunc, info = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(
        keys, batch, jnp.asarray(actions), params
    )
    assert obs.dtype == jnp.float32 and reward.dtype == jnp.float32
    np.testing.assert_allclose(obs, ref_obs, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(reward, ref_reward, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(term, ref_term)
    np.testing.assert_array_equal(trunc, ref_trunc & ~ref_term)  # never both
    for field, ref in zip(STATE_FIELDS[env_id], ref_next.T, strict=True):
        np.testing.assert_allclose(getattr(new, field), ref, rtol=RTOL, atol=ATOL, err_msg=field)
    np.testing.assert_array_equal(new.time, times + 1)
    np.testing.assert_array_equal(np.asarray(trunc), ~ref_term & (times + 1 == limit))
    ends = {"terminated"} if ref_term.any() else set()
    ends |= {"truncated"} if (ref_trunc & ~ref_term).any() else set()
    assert SCHEDULE[env_id][1] <= ends, f"episodes ended by {ends}"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_match_gymnasium(env_id):
    env, params, _, _ = compiled(env_id)
    reference = gym.make(env_id).unwrapped
    obs_space, ref_obs = env.observation_space(params), reference.observation_space
    assert obs_space.shape == ref_obs.shape
    np.testing.assert_allclose(np.broadcast_to(obs_space.low, obs_space.shape), ref_obs.low)
    np.testing.assert_allclose(np.broadcast_to(obs_space.high, obs_space.shape), ref_obs.high)
    act_space, ref_act = env.action_space(params), reference.action_space
    if isinstance(ref_act, gym.spaces.Discrete):
        assert act_space.n == ref_act.n
    else:
        assert act_space.shape == ref_act.shape
        np.testing.assert_allclose(np.broadcast_to(act_space.low, act_space.shape), ref_act.low)
        np.testing.assert_allclose(np.broadcast_to(act_space.high, act_space.shape), ref_act.high)


# Gymnasium's reset distributions: uniform on [low, high] per observed state component.
RESET_BOUNDS = {
    "CartPole-v1": (("x", "x_dot", "theta", "theta_dot"), -0.05, 0.05),
    "Acrobot-v1": (("theta1", "theta2", "dtheta1", "dtheta2"), -0.1, 0.1),
    "MountainCar-v0": (("position",), -0.6, -0.4),
    "MountainCarContinuous-v0": (("position",), -0.6, -0.4),
    "Pendulum-v1": (("theta",), -math.pi, math.pi),
}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_distribution(env_id):
    env, params, _, _ = compiled(env_id)
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(
        jax.random.split(jax.random.key(0), 2000), params
    )
    assert obs.shape == (2000, *env.observation_space(params).shape)
    assert np.all(np.asarray(state.time) == 0)
    fields, low, high = RESET_BOUNDS[env_id]
    margin = 0.02 * (high - low)
    for f in fields:
        v = np.asarray(getattr(state, f))
        assert v.min() >= low and v.max() <= high
        assert v.min() < low + margin and v.max() > high - margin  # covers the whole range
    if env_id.startswith("MountainCar"):
        assert np.all(np.asarray(state.velocity) == 0.0)
    if env_id == "Pendulum-v1":
        v = np.asarray(state.theta_dot)
        assert v.min() >= -1.0 and v.max() <= 1.0 and v.min() < -0.98 and v.max() > 0.98


# Eager (op-by-op) execution compiles every primitive separately, which is slow on CPU, so the
# jit-vs-eager check runs on one discrete and one continuous env; all five are jitted elsewhere.
@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_jit_matches_no_jit(env_id):
    env, params, step, reset = compiled(env_id)
    _, state = reset(jax.random.key(3))
    key = jax.random.key(4)
    action = env.action_space(params).sample(key)
    out_jit = step(key, state, action, params)
    out_eager = env.step(key, state, action, params)
    leaves_jit, leaves_eager = jax.tree.leaves(out_jit), jax.tree.leaves(out_eager)
    assert len(leaves_jit) == len(leaves_eager)
    for a, b in zip(leaves_jit, leaves_eager, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)


# One physics constant per env whose change must change the next observation.
VARIED_FIELD = {
    "CartPole-v1": ("gravity", 20.0),
    "Acrobot-v1": ("gravity", 3.0),
    "MountainCar-v0": ("gravity", 0.005),
    "MountainCarContinuous-v0": ("gravity", 0.005),
    "Pendulum-v1": ("g", 4.0),
}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vmap_over_params(env_id):
    env, params, step, reset = compiled(env_id)
    field, value = VARIED_FIELD[env_id]
    other = params.replace(**{field: value})
    batch = jax.tree.map(lambda a, b: jnp.stack([jnp.asarray(a), jnp.asarray(b)]), params, other)
    _, state = reset(jax.random.key(0))
    key = jax.random.key(1)
    action = env.action_space(params).sample(jax.random.key(2))
    obs_b, *_ = jax.jit(jax.vmap(env.step, in_axes=(None, None, None, 0)))(
        key, state, action, batch
    )
    for i, p in enumerate((params, other)):
        np.testing.assert_allclose(obs_b[i], step(key, state, action, p)[0], rtol=1e-6, atol=1e-7)
    assert not np.allclose(obs_b[0], obs_b[1], rtol=0, atol=1e-7)


def test_time_limit_lives_in_params_and_vmaps():
    env = Pendulum()
    params = env.default_params
    batch = jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), params, params)
    batch = batch.replace(max_steps_in_episode=jnp.array([3, 5]))

    def rollout(p):
        _, state = env.reset(jax.random.key(0), p)

        def body(s, key):
            _, s, _, term, trunc, _ = env.step(key, s, jnp.zeros(1), p)
            return s, (term, trunc)

        return jax.lax.scan(body, state, jax.random.split(jax.random.key(1), 6))[1]

    term, trunc = jax.jit(jax.vmap(rollout))(batch)
    assert not np.any(term)
    np.testing.assert_array_equal(np.argmax(np.asarray(trunc), axis=1), [2, 4])  # steps 3 and 5


def test_acrobot_wrap_matches_gymnasium():
    from gymnasium.envs.classic_control.acrobot import wrap as gym_wrap

    x = np.array([-10.0, -4.0, -3.0, 0.0, 3.0, 4.0, 7.0, 10.0, 20.0], np.float32)
    expected = [gym_wrap(float(v), -math.pi, math.pi) for v in x]
    np.testing.assert_allclose(wrap(jnp.asarray(x), -math.pi, math.pi), expected, atol=2e-6)


def test_cartpole_hand_computed_step():
    env = CartPole()
    zero = jnp.zeros((), jnp.float32)
    state = CartPoleState(zero, zero, zero, zero, jnp.zeros((), jnp.int32))
    obs, new, reward, term, trunc, info = env.step(jax.random.key(0), state, 1)
    # theta = 0: temp = F / M, thetaacc = -temp / (l (4/3 - m / M)), xacc = temp - m l thetaacc / M
    temp = 10.0 / 1.1
    thetaacc = -temp / (0.5 * (4.0 / 3.0 - 0.1 / 1.1))
    xacc = temp - 0.05 * thetaacc / 1.1
    np.testing.assert_allclose(obs, [0.0, 0.02 * xacc, 0.0, 0.02 * thetaacc], rtol=1e-6)
    assert float(reward) == 1.0 and not term and not trunc and info == {}
    assert [f for f in CartPoleState.__dataclass_fields__] == [
        "x",
        "x_dot",
        "theta",
        "theta_dot",
        "time",
    ]


def test_pendulum_hand_computed_step():
    env = Pendulum()
    _, state = env.reset(jax.random.key(0))
    state = state.replace(theta=jnp.float32(0.0), theta_dot=jnp.float32(0.0))
    obs, new, reward, *_ = env.step(jax.random.key(0), state, jnp.array([5.0]))  # clipped to 2
    # reward = -(0 + 0 + 0.001 * 2^2); th_dot' = 3 / (m l^2) * u * dt = 0.3; th' = 0.3 * dt
    np.testing.assert_allclose(reward, -0.004, rtol=1e-6)
    np.testing.assert_allclose(obs, [math.cos(0.015), math.sin(0.015), 0.3], rtol=1e-6)


def test_terminated_and_truncated_never_both():
    env = CartPole()
    params = CartPoleParams(max_steps_in_episode=1)
    _, state = env.reset(jax.random.key(0))
    state = state.replace(x=jnp.float32(2.39), x_dot=jnp.float32(5.0))
    *_, term, trunc, _ = env.step(jax.random.key(0), state, 1, params)
    assert bool(term) and not bool(trunc)
    *_, term, trunc, _ = env.step(
        jax.random.key(0), state.replace(x_dot=jnp.float32(0.0)), 1, params
    )
    assert not bool(term) and bool(trunc)


def test_make_all_ids_and_unknown_name():
    for env_id in ENV_IDS:
        env, params = envs.make(env_id)
        assert isinstance(env, envs.Environment) and env.name == env_id
        assert params == env.default_params
    with pytest.raises(ValueError, match="Unknown environment"):
        envs.make("CartPole-v2")
