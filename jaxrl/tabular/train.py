"""Training loops of the tabular learners: ``make_train(config, env, env_params) -> Trainer``.

Two modes, one transition function (:func:`jaxrl.tabular.learner.env_step`):

* **episodes** (default): one ``Trainer`` update is one episode, run with ``lax.while_loop``
  (``episode_chunk`` steps per iteration) until termination or truncation (the env's time
  limit or ``max_episode_steps``). Under ``vmap`` the loop runs until every seed's episode
  has ended: finished seeds sit out as no-ops, and JAX's batching of ``while_loop`` selects
  the whole carry each iteration. So a batch costs the sum over episodes of its *longest*
  episode: keep very different configurations in separate sweep chunks.
* **steps** (``num_steps`` or ``total_timesteps`` set): a continuing stream with auto-reset,
  ``steps_per_update`` steps per update in a fixed-length ``lax.scan``: no idle seeds, no
  whole-table selects -- the fast mode for large batches on accelerators.

Truncated steps bootstrap from the value of the state reached (``discount = gamma``); only
``terminated`` zeroes the discount. The trained tables are ``carry.tables`` (a
:class:`Tables`, also ``trainer.params(carry)``); ``trainer(key)`` returns a
:class:`TabularResult`; :func:`make_policy` acts greedily (or with the behaviour policy) on
any of them.

    env, params = envs.make("cliff_walking")
    trainer = make_train(TabularConfig(algorithm="q_learning", alpha=0.5), env, params)
    result = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(0), 100))
    result.episode_returns  # [100, num_episodes]
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment
from jaxrl.algorithms import Act, acting_params
from jaxrl.returns import discounted_sum
from jaxrl.tabular import updates
from jaxrl.tabular.config import TabularConfig
from jaxrl.tabular.learner import (
    Spec,
    Tables,
    act,
    env_step,
    init_tables,
    make_spec,
    plan_tables,
    step_size,
)
from jaxrl.tabular.policies import behaviour_probs, sample_action
from jaxrl.training import Metrics, Program, Trainer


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
    counts: jax.Array | None  # [S, A] (control) or [S] (prediction) number of updates of each
    #   entry (None when config.count_visits is off and nothing needs the counts)
    env_steps: jax.Array  # [E] cumulative env steps after each update


# --- episode mode ---------------------------------------------------------------------------


class _Trace(NamedTuple):
    """Monte Carlo's record of the running episode (padded to ``max_episode_steps``)."""

    states: jax.Array  # [T] int32 s_t
    rewards: jax.Array  # [T] r_{t+1}
    discounts: jax.Array  # [T] gamma (1 - terminated); 1 on padding steps


class _Episode(NamedTuple):
    tables: Tables
    env_state: Any
    s: jax.Array  # [] current state
    a: jax.Array  # [] action to take
    t: jax.Array  # [] int32 steps taken
    done: jax.Array  # [] bool
    truncated: jax.Array  # [] bool
    ret: jax.Array  # [] undiscounted return
    trace: _Trace | None  # mc only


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
        t = jnp.minimum(ep.t, trace.states.shape[0] - 1)
        trace = _Trace(
            *(
                buf.at[t].set(jnp.where(active, x, buf[t]))
                for buf, x in zip(trace, (ep.s, tr.reward, tr.discount), strict=True)
            )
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


def _mc_learn(spec: Spec, ep: _Episode) -> Tables:
    """Constant-alpha MC on the finished episode (bootstrapping from ``v`` if truncated)."""
    states, rewards, discounts = ep.trace
    v = ep.tables.v
    bootstrap = jnp.where(ep.truncated, v[ep.s], 0.0)
    returns = discounted_sum(rewards, discounts, bootstrap)
    mask = jnp.arange(states.shape[0]) < ep.t
    use = (
        updates.first_visits(states, mask, spec.num_states) if spec.config.mc_first_visit else mask
    )
    n = jnp.zeros(v.shape, jnp.int32) if ep.tables.n is None else ep.tables.n
    v, n = updates.mc_update(v, n, states, returns, use, functools.partial(step_size, spec.config))
    return ep.tables.replace(v=v, n=None if ep.tables.n is None else n)


def run_episode(spec: Spec, carry: TabularCarry) -> tuple[TabularCarry, Metrics]:
    """One training episode (the ``update`` of episode mode)."""
    key, k_reset, k_act, k_steps = jax.random.split(carry.key, 4)
    s0, env_state = spec.env.reset(k_reset, spec.env_params)
    s0 = jnp.asarray(s0, jnp.int32)
    a0 = act(spec, carry.tables, s0, jax.random.uniform(k_act))
    trace = None
    if spec.config.algorithm == "mc":
        T = spec.config.max_episode_steps
        dtype = spec.gamma.dtype
        trace = _Trace(jnp.zeros(T, jnp.int32), jnp.zeros(T, dtype), jnp.ones(T, dtype))
    false = jnp.zeros((), bool)
    ep = _Episode(
        tables=carry.tables,
        env_state=env_state,
        s=s0,
        a=a0,
        t=jnp.zeros((), jnp.int32),
        done=false,
        truncated=false,
        ret=jnp.zeros((), spec.gamma.dtype),
        trace=trace,
    )
    ep = jax.lax.while_loop(lambda e: ~e.done, functools.partial(_episode_chunk, spec, k_steps), ep)
    tables = _mc_learn(spec, ep) if trace is not None else plan_tables(spec, ep.tables)
    env_steps = carry.env_steps + ep.t
    metrics = {
        "env_steps": env_steps,
        "episode_return": ep.ret,
        "episode_length": ep.t,
        "truncated": ep.truncated,
    }
    return TabularCarry(tables=tables, key=key, env_steps=env_steps, stream=None), metrics


# --- step mode ------------------------------------------------------------------------------


class _StreamSteps(NamedTuple):
    """The ``lax.scan`` carry of one step-mode update."""

    tables: Tables
    stream: Stream
    episodes: jax.Array  # [] episodes finished so far in this update
    return_sum: jax.Array  # [] sum of their returns
    length_sum: jax.Array  # [] sum of their lengths


def _stream_body(spec: Spec, key: jax.Array, state: _StreamSteps, i: jax.Array) -> _StreamSteps:
    tables, stream = state.tables, state.stream
    k_step = jax.random.fold_in(key, i)
    k_reset, k_step = jax.random.split(k_step)
    tables, env_state, tr, a_next = env_step(
        spec,
        tables,
        stream.env_state,
        s=stream.obs,
        a=stream.action,
        t=stream.episode_length,
        key=k_step,
        active=jnp.ones((), bool),
    )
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
    return _StreamSteps(
        tables=tables,
        stream=stream,
        episodes=state.episodes + done_f,
        return_sum=state.return_sum + done_f * ret,
        length_sum=state.length_sum + done_f * length,
    )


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


def run_steps(spec: Spec, carry: TabularCarry) -> tuple[TabularCarry, Metrics]:
    """``steps_per_update`` steps of the continuing stream (the ``update`` of step mode)."""
    key, k_steps = jax.random.split(carry.key)
    zero = jnp.zeros((), spec.gamma.dtype)
    body = functools.partial(_stream_body, spec, k_steps)
    state = _StreamSteps(carry.tables, carry.stream, zero, zero, zero)
    state, _ = jax.lax.scan(
        lambda st, i: (body(st, i), None),
        state,
        jnp.arange(spec.config.steps_per_update),
        unroll=spec.config.scan_unroll,
    )
    count, ret_sum, len_sum = state.episodes, state.return_sum, state.length_sum
    tables = plan_tables(spec, state.tables)
    env_steps = carry.env_steps + spec.config.steps_per_update
    nan = jnp.full((), jnp.nan, zero.dtype)
    metrics = {
        "env_steps": env_steps,
        "episode_return": jnp.where(count > 0, ret_sum / jnp.maximum(count, 1), nan),
        "episode_length": jnp.where(count > 0, len_sum / jnp.maximum(count, 1), nan),
        "episodes": count,
    }
    return TabularCarry(tables=tables, key=key, env_steps=env_steps, stream=state.stream), metrics


# --- the Trainer ----------------------------------------------------------------------------


def init(spec: Spec, key: jax.Array) -> TabularCarry:
    key, k_tables, k_stream = jax.random.split(key, 3)
    tables = init_tables(spec, k_tables)
    stream = init_stream(spec, tables, k_stream) if spec.config.budget_steps is not None else None
    return TabularCarry(tables=tables, key=key, env_steps=jnp.zeros((), jnp.int32), stream=stream)


def action_values(spec: Spec, tables: Tables) -> jax.Array:
    """The learned ``q [S, A]`` (double Q: ``(Q1 + Q2) / 2``; ``-inf`` at illegal actions);
    ``NaN`` for prediction (``td0`` / ``mc``)."""
    if spec.config.is_prediction:
        return jnp.full((spec.num_states, spec.num_actions), jnp.nan, tables.v.dtype)
    q = tables.q if tables.q2 is None else 0.5 * (tables.q + tables.q2)
    if spec.legal is not None:
        q = jnp.where(spec.legal, q, -jnp.inf)
    return q


def tabular_params(carry: TabularCarry) -> Tables:
    """``Trainer.params``: the learned tables of a carry."""
    return carry.tables


def finalize(spec: Spec, carry: TabularCarry, metrics: Metrics) -> TabularResult:
    t = carry.tables
    q = action_values(spec, t)
    v = t.v if spec.config.is_prediction else jnp.max(q, axis=-1)
    return TabularResult(
        q=q,
        v=v,
        episode_returns=metrics["episode_return"],
        episode_lengths=metrics["episode_length"],
        counts=t.n,
        env_steps=metrics["env_steps"],
    )


def make_train(config: TabularConfig, env: Environment, env_params: Any = None) -> Trainer:
    """The training run of ``config`` on ``env`` as a :class:`~jaxrl.training.Trainer`.

    ``trainer(key) -> TabularResult``; ``jax.jit(jax.vmap(trainer))(keys)`` trains a batch of
    seeds; the numeric config fields reach the program as its config argument
    (:class:`~jaxrl.training.Program`: sweeps vmap them). ``trainer.params(carry)`` is the
    carry's :class:`Tables`. Raises ``ValueError`` for envs without discrete spaces, a
    prediction policy of the wrong shape, or ``gamma=None`` on an env whose params carry no
    MDP.
    """
    make_spec(env, env_params, config)  # checks the env and config against each other
    update = run_episode if config.budget_steps is None else run_steps
    program = Program(
        init=functools.partial(_with_spec, init, env, env_params),
        update=functools.partial(_with_spec, update, env, env_params),
        finalize=functools.partial(_with_spec, finalize, env, env_params),
    )
    return Trainer.from_program(program, config, config.num_updates, tabular_params)


def _with_spec(fn, env: Environment, env_params: Any, config: TabularConfig, *args: Any) -> Any:
    """``fn(spec, *args)`` with the :class:`Spec` of the config the program receives."""
    return fn(make_spec(env, env_params, config), *args)


def _q_rows(spec: Spec, tables_or_q: Any, obs: jax.Array) -> jax.Array:
    """``q [..., A]`` at the states ``obs [...]`` (``-inf`` at illegal actions)."""
    q = action_values(spec, tables_or_q) if isinstance(tables_or_q, Tables) else tables_or_q
    return jnp.asarray(q)[obs]


def make_policy(config: TabularConfig, env: Environment, env_params: Any = None) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of a tabular learner.

    ``carry_or_params``: a :class:`TabularCarry`, its :class:`Tables` (``trainer.params``), a
    :class:`TabularResult` or a ``q [S, A]`` array. ``obs`` is a state ``[]`` or a batch
    ``[B]``. ``key=None``: greedy, ``argmax_a q[s, a]`` (ties to the lowest index, as
    :func:`~jaxrl.tabular.greedy_rollout`); with a key: the config's behaviour policy
    (epsilon-greedy or Boltzmann). Prediction learners (``td0`` / ``mc``) act with the
    evaluated ``policy`` (greedy: its most probable action).
    """
    spec = make_spec(env, env_params, config)
    sample = jnp.vectorize(sample_action, signature="(a),()->()")

    def act(carry_or_params: Any, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        if isinstance(carry_or_params, TabularResult):
            source = carry_or_params.q
        else:
            source = acting_params(carry_or_params, TabularCarry, tabular_params)
        obs = jnp.asarray(obs, jnp.int32)
        if spec.config.is_prediction:
            probs = spec.policy[obs]  # [..., A]
            if key is None:
                return jnp.argmax(probs, -1).astype(jnp.int32)
        else:
            q = _q_rows(spec, source, obs)  # [..., A]
            if key is None:
                return jnp.argmax(q, -1).astype(jnp.int32)
            legal = None if spec.legal is None else spec.legal[obs]
            q = jnp.where(jnp.isneginf(q), 0.0, q)  # illegal entries: masked by ``legal``
            probs = behaviour_probs(q, config.epsilon, config.temperature, legal)
        return sample(probs, jax.random.uniform(key, obs.shape, probs.dtype))

    return act


__all__ = [
    "Stream",
    "TabularCarry",
    "TabularResult",
    "action_values",
    "make_policy",
    "make_train",
    "run_episode",
    "run_steps",
    "tabular_params",
]
