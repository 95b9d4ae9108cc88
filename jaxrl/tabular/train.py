"""Training loops of the tabular learners: ``make_train(env, env_params, config) -> Trainer``.

Two modes, one transition function (:func:`env_step`):

* **episodes** (default): one ``Trainer`` update is one episode, run with ``lax.while_loop``
  until termination or truncation (the env's time limit or ``max_episode_steps``). Under
  ``vmap`` the loop runs until every seed's episode has ended (finished seeds are frozen by
  JAX's batching of ``while_loop``, which selects the whole carry each iteration).
* **steps** (``num_steps`` set): a continuing stream with auto-reset, ``steps_per_update``
  steps per update in a fixed-length ``lax.scan``: no idle seeds, no whole-table selects --
  the fast mode for large batches on accelerators.

Truncated steps bootstrap from the value of the state reached (``discount = gamma``); only
``terminated`` zeroes the discount. The trained tables are ``carry.tables`` (a
:class:`Tables`); ``trainer(key)`` returns a :class:`TabularResult`.

    env, params = envs.make("cliff_walking")
    trainer = make_train(env, params, TabularConfig(algorithm="q_learning", alpha=0.5))
    result = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(0), 100))
    result.episode_returns  # [100, num_episodes]
"""

from __future__ import annotations

import functools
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
from jaxrl.training import Trainer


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
    n: jax.Array  # [S, A] (control) or [S] (prediction) int32 updates of each entry so far
    model: model_based.CountModel | None  # model_based


@flax.struct.dataclass
class Stream:
    """The running episode of step mode."""

    env_state: Any
    obs: jax.Array  # [] int32 current state
    action: jax.Array  # [] int32 action to take now
    episode_return: jax.Array  # [] return so far
    episode_length: jax.Array  # [] int32 steps so far


@flax.struct.dataclass
class TabularCarry:
    tables: Tables
    key: jax.Array
    env_steps: jax.Array  # [] int32 cumulative env steps
    stream: Stream | None  # step mode only


class TabularResult(NamedTuple):
    """What ``trainer(key)`` returns (a leading ``[B]`` axis under ``vmap``)."""

    q: jax.Array  # [S, A] final action values (double Q: (Q1 + Q2) / 2; NaN for td0 / mc;
    #   -inf at actions that action_mask makes illegal)
    v: jax.Array  # [S] final state values (td0 / mc: learned; control: max_a q)
    episode_returns: jax.Array  # [E] undiscounted return of each episode (step mode: mean of
    #   the episodes finished in each update, NaN if none)
    episode_lengths: jax.Array  # [E] steps of each episode (step mode: mean per update)
    counts: jax.Array  # [S, A] (control) or [S] (prediction) number of updates of each entry
    env_steps: jax.Array  # [E] cumulative env steps after each update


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
        return Tables(q=None, q2=None, v=table((S,), k1), n=jnp.zeros((S,), jnp.int32), model=None)
    q2 = table((S, A), k2) if cfg.algorithm == "double_q_learning" else None
    model = model_based.init_model(S, A, dtype) if cfg.algorithm == "model_based" else None
    return Tables(q=table((S, A), k1), q2=q2, v=None, n=jnp.zeros((S, A), jnp.int32), model=model)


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
        alpha = jnp.where(active, step_size(cfg, tables.n[s]), 0.0)
        v = updates.td0_update(tables.v, s, tr.reward, tr.discount, tr.obs, alpha)
        return tables.replace(v=v, n=tables.n.at[s].add(inc))
    n = tables.n.at[s, a].add(inc)
    alpha = jnp.where(active, step_size(cfg, tables.n[s, a]), 0.0)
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


# --- episode mode ---------------------------------------------------------------------------


class _Episode(NamedTuple):
    tables: Tables
    env_state: Any
    s: jax.Array  # [] current state
    a: jax.Array  # [] action to take
    t: jax.Array  # [] int32 steps taken
    done: jax.Array  # [] bool
    truncated: jax.Array  # [] bool
    ret: jax.Array  # [] undiscounted return
    trace: tuple | None  # mc: (states [T], rewards [T], discounts [T])


def _keep(done: jax.Array, old: Any, new: Any) -> Any:
    """``old`` where the episode is already ``done``, else ``new`` (leaf by leaf)."""
    return jax.tree.map(lambda o, n: jnp.where(done, o, n), old, new)


def _episode_step(spec: Spec, key: jax.Array, ep: _Episode) -> _Episode:
    """One step, a no-op once the episode is done (it then waits for the rest of the batch)."""
    active = ~ep.done
    tables, env_state, tr, a_next = env_step(
        spec, ep.tables, ep.env_state, ep.s, ep.a, ep.t, jax.random.fold_in(key, ep.t), active
    )
    trace = ep.trace
    if trace is not None:
        t = jnp.minimum(ep.t, trace[0].shape[0] - 1)
        trace = tuple(
            buf.at[t].set(jnp.where(active, x, buf[t]))
            for buf, x in zip(trace, (ep.s, tr.reward, tr.discount), strict=True)
        )
    moved = (env_state, tr.obs, a_next, ep.t + 1, tr.terminated | tr.truncated, tr.truncated)
    kept = (ep.env_state, ep.s, ep.a, ep.t, ep.done, ep.truncated)
    env_state, s, a, t, done, truncated = _keep(ep.done, kept, moved)
    ret = ep.ret + jnp.where(active, tr.reward, 0.0)
    return _Episode(tables, env_state, s, a, t, done, truncated, ret, trace)


def _episode_chunk(spec: Spec, key: jax.Array, ep: _Episode) -> _Episode:
    """``episode_chunk`` steps: the loop tests for the end of the episode between chunks."""
    step = functools.partial(_episode_step, spec, key)
    return jax.lax.fori_loop(0, spec.config.episode_chunk, lambda _, e: step(e), ep, unroll=True)


def _plan(spec: Spec, tables: Tables) -> Tables:
    """``model_based``: value-iteration sweeps on the estimated model (others: unchanged)."""
    if tables.model is None:
        return tables
    q = model_based.plan(
        tables.model, tables.q, spec.gamma, spec.config.planning_sweeps, spec.legal
    )
    return tables.replace(q=q)


def _mc_learn(spec: Spec, ep: _Episode) -> Tables:
    """Constant-alpha MC on the finished episode (bootstrapping from ``v`` if truncated)."""
    states, rewards, discounts = ep.trace
    v = ep.tables.v
    bootstrap = jnp.where(ep.truncated, v[ep.s], 0.0)
    returns = updates.discounted_returns(rewards, discounts, bootstrap)
    mask = jnp.arange(states.shape[0]) < ep.t
    use = (
        updates.first_visits(states, mask, spec.num_states) if spec.config.mc_first_visit else mask
    )
    v, n = updates.mc_update(
        v, ep.tables.n, states, returns, use, functools.partial(step_size, spec.config)
    )
    return ep.tables.replace(v=v, n=n)


def run_episode(spec: Spec, carry: TabularCarry) -> tuple[TabularCarry, dict[str, jax.Array]]:
    """One training episode (the ``update`` of episode mode)."""
    key, k_reset, k_act, k_steps = jax.random.split(carry.key, 4)
    s0, env_state = spec.env.reset(k_reset, spec.env_params)
    s0 = jnp.asarray(s0, jnp.int32)
    a0 = act(spec, carry.tables, s0, jax.random.uniform(k_act))
    trace = None
    if spec.config.algorithm == "mc":
        T = spec.config.max_episode_steps
        dtype = spec.gamma.dtype
        trace = (jnp.zeros(T, jnp.int32), jnp.zeros(T, dtype), jnp.ones(T, dtype))
    false = jnp.zeros((), bool)
    ep = _Episode(
        carry.tables, env_state, s0, a0, jnp.zeros((), jnp.int32), false, false,
        jnp.zeros((), spec.gamma.dtype), trace,
    )  # fmt: skip
    ep = jax.lax.while_loop(lambda e: ~e.done, functools.partial(_episode_chunk, spec, k_steps), ep)
    tables = _mc_learn(spec, ep) if trace is not None else _plan(spec, ep.tables)
    env_steps = carry.env_steps + ep.t
    metrics = {
        "env_steps": env_steps,
        "episode_return": ep.ret,
        "episode_length": ep.t,
        "truncated": ep.truncated,
    }
    return TabularCarry(tables=tables, key=key, env_steps=env_steps, stream=None), metrics


# --- step mode ------------------------------------------------------------------------------


def _stream_body(spec: Spec, key: jax.Array, state, i):
    tables, stream, done_sum, done_ret, done_len = state
    k_step = jax.random.fold_in(key, i)
    k_reset, k_step = jax.random.split(k_step)
    tables, env_state, tr, a_next = env_step(
        spec, tables, stream.env_state, stream.obs, stream.action, stream.episode_length, k_step,
        jnp.ones((), bool),
    )  # fmt: skip
    done = tr.terminated | tr.truncated
    ret = stream.episode_return + tr.reward
    length = stream.episode_length + 1
    s0, state0 = spec.env.reset(k_reset, spec.env_params)
    if spec.config.algorithm == "sarsa":  # a_next was drawn at obs; redraw at the reset state
        a0 = act(spec, tables, s0, jax.random.uniform(jax.random.fold_in(k_reset, 1)))
        action = jnp.where(done, a0, a_next)
    else:  # a fresh action in whichever state comes next (one row read)
        s_exec = jnp.where(done, s0, tr.obs)
        action = act(spec, tables, s_exec, jax.random.uniform(jax.random.fold_in(k_reset, 1)))
    stream = Stream(
        env_state=jax.tree.map(lambda x0, x: jnp.where(done, x0, x), state0, env_state),
        obs=jnp.where(done, s0, tr.obs),
        action=action,
        episode_return=jnp.where(done, 0.0, ret),
        episode_length=jnp.where(done, 0, length),
    )
    done_f = done.astype(ret.dtype)
    return (tables, stream, done_sum + done_f, done_ret + done_f * ret, done_len + done_f * length)


def init_stream(spec: Spec, tables: Tables, key: jax.Array) -> Stream:
    k_reset, k_act = jax.random.split(key)
    s0, env_state = spec.env.reset(k_reset, spec.env_params)
    dtype = spec.gamma.dtype
    return Stream(
        env_state=env_state,
        obs=jnp.asarray(s0, jnp.int32),
        action=act(spec, tables, s0, jax.random.uniform(k_act)),
        episode_return=jnp.zeros((), dtype),
        episode_length=jnp.zeros((), jnp.int32),
    )


def run_steps(spec: Spec, carry: TabularCarry) -> tuple[TabularCarry, dict[str, jax.Array]]:
    """``steps_per_update`` steps of the continuing stream (the ``update`` of step mode)."""
    key, k_steps = jax.random.split(carry.key)
    zero = jnp.zeros((), spec.gamma.dtype)
    body = functools.partial(_stream_body, spec, k_steps)
    state = (carry.tables, carry.stream, zero, zero, zero)
    state, _ = jax.lax.scan(
        lambda st, i: (body(st, i), None),
        state,
        jnp.arange(spec.config.steps_per_update),
        unroll=spec.config.scan_unroll,
    )
    tables, stream, count, ret_sum, len_sum = state
    tables = _plan(spec, tables)
    env_steps = carry.env_steps + spec.config.steps_per_update
    nan = jnp.full((), jnp.nan, zero.dtype)
    metrics = {
        "env_steps": env_steps,
        "episode_return": jnp.where(count > 0, ret_sum / jnp.maximum(count, 1), nan),
        "episode_length": jnp.where(count > 0, len_sum / jnp.maximum(count, 1), nan),
        "episodes": count,
    }
    return TabularCarry(tables=tables, key=key, env_steps=env_steps, stream=stream), metrics


# --- the Trainer ----------------------------------------------------------------------------


def init(spec: Spec, key: jax.Array) -> TabularCarry:
    key, k_tables, k_stream = jax.random.split(key, 3)
    tables = init_tables(spec, k_tables)
    stream = init_stream(spec, tables, k_stream) if spec.config.num_steps is not None else None
    return TabularCarry(tables=tables, key=key, env_steps=jnp.zeros((), jnp.int32), stream=stream)


def finalize(spec: Spec, carry: TabularCarry, metrics: dict[str, jax.Array]) -> TabularResult:
    t = carry.tables
    if spec.config.is_prediction:
        q = jnp.full((spec.num_states, spec.num_actions), jnp.nan, t.v.dtype)
        v = t.v
    else:
        q = t.q if t.q2 is None else 0.5 * (t.q + t.q2)
        if spec.legal is not None:
            q = jnp.where(spec.legal, q, -jnp.inf)
        v = jnp.max(q, axis=-1)
    return TabularResult(
        q=q,
        v=v,
        episode_returns=metrics["episode_return"],
        episode_lengths=metrics["episode_length"],
        counts=t.n,
        env_steps=metrics["env_steps"],
    )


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
        raise ValueError(f"config must be a TabularConfig, got {type(config).__name__}")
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


def make_train(env: Environment, env_params: Any, config: TabularConfig) -> Trainer:
    """The training run of ``config`` on ``env`` as a :class:`~jaxrl.training.Trainer`.

    ``trainer(key) -> TabularResult``; ``jax.jit(jax.vmap(trainer))(keys)`` trains a batch of
    seeds; numeric config fields may be tracers (sweeps). Raises ``ValueError`` for envs
    without discrete spaces, a prediction policy of the wrong shape, or ``gamma=None`` on an
    env whose params carry no MDP.
    """
    spec = make_spec(env, env_params, config)
    update = run_episode if config.num_steps is None else run_steps
    return Trainer(
        init=functools.partial(init, spec),
        update=functools.partial(update, spec),
        num_updates=config.num_updates,
        finalize=functools.partial(finalize, spec),
    )


__all__ = [
    "Spec",
    "Stream",
    "TabularCarry",
    "TabularResult",
    "Tables",
    "Transition",
    "act",
    "env_step",
    "init_tables",
    "learn",
    "make_spec",
    "make_train",
    "q_row",
    "run_episode",
    "run_steps",
    "step_size",
]
