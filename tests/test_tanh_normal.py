"""PPO's ``policy_distribution="tanh_normal"``: brax's NormalTanhDistribution, its head, the
rollout's pre-tanh actions, PPO training, the config checks, and the learning check."""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.wrappers import RescaleAction
from jaxrl.agents import on_policy as ro
from jaxrl.agents import ppo
from jaxrl.evaluate import evaluate
from jaxrl.nets import SoftplusTanhNormal, TanhNormalPolicy, policy_for
from jaxrl.nets.layers import torso_for
from jaxrl.running_stats import normalize

PENDULUM, PENDULUM_PARAMS = envs.make("Pendulum-v1")
UNIT_PENDULUM = RescaleAction(PENDULUM)  # torque in [-2, 2] reached from actions in [-1, 1]
CARTPOLE, CARTPOLE_PARAMS = envs.make("CartPole-v1")
# hidden_sizes (8,): one small layer, a smaller program to compile than the default (64, 64).
TINY = dict(
    num_envs=4,
    unroll_length=16,
    num_minibatches=2,
    update_epochs=2,
    total_timesteps=128,
    hidden_sizes=(8,),
)

LOC = np.array([[0.3, -1.2, 2.0], [0.0, 0.5, -0.7]], np.float32)  # [B=2, d=3]
RAW = np.array([[0.0, -2.0, 1.5], [-5.0, 0.4, 0.1]], np.float32)
U = np.array([[0.1, -2.5, 3.0], [0.01, 1.0, -12.0]], np.float32)


def _np_scale(raw):
    return np.log1p(np.exp(raw.astype(np.float64))) + 0.001  # softplus + brax's min_std


def _np_log_prob(loc, raw, u):
    """Independent float64 formula: log N(u; loc, scale) - sum log(1 - tanh(u)^2)."""
    scale, u = _np_scale(raw), u.astype(np.float64)
    log_n = -0.5 * ((u - loc) / scale) ** 2 - np.log(scale) - 0.5 * np.log(2 * np.pi)
    log_det = 2.0 * (np.log(2.0) - u - np.logaddexp(0.0, -2.0 * u))  # log(1 - tanh^2)
    return np.sum(log_n - log_det, axis=-1)


def test_log_prob_mode_postprocess_match_formula():
    dist = SoftplusTanhNormal(jnp.asarray(LOC), jnp.asarray(RAW))
    for fn in (lambda d, u: d.log_prob(u), jax.jit(lambda d, u: d.log_prob(u))):
        np.testing.assert_allclose(fn(dist, U), _np_log_prob(LOC, RAW, U), rtol=1e-5)
    assert np.all(np.isfinite(dist.log_prob(jnp.full((2, 3), 30.0))))  # saturated tanh
    np.testing.assert_allclose(dist.mode(), np.tanh(LOC), rtol=1e-6)
    np.testing.assert_allclose(dist.postprocess(U), np.tanh(U), rtol=1e-6)
    u, logp = dist.sample_and_log_prob(jax.random.key(0))
    np.testing.assert_array_equal(u, dist.sample(jax.random.key(0)))
    np.testing.assert_allclose(logp, _np_log_prob(LOC, RAW, np.asarray(u)), rtol=1e-5)


def test_entropy_is_gaussian_entropy_plus_log_det_at_one_sample():
    dist = SoftplusTanhNormal(jnp.asarray(LOC), jnp.asarray(RAW))
    key = jax.random.key(3)
    u = np.asarray(dist.sample(key), np.float64)
    gauss = np.sum(0.5 * (1 + np.log(2 * np.pi)) + np.log(_np_scale(RAW)), axis=-1)
    log_det = np.sum(np.log(1 - np.tanh(u) ** 2), axis=-1)
    np.testing.assert_allclose(dist.entropy(key), gauss + log_det, rtol=1e-5)
    assert not np.allclose(dist.entropy(key), dist.entropy(jax.random.key(4)))


def test_entropy_estimate_is_unbiased_for_the_squashed_entropy():
    """Mean over many keys ~ -E[log p_a(tanh u)] by quadrature over u (1-D)."""
    loc, raw = 0.8, 0.3
    scale = float(_np_scale(np.array(raw)))
    grid = np.linspace(loc - 10 * scale, loc + 10 * scale, 200_001)
    pdf = np.exp(-0.5 * ((grid - loc) / scale) ** 2) / (scale * math.sqrt(2 * math.pi))
    log_pa = np.log(pdf) - np.log(1 - np.tanh(grid) ** 2)  # density of a = tanh(u)
    exact = -np.trapezoid(pdf * log_pa, grid)
    dist = SoftplusTanhNormal(jnp.full((1,), loc), jnp.full((1,), raw))
    keys = jax.random.split(jax.random.key(0), 20_000)
    estimate = jnp.mean(jax.vmap(dist.entropy)(keys))
    assert abs(float(estimate) - exact) < 0.01, (float(estimate), exact)


def test_matches_brax_normal_tanh_distribution():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        distribution = pytest.importorskip("brax.training.distribution")
    brax_dist = distribution.NormalTanhDistribution(event_size=3)
    logits = jnp.concatenate([jnp.asarray(LOC), jnp.asarray(RAW)], axis=-1)  # [B, 2d]
    ours = SoftplusTanhNormal(jnp.asarray(LOC), jnp.asarray(RAW))
    key = jax.random.key(7)
    np.testing.assert_allclose(ours.log_prob(U), brax_dist.log_prob(logits, U), rtol=1e-5)
    np.testing.assert_allclose(ours.entropy(key), brax_dist.entropy(logits, key), rtol=1e-5)
    np.testing.assert_allclose(ours.mode(), brax_dist.mode(logits), rtol=1e-6)
    np.testing.assert_allclose(
        ours.sample(key), brax_dist.sample_no_postprocessing(logits, key), rtol=1e-5
    )
    np.testing.assert_allclose(
        ours.postprocess(ours.sample(key)), brax_dist.sample(logits, key), rtol=1e-5
    )


def test_head_shapes_initial_scale_and_sampled_actions_in_open_interval():
    head = TanhNormalPolicy(torso_for((3,), (32, 32), "tanh"), action_dim=2)

    @jax.jit  # one program (eager flax init/apply compiles every op on its own)
    def init_and_sample(key):
        obs = jax.random.normal(key, (64, 3))
        params = head.init(jax.random.key(1), obs)
        dist = head.apply(params, obs)
        return params, dist, dist.base.log_std, dist.postprocess(dist.sample(jax.random.key(2)))

    params, dist, log_std, actions = init_and_sample(jax.random.key(0))
    assert params["params"]["Dense_0"]["kernel"].shape == (32, 4)
    assert dist.loc.shape == dist.raw_scale.shape == (64, 2)
    scale = np.exp(np.asarray(log_std))
    np.testing.assert_allclose(scale, math.log(2.0) + 0.001, atol=0.02)  # softplus(~0)
    assert actions.shape == (64, 2) and np.all(np.abs(np.asarray(actions)) < 1.0)
    box = PENDULUM.action_space(PENDULUM_PARAMS)
    assert isinstance(policy_for(box, (3,), (8,), distribution="tanh_normal"), TanhNormalPolicy)


def test_rollout_stores_the_sample_and_steps_the_env_with_its_postprocess():
    vec_env = ro.make_vec_env(PENDULUM, 3)

    def act(value):
        return lambda key, obs: (jnp.full((obs.shape[0], 1), value), jnp.zeros(obs.shape[0]))

    @jax.jit  # the three rollouts in one program
    def rollouts(key):
        env_state, obs = ro.reset(jax.random.key(0), vec_env, PENDULUM_PARAMS)
        start = (vec_env, PENDULUM_PARAMS, env_state, obs)
        raw = ro.rollout(key, *start, act(3.0), 5, jnp.tanh)[2]
        squashed = ro.rollout(key, *start, act(np.tanh(3.0)), 5)[2]
        unclipped = ro.rollout(key, *start, act(3.0), 5)[2]
        return raw, squashed, unclipped

    raw, squashed, unclipped = rollouts(jax.random.key(1))
    np.testing.assert_array_equal(raw.action, 3.0)
    np.testing.assert_allclose(raw.reward, squashed.reward, rtol=1e-6)
    np.testing.assert_allclose(raw.final_obs, squashed.final_obs, rtol=1e-6)
    assert not np.allclose(raw.reward, unclipped.reward)  # tanh(3) != the clip at 2


@pytest.fixture(scope="module")
def pendulum_run():
    """The learning run, compiled once for both tests below: 100k steps of PPO with the
    tanh-normal policy on Pendulum rescaled to actions in [-1, 1], the greedy evaluation (16
    episodes), and the trained policy acting on 32 observations, greedy and sampled.

    LLVM -O1 (the suite compiles at -O0) for this one long run: it runs ~2.5x faster for ~1.3x
    the compile time."""
    config = ppo.PPOConfig(
        num_envs=16,
        unroll_length=64,
        num_minibatches=4,
        update_epochs=10,
        learning_rate=3e-3,
        gamma=0.95,
        ent_coef=0.0,
        reward_scaling=0.1,
        normalize_observations=True,
        total_timesteps=100_000,
        policy_distribution="tanh_normal",
    )
    trainer = ppo.make_train(config, UNIT_PENDULUM, PENDULUM_PARAMS)
    act = ppo.make_policy(config, UNIT_PENDULUM, PENDULUM_PARAMS)
    network = ro.build_actor_critic(config, *_spaces())

    def train_evaluate_and_act(key):
        carry, metrics = trainer(key)
        greedy = evaluate(lambda o, k: act(carry, o), UNIT_PENDULUM, PENDULUM_PARAMS, key, 16, 200)
        obs = jax.random.uniform(jax.random.key(1), (32, 3), minval=-1.0, maxval=1.0)
        normalized = normalize(carry.obs_stats, obs)  # the carry's observation statistics
        loc = network.apply(carry.params, normalized, method=lambda m, o: m.policy(o)).loc
        acted = act(carry, obs), loc, act(carry, obs, jax.random.key(2))
        return jnp.mean(greedy.returns), carry, metrics, acted

    fast_run = jax.jit(
        train_evaluate_and_act, compiler_options={"xla_backend_optimization_level": 1}
    )
    return config, fast_run(jax.random.key(0))


def test_ppo_tanh_normal_trains_and_acts_within_bounds(pendulum_run):
    config, (_, carry, metrics, (greedy, loc, sampled)) = pendulum_run
    leaves = jax.tree.leaves(carry.params)
    assert all(np.all(np.isfinite(x)) for x in leaves)
    policy_kernel = carry.params["params"]["policy"]["Dense_0"]["kernel"]
    assert policy_kernel.shape == (64, 2)  # loc and raw scale of the 1-D action
    assert metrics["entropy"].shape == (config.num_updates,)
    assert np.all(np.isfinite(metrics["policy_loss"]))
    np.testing.assert_allclose(greedy, np.tanh(loc), rtol=1e-6)
    assert greedy.shape == sampled.shape == (32, 1)
    assert np.all(np.abs(np.asarray(sampled)) <= 1.0) and not np.allclose(sampled, greedy)


def _spaces():
    return PENDULUM.observation_space(PENDULUM_PARAMS), PENDULUM.action_space(PENDULUM_PARAMS)


def test_tanh_normal_loss_uses_the_key_and_the_gaussian_loss_ignores_it():
    obs = jax.random.normal(jax.random.key(0), (8, 3))
    batch = ro.Batch(
        obs, jnp.full((8, 1), 0.3), jnp.zeros(8), jnp.zeros(8), jnp.ones(8), jnp.ones(8)
    )
    keys = jax.random.key(1), jax.random.key(2)
    dists = ("gaussian", "tanh_normal")

    @jax.jit  # both policies' losses at both keys in one program
    def losses():
        out = {}
        for dist in dists:
            config = ppo.PPOConfig(policy_distribution=dist, **TINY)
            network = ro.build_actor_critic(config, *_spaces())
            params = network.init(jax.random.key(3), obs[0])
            out[dist] = [ppo.ppo_loss(params, network, batch, config, k)[0] for k in keys]
        return out

    out = losses()
    for dist, same in zip(dists, (True, False), strict=True):
        first, second = out[dist]
        assert bool(first == second) is same, dist


def test_gaussian_default_unchanged():
    """Omitting the field is the Gaussian policy: the same training program (identical jaxprs,
    hence identical parameters from any key; traced, not compiled), and the state-independent
    ``log_std`` parameter is still there."""
    programs = [
        jax.make_jaxpr(
            ppo.make_train(ppo.PPOConfig(**TINY, **extra), PENDULUM, PENDULUM_PARAMS),
            return_shape=True,
        )(jax.random.key(5))
        for extra in ({}, {"policy_distribution": "gaussian"})
    ]
    (default, shapes), (gaussian, _) = programs
    assert str(default) == str(gaussian)
    assert shapes[0].params["params"]["policy"]["log_std"].shape == (1,)


def test_config_errors():
    with pytest.raises(ValueError, match="policy_distribution"):
        ppo.PPOConfig(policy_distribution="beta")
    with pytest.raises(ValueError, match="init_log_std"):
        ppo.PPOConfig(policy_distribution="tanh_normal", init_log_std=-0.5)
    config = ppo.PPOConfig(policy_distribution="tanh_normal", **TINY)
    with pytest.raises(ValueError, match="policy_distribution"):
        ppo.make_train(config, CARTPOLE, CARTPOLE_PARAMS)  # discrete: rejected before tracing
    with pytest.raises(ValueError, match="distribution"):
        policy_for(CARTPOLE.action_space(CARTPOLE_PARAMS), (4,), distribution="tanh_normal")
    with pytest.raises(ValueError, match="distribution"):
        policy_for(PENDULUM.action_space(PENDULUM_PARAMS), (3,), distribution="beta")
    with pytest.raises(ValueError, match="RescaleAction"):
        ppo.make_train(config, PENDULUM, PENDULUM_PARAMS)  # torque in [-2, 2]: not silently capped


def test_brax_settings_use_tanh_normal_and_keep_it_out_of_brax_kwargs():
    from experiments.mjx.configs import ppo_settings

    settings = ppo_settings("ant")
    assert settings.ppo_config().policy_distribution == "tanh_normal"
    assert "policy_distribution" not in settings.brax_kwargs()
    assert settings.ppo_config(policy_distribution="gaussian").policy_distribution == "gaussian"


def test_ppo_tanh_normal_learns_pendulum(pendulum_run):
    """100k steps: the greedy return rises far above a random or zero-torque policy's
    (about -1170 and -1140 on these 16 episodes), on Pendulum rescaled to actions in [-1, 1]
    (greedy return -172, -159 and -162 at keys 0, 1 and 2)."""
    _, (greedy_return, *_) = pendulum_run
    greedy_return = float(greedy_return)
    assert greedy_return > -800.0, greedy_return
