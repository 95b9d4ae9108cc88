"""Building blocks shared by the tabular training loops: the run's constants (:class:`Spec`),
the learned tables (:class:`Tables`), behaviour, step sizes, and one learning transition
(:func:`env_step` = env step + :func:`learn`)."""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from envs.core import Environment
from envs.spaces import Discrete
from jaxrl.tabular import model_based, updates
from jaxrl.tabular.config import TabularConfig
from jaxrl.tabular.policies import behaviour_probs, sample_action


class Spec(NamedTuple):
    """Everything fixed during a run (closed over by ``init`` / ``update`` / ``finalize``)."""

    env: Environment
    env_params: Any
    config: TabularConfig
    num_states: int
    num_actions: int
    gamma: jax.Array  # [] discount
    policy: jax.Array | None  # [S, A] evaluated policy (td0, mc)
    legal: jax.Array | None  # [S, A] bool legal actions (None: all)

    def legal_at(self, s: jax.Array) -> jax.Array | None:
        return None if self.legal is None else self.legal[s]


@flax.struct.dataclass
class Tables:
    """What a learner learns. Unused fields are ``None``."""

    q: jax.Array | None  # [S, A] action values (Q1 of double Q-learning)
    q2: jax.Array | None  # [S, A] Q2 of double Q-learning
    v: jax.Array | None  # [S] state values (td0, mc)
    n: jax.Array | None  # [S, A] (control) or [S] (prediction) int32 updates of each entry
    #   so far (None unless config.tracks_counts)
    model: model_based.CountModel | None  # model_based


class Transition(NamedTuple):
    obs: jax.Array  # [] s_t, the state reached
    reward: jax.Array  # [] r_t
    terminated: jax.Array  # [] bool
    truncated: jax.Array  # [] bool (env time limit or max_episode_steps)
    discount: jax.Array  # [] gamma (1 - terminated)


# --- building blocks ------------------------------------------------------------------------


def init_tables(spec: Spec, key: jax.Array) -> Tables:
    """Initial tables per ``config.q_init`` (zeros, a constant, or ``U(-scale, scale)``)."""
    cfg, S, A = spec.config, spec.num_states, spec.num_actions
    dtype = jnp.result_type(float)

    def table(shape, k):
        if cfg.q_init == "zeros":
            return jnp.zeros(shape, dtype)
        if cfg.q_init == "constant":
            return jnp.full(shape, cfg.q_init_value, dtype)
        return jax.random.uniform(k, shape, dtype, -1.0, 1.0) * cfg.q_init_scale

    k1, k2 = jax.random.split(key)
    if cfg.is_prediction:
        n = jnp.zeros((S,), jnp.int32) if cfg.tracks_counts else None
        return Tables(q=None, q2=None, v=table((S,), k1), n=n, model=None)
    q2 = table((S, A), k2) if cfg.algorithm == "double_q_learning" else None
    model = model_based.init_model(S, A, dtype) if cfg.algorithm == "model_based" else None
    n = jnp.zeros((S, A), jnp.int32) if cfg.tracks_counts else None
    return Tables(q=table((S, A), k1), q2=q2, v=None, n=n, model=model)


def q_row(tables: Tables, s: jax.Array) -> jax.Array:
    """The behaviour values ``[A]`` at ``s`` (double Q-learning: ``(Q1 + Q2) / 2``)."""
    if tables.q2 is None:
        return tables.q[s]
    return 0.5 * (tables.q[s] + tables.q2[s])


def act(spec: Spec, tables: Tables, s: jax.Array, u: jax.Array) -> jax.Array:
    """Behaviour action at ``s`` from the uniform ``u``: the evaluated policy for prediction,
    else epsilon-greedy / Boltzmann on :func:`q_row`."""
    if spec.config.is_prediction:
        probs = spec.policy[s]
    else:
        cfg = spec.config
        probs = behaviour_probs(q_row(tables, s), cfg.epsilon, cfg.temperature, spec.legal_at(s))
    return sample_action(probs, u)


def step_size(config: TabularConfig, n: jax.Array) -> jax.Array:
    """``alpha`` (constant) or ``alpha_c / (alpha_c + n)`` (``n`` = earlier updates)."""
    if config.alpha_schedule == "constant":
        return jnp.asarray(config.alpha, jnp.result_type(float))
    return config.alpha_c / (config.alpha_c + n)


def _count(tables: Tables, index: tuple) -> jax.Array | None:
    return None if tables.n is None else tables.n[index]


def _counted(tables: Tables, index: tuple, inc: jax.Array) -> jax.Array | None:
    return None if tables.n is None else tables.n.at[index].add(inc)


def learn(
    spec: Spec,
    tables: Tables,
    s: jax.Array,
    a: jax.Array,
    tr: Transition,
    a_next: jax.Array,
    u_coin: jax.Array,
    active: jax.Array,
) -> Tables:
    """Apply the configured update rule to the transition ``(s, a) -> tr``.

    ``a_next`` is SARSA's next action (chosen before this update); ``u_coin`` the uniform
    number of double Q-learning's coin. Where ``active`` is false nothing changes (the step
    size is 0), which is how finished episodes sit out the rest of a batch's episode loop.
    ``mc`` learns at episode end (see :func:`run_episode`).
    """
    cfg = spec.config
    alg = cfg.algorithm
    if alg == "mc":
        return tables
    inc = active.astype(jnp.int32)
    if alg == "td0":
        alpha = jnp.where(active, step_size(cfg, _count(tables, (s,))), 0.0)
        v = updates.td0_update(tables.v, s, tr.reward, tr.discount, tr.obs, alpha)
        return tables.replace(v=v, n=_counted(tables, (s,), inc))
    n = _counted(tables, (s, a), inc)
    alpha = jnp.where(active, step_size(cfg, _count(tables, (s, a))), 0.0)
    q = tables.q
    args = (s, a, tr.reward, tr.discount, tr.obs)
    legal_t = spec.legal_at(tr.obs)
    if alg == "sarsa":
        return tables.replace(q=updates.sarsa_update(q, *args, a_next, alpha), n=n)
    if alg == "q_learning":
        return tables.replace(q=updates.q_learning_update(q, *args, alpha, legal_t), n=n)
    if alg == "expected_sarsa":
        probs = behaviour_probs(q[tr.obs], cfg.epsilon, cfg.temperature, legal_t)
        return tables.replace(q=updates.expected_sarsa_update(q, *args, probs, alpha), n=n)
    if alg == "double_q_learning":
        coin = u_coin < 0.5
        q1, q2 = updates.double_q_learning_update(q, tables.q2, *args, alpha, coin, legal_t)
        return tables.replace(q=q1, q2=q2, n=n)
    if alg == "model_based":
        model = model_based.update_model(
            tables.model, s, a, tr.reward, tr.terminated, tr.obs, active
        )
        q = model_based.backup_pair(model, q, s, a, spec.gamma, active, spec.legal)
        return tables.replace(q=q, n=n, model=model)
    raise AssertionError(alg)  # unreachable: the config validates the name


def env_step(
    spec: Spec,
    tables: Tables,
    env_state: Any,
    s: jax.Array,
    a: jax.Array,
    t: jax.Array,
    key: jax.Array,
    active: jax.Array,
) -> tuple[Tables, Any, Transition, jax.Array]:
    """Take ``a`` in ``s`` (step ``t`` of the episode) and learn from it (if ``active``).

    Returns ``(tables, env_state, transition, a_next)``: ``a_next`` is the action to take in
    the state reached (SARSA: chosen before the update, as in its target; otherwise chosen
    from the updated tables).
    """
    k_env, k_u = jax.random.split(key)
    u = jax.random.uniform(k_u, (2,))
    obs, env_state, reward, terminated, truncated, _ = spec.env.step(
        k_env, env_state, a, spec.env_params
    )
    terminated = jnp.asarray(terminated, bool)
    truncated = (truncated | (t + 1 >= spec.config.max_episode_steps)) & ~terminated
    discount = spec.gamma * (1.0 - terminated.astype(spec.gamma.dtype))
    tr = Transition(jnp.asarray(obs, jnp.int32), reward, terminated, truncated, discount)
    sarsa = spec.config.algorithm == "sarsa"
    a_next = act(spec, tables, tr.obs, u[0]) if sarsa else None
    tables = learn(spec, tables, s, a, tr, a_next, u[1], active)
    if not sarsa:
        a_next = act(spec, tables, tr.obs, u[0])
    return tables, env_state, tr, a_next


def plan_tables(spec: Spec, tables: Tables) -> Tables:
    """``model_based``: value-iteration sweeps on the estimated model (others: unchanged)."""
    if tables.model is None:
        return tables
    q = model_based.plan(
        tables.model, tables.q, spec.gamma, spec.config.planning_sweeps, spec.legal
    )
    return tables.replace(q=q)


def _discrete_size(space: Any, what: str) -> int:
    if not isinstance(space, Discrete):
        raise ValueError(f"jaxrl.tabular needs a Discrete {what} space, got {space!r}")
    return int(space.n)


def _policy_matrix(config: TabularConfig, S: int, A: int, dtype) -> jax.Array:
    if config.policy is None:
        return jnp.full((S, A), 1.0 / A, dtype)
    p = np.asarray(config.policy)
    if np.issubdtype(p.dtype, np.integer):
        if p.shape != (S,) or (p >= A).any():
            raise ValueError(
                f"TD policy: integer policy must have shape [S]=({S},) with actions < {A}, got "
                f"shape {p.shape}"
            )
        return jax.nn.one_hot(p, A, dtype=dtype)
    if p.shape != (S, A):
        raise ValueError(f"TD policy must have shape [S, A]=({S}, {A}), got {p.shape}")
    return jnp.asarray(p, dtype)


def make_spec(env: Environment, env_params: Any, config: TabularConfig) -> Spec:
    """Check the env and config against each other and gather the run's constants."""
    if not isinstance(config, TabularConfig):
        raise ValueError(
            f"config must be a TabularConfig, got {type(config).__name__} (the argument order "
            "is make_train(config, env, env_params))"
        )
    if env_params is None:
        env_params = env.default_params
    S = _discrete_size(env.observation_space(env_params), "observation")
    A = _discrete_size(env.action_space(env_params), "action")
    dtype = jnp.result_type(float)
    if config.gamma is None:
        model = getattr(env_params, "model", None)
        if getattr(model, "gamma", None) is None:
            raise ValueError(
                "gamma=None takes the discount from env_params.model.gamma (a TabularEnv); "
                f"{type(env_params).__name__} has none, so set TabularConfig.gamma"
            )
        gamma = jnp.asarray(model.gamma, dtype)
    else:
        gamma = jnp.asarray(config.gamma, dtype)
    policy = _policy_matrix(config, S, A, dtype) if config.is_prediction else None
    legal = None
    if config.action_mask is not None:
        if config.action_mask.shape != (S, A):
            raise ValueError(
                f"action_mask must have shape [S, A]=({S}, {A}), got {config.action_mask.shape}"
            )
        legal = jnp.asarray(config.action_mask)
    return Spec(env, env_params, config, S, A, gamma, policy, legal)


__all__ = [
    "Spec",
    "Tables",
    "Transition",
    "act",
    "env_step",
    "init_tables",
    "learn",
    "make_spec",
    "plan_tables",
    "q_row",
    "step_size",
]
