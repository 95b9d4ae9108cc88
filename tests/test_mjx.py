"""MJX locomotion envs: protocol, equality with brax's ``backend="mjx"`` envs, params, PPO.

MJX compiles slowly on CPU, so each env is compiled once (with XLA options for fast
compilation), in one program: a jitted rollout of ``N`` vmapped envs for ``T`` steps from
one reset, with a batch of params, and in the same program brax's reference values:

* env 0: default params, random actions  (compared with brax)
* env 1: heavier bodies, less friction, ``max_steps=2``  (physics differs; truncation)
* env 2: zero actuator gear, impossible healthy height, ``max_steps=1``, random actions
  (must move exactly like env 3; terminates at once, and is then never truncated)
* env 3: default params, zero actions  (compared with brax)

brax's reference values come from brax's own reset/step code evaluated on our physics
states (brax's physics pipeline is swapped for the recorded states, so only its
observation/reward/termination code is compiled), plus a field-by-field comparison of the
MJX models; for Ant, brax's env is also stepped for real, physics included. Everything
for one env sits in one test, so ``pytest -n 2`` never compiles an env twice; the results
are copied to NumPy once, so the checks compile nothing, and each env's model is loaded
once per process.
"""

from __future__ import annotations

import functools
import warnings
from unittest import mock

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs
from envs.mjx import MJXEnv, stack_params
from tests.jax_config import cpu_compile_options

brax_envs = pytest.importorskip("brax.envs")
from brax.base import Motion, Transform  # noqa: E402
from brax.envs.base import State as BraxState  # noqa: E402
from brax.mjx.base import State as BraxPipelineState  # noqa: E402

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning:brax"),  # brax's MJX pipeline
    pytest.mark.filterwarnings("ignore:.*(DISPLAY|GLFW)"),  # no display: GL falls back
]

NAMES = ("ant", "halfcheetah", "hopper", "walker2d", "humanoid")
REAL_BRAX = ("ant",)  # envs also compared with brax's jitted env, physics included
T = 3  # steps per rollout
N = 4  # parallel envs (see the module docstring)
ATOL = 1e-5
# Observations and rewards against brax's code: 1e-5 on the CPU. On a GPU the two programs
# fuse differently and float32 matrix products may run in TF32 (JAX's default precision
# there): Humanoid's reset observation (com-based inertia and velocities) differed by up to
# 6.4e-5 absolute, 3.2e-4 relative on an H100.
OBS_TOL = (
    {"rtol": 1e-5, "atol": ATOL} if jax.default_backend() == "cpu" else {"rtol": 1e-3, "atol": 1e-4}
)
# XLA:CPU options that cut MJX compile time about 3x for these tiny runs (slower code);
# without loop-invariant code motion (MJX's nested scans) the PPO program compiles in
# about 2/3 of the time again, the rollouts in about 5/6. On the CPU only (a GPU compiler
# rejects CPU options; there these programs compile fast enough with the defaults).
FAST_COMPILE = cpu_compile_options(
    xla_backend_optimization_level=0,
    xla_cpu_use_fusion_emitters=False,
    xla_llvm_disable_expensive_passes=True,
    xla_disable_hlo_passes="while-loop-invariant-code-motion",
)
jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE)


@functools.cache
def _env(name: str):
    """``envs.make(name)``, built once per process (every test here only reads it)."""
    return envs.make(name)


@functools.cache
def _brax_env(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return brax_envs.get_environment(name, backend="mjx")


def _param_batch(env: MJXEnv, params):
    heavy = params.replace(
        max_steps=jnp.int32(2),
        body_mass=params.body_mass * 1.5,
        geom_friction=params.geom_friction * 0.5,
    )
    limp = params.replace(max_steps=jnp.int32(1), actuator_gear=params.actuator_gear * 0.0)
    if hasattr(params, "healthy_z_range"):
        limp = limp.replace(healthy_z_range=jnp.array([10.0, 20.0]))
    return stack_params([params, heavy, limp, params])


def _rollout(env: MJXEnv, key, params, actions):
    """Reset ``N`` envs (same key, batched params) and step them with ``actions [T, N, nu]``."""
    obs0, state0 = jax.vmap(env.reset, in_axes=(None, 0))(key, params)
    step = jax.vmap(env.step, in_axes=(None, 0, 0, 0))

    def body(state, action):
        obs, state, reward, terminated, truncated, info = step(key, state, action, params)
        return state, (obs, state, reward, terminated, truncated, info)

    _, traj = jax.lax.scan(body, state0, actions)
    return obs0, state0, traj


def _to_brax(sys, data):
    """brax's pipeline state for an MJX ``data`` (as ``brax.mjx.pipeline`` builds it)."""
    x = Transform(pos=data.xpos[1:], rot=data.xquat[1:])
    cvel = Motion(vel=data.cvel[1:, 3:], ang=data.cvel[1:, :3])
    offset = Transform.create(pos=data.xpos[1:] - data.subtree_com[sys.body_rootid[1:]])
    xd = offset.vmap().do(cvel)
    return BraxPipelineState(
        q=data.qpos, qd=data.qvel, x=x, xd=xd, **{**data.__dict__, "contact": None}
    )


def _brax_reset_on(benv, key, data0):
    """brax's reset with its physics init replaced by ``data0``: (obs, q, qd it asked for)."""
    asked = {}

    def pipeline_init(q, qd, act=None, ctrl=None):
        asked.update(q=q, qd=qd)
        return _to_brax(benv.sys, data0)

    with mock.patch.object(benv, "pipeline_init", pipeline_init):
        state = benv.reset(key)
    return state.obs, asked["q"], asked["qd"]


def _brax_step_on(benv, data0, data1, action):
    """brax's step from ``data0`` whose physics returns ``data1``: (obs, reward, done, ctrl)."""
    asked = {}

    def pipeline_step(pipeline_state, ctrl):
        asked["ctrl"] = ctrl
        return _to_brax(benv.sys, data1)

    state = BraxState(_to_brax(benv.sys, data0), jnp.zeros(1), jnp.zeros(()), jnp.zeros(()), {})
    with mock.patch.object(benv, "pipeline_step", pipeline_step):
        state = benv.step(state, action)
    return state.obs, state.reward, state.done, asked["ctrl"]


def _actions(env: MJXEnv) -> jax.Array:
    nu = env.action_space().shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (T, N, nu)).astype(np.float32)
    actions[:, 3] = 0.0
    return jnp.asarray(actions)


def _tree_index(tree, *idx):
    return jax.tree.map(lambda x: x[idx], tree)


def _check_protocol(env, obs0, traj):
    obs, state, reward, terminated, truncated, info = traj
    assert env.observation_space().shape == (env.obs_size,)
    assert obs0.shape == (N, env.obs_size) and obs.shape == (T, N, env.obs_size)
    assert obs.dtype == reward.dtype == jnp.float32
    assert reward.shape == terminated.shape == truncated.shape == (T, N)
    assert terminated.dtype == truncated.dtype == jnp.bool_
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    np.testing.assert_array_equal(state.time, np.arange(1, T + 1)[:, None] * np.ones(N, int))
    assert all(v.shape == (T, N) for v in info.values()), info
    assert not np.any(terminated & truncated)


def _check_params(env, name, state0, traj):
    _, state, _, terminated, truncated, _ = traj
    qpos = state.data.qpos
    # env 1 (heavier, less friction) starts from the same state as env 0 and then drifts.
    np.testing.assert_array_equal(state0.data.qpos[1], state0.data.qpos[0])
    assert np.abs(qpos[-1, 1] - qpos[-1, 0]).max() > 1e-6, "body_mass/friction had no effect"
    # env 1: max_steps=2 -> truncated from its second step on, never terminated.
    np.testing.assert_array_equal(terminated[:, 1], False)
    np.testing.assert_array_equal(truncated[:, 1], np.arange(1, T + 1) >= 2)
    np.testing.assert_array_equal(truncated[:, 0], False)
    # env 2 (gear 0) moves exactly like env 3 (zero actions), unlike env 0 (same actions).
    np.testing.assert_allclose(qpos[:, 2], qpos[:, 3], atol=1e-6)
    assert np.abs(qpos[-1, 0] - qpos[-1, 3]).max() > 1e-4, "actions had no effect"
    if name == "halfcheetah":  # never terminates: max_steps=1 truncates every step
        np.testing.assert_array_equal(terminated, False)
        np.testing.assert_array_equal(truncated[:, 2], True)
    else:  # impossible healthy height: terminated at once, so never truncated
        np.testing.assert_array_equal(terminated[:, 2], True)
        np.testing.assert_array_equal(truncated[:, 2], False)
        np.testing.assert_array_equal(terminated[:, [0, 3]], False)


def _brax_code(benv, key, data0, data, actions):
    """brax's reset/step code on our states ``data0`` [N] and ``data`` [T, N]: reset
    ``(obs, q, qd)`` from env 0 (envs 0 and 3 share key and params) and per step
    ``(obs, reward, done, ctrl)`` [T, N]."""
    reset = _brax_reset_on(benv, key, _tree_index(data0, 0))
    prev = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b[:-1]]), data0, data)
    step = jax.vmap(jax.vmap(functools.partial(_brax_step_on, benv)))(prev, data, actions)
    return reset, step


def _check_brax_code(env, brax_code, obs0, state0, traj):
    obs, state, reward, terminated, _, _ = traj
    data = state.data
    (b_obs0, b_q, b_qd), (b_obs, b_reward, b_done, b_ctrl) = brax_code
    b_q = np.array(b_q, np.float64)
    mujoco.mj_normalizeQuat(env.mj_model, b_q)  # mjx.kinematics normalises qpos quaternions
    for e in (0, 3):  # default physics
        np.testing.assert_allclose(state0.data.qpos[e], b_q, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(state0.data.qvel[e], b_qd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(obs0[e], b_obs0, **OBS_TOL, err_msg="reset obs")
        np.testing.assert_allclose(data.ctrl[:, e], b_ctrl[:, e], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(obs[:, e], b_obs[:, e], **OBS_TOL, err_msg="obs")
        np.testing.assert_allclose(reward[:, e], b_reward[:, e], **OBS_TOL)
        np.testing.assert_array_equal(terminated[:, e], b_done[:, e] > 0)


def _brax_rollout(benv, key, actions):
    """brax's own env, physics included: reset, then ``actions [T, nu]``."""

    def body(state, action):
        state = benv.step(state, action)
        return state, (state.obs, state.reward, state.done, state.pipeline_state.q)

    return jax.lax.scan(body, benv.reset(key), actions)[1]


def _check_brax_jitted(brax_rollout, traj):
    obs, state, reward, terminated, _, _ = traj
    b_obs, b_reward, b_done, b_q = brax_rollout
    np.testing.assert_allclose(state.data.qpos[:, 0], b_q, atol=1e-4)
    np.testing.assert_allclose(obs[:, 0], b_obs, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(reward[:, 0], b_reward, rtol=1e-4, atol=1e-4)
    np.testing.assert_array_equal(terminated[:, 0], b_done > 0)


def _program(env: MJXEnv, benv, real_brax: bool, key, params, actions):
    """The one program of an env: our rollout (:func:`_rollout` on :func:`_param_batch`),
    brax's code on its states (:func:`_brax_code`) and, if ``real_brax``, brax's own
    rollout of env 0's actions (:func:`_brax_rollout`)."""
    obs0, state0, traj = _rollout(env, key, _param_batch(env, params), actions)
    brax_code = _brax_code(benv, key, state0.data, traj[1].data, actions)
    brax_rollout = _brax_rollout(benv, key, actions[:, 0]) if real_brax else None
    return (obs0, state0, traj), brax_code, brax_rollout


def _assert_same_model(env: MJXEnv, benv) -> None:
    ours, theirs = env.mjx_model, benv.sys
    for field in ours.fields():
        a, b = getattr(ours, field.name), getattr(theirs, field.name)
        if field.name == "opt":
            for opt in a.fields():
                if opt.name != "_impl":
                    x, y = getattr(a, opt.name), getattr(b, opt.name)
                    np.testing.assert_array_equal(x, y, err_msg=f"opt.{opt.name}")
        elif isinstance(a, np.ndarray | jax.Array):
            np.testing.assert_array_equal(a, b, err_msg=field.name)
    assert env.n_frames == benv._n_frames
    np.testing.assert_allclose(env.dt, benv.dt)
    np.testing.assert_array_equal(env.init_qpos, benv.sys.init_q)
    assert env.mj_model.nu == benv.action_size  # (brax's observation_size runs an eager reset)


@pytest.mark.parametrize("name", NAMES)
def test_model_and_defaults_match_brax(name):
    """Same MJCF (bodies fused as brax does), solver options, frame skip, sizes."""
    _assert_same_model(_env(name)[0], _brax_env(name))


@pytest.mark.parametrize("name", NAMES)
def test_env_rollout(name):
    """jit+vmap rollout: protocol, params (physics, truncation), brax's obs/reward/done."""
    (env, params), benv = _env(name), _brax_env(name)
    program = jit(functools.partial(_program, env, benv, name in REAL_BRAX))
    ours, brax_code, brax_rollout = jax.device_get(
        program(jax.random.key(7), params, _actions(env))
    )
    obs0, state0, traj = ours
    _check_protocol(env, obs0, traj)
    _check_params(env, name, state0, traj)
    _check_brax_code(env, brax_code, obs0, state0, traj)
    if name in REAL_BRAX:
        _check_brax_jitted(brax_rollout, traj)


def test_bad_input_raises():
    env, params = _env("hopper")
    with pytest.raises(ValueError, match="action of shape"):
        env.step(jax.random.key(0), None, jnp.zeros(4), params)
    with pytest.raises(ValueError, match="unknown arguments"):
        envs.make("ant", ctrl_cost=0.1)
    with pytest.raises(ValueError, match="max_steps"):
        envs.make("ant", max_steps=0)


def test_constructor_kwargs_become_params():
    env, params = envs.make("humanoid", ctrl_cost_weight=0.3, healthy_z_range=(0.9, 2.5))
    assert float(params.ctrl_cost_weight) == pytest.approx(0.3)
    np.testing.assert_allclose(params.healthy_z_range, [0.9, 2.5])
    assert params.body_mass.shape == (env.mj_model.nbody,)
    assert params.actuator_gear.shape == (17,) and params.max_steps == 1000
    env, params = envs.make("ant", exclude_current_positions_from_observation=False)
    assert env.obs_size == 29 and env.observation_space().shape == (29,)


def test_render_frames_or_clear_error():
    from envs.mjx import render

    env, _ = _env("hopper")
    qpos = np.stack([env.init_qpos, env.init_qpos]).astype(np.float64)
    qpos[1, 2] = 0.5  # tilt the torso
    with pytest.raises(RuntimeError, match="No OpenGL backend"):
        render.render_frames(env.xml, qpos, backends=(), in_process=False)
    try:
        frames = render.render_frames(env.xml, qpos, height=48, width=64)
    except RuntimeError as e:
        pytest.skip(f"no OpenGL on this machine: {e}")
    assert frames.shape == (2, 48, 64, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 1.0, "blank image"
    assert np.abs(frames[0].astype(int) - frames[1]).mean() > 0.5, "pose change not rendered"


@pytest.mark.slow
def test_ppo_end_to_end_on_mjx():
    """A tiny PPO run on Walker2d (episodes cut at 3 steps so some finish every update)."""
    from jaxrl.agents import ppo

    env, params = envs.make("walker2d", max_steps=3)
    config = ppo.PPOConfig(
        num_envs=2,
        unroll_length=4,
        num_minibatches=2,
        update_epochs=1,
        total_timesteps=16,
        hidden_sizes=(8,),
        normalize_observations=True,
    )
    carry, metrics = jit(ppo.make_train(config, env, params))(jax.random.key(0))
    np.testing.assert_array_equal(metrics["env_steps"], [8, 16])
    returns = np.asarray(metrics["episode_return"])
    assert np.all(np.isfinite(returns)), returns  # every env finishes an episode per update
    assert np.all((returns > 0.5) & (returns < 4.0)), returns  # ~1 alive bonus per step
    act = ppo.make_policy(config, env, params)
    action = jit(act)(carry, jnp.zeros(env.obs_size))
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
