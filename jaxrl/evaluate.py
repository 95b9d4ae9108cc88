"""Policy evaluation by rollouts, standalone or inside a training program.

* :func:`evaluate` rolls out ``act(obs, key) -> action`` (any policy on single observations,
  e.g. a learner's ``make_policy`` output with its carry bound) on ``num_episodes`` parallel
  episodes of at most ``max_steps`` steps; each stops counting at its first ``terminated or
  truncated``. It returns every episode's undiscounted return and length.
* :func:`with_evaluation` wraps a :class:`~jaxrl.training.Trainer` so that every
  ``eval_every`` updates (and after the last) the greedy policy ``act(carry, obs, None)`` is
  evaluated inside the same jitted program, reported as the per-update metric
  ``"eval_return"`` (``nan`` on updates without an evaluation).

Episodes run as a ``lax.while_loop`` that stops once every episode has ended, so evaluating
a policy that fails fast is cheap, and an update without an evaluation costs only a reset.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment
from jaxrl.config import check_positive_int
from jaxrl.training import Carry, Metrics, Program, Trainer

# fold_in data of the evaluation stream: far from any split count, so it never coincides
# with a key the trainer derives from the same seed.
_EVAL_STREAM = 0x6576616C  # "eval"


class EvalResult(NamedTuple):
    returns: jax.Array  # [num_episodes] undiscounted episode returns
    lengths: jax.Array  # [num_episodes] episode lengths (capped at max_steps)


class _Episode(NamedTuple):
    obs: jax.Array
    state: Any
    ret: jax.Array  # [] undiscounted return so far
    length: jax.Array  # [] int32 steps taken
    done: jax.Array  # [] bool: terminated or truncated


def _rollouts(
    act: Callable[[jax.Array, jax.Array], jax.Array],
    env: Environment,
    env_params: Any,
    key: jax.Array,
    num_episodes: int,
    max_steps: int,
    num_steps: jax.Array | int,
) -> EvalResult:
    """``num_episodes`` episodes of at most ``num_steps <= max_steps`` steps (may be traced;
    ``0`` returns zeros after the resets). Step ``t`` of an episode uses the ``t``-th of
    ``max_steps`` keys split from its loop key."""

    def episode(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        reset_key, loop_key = jax.random.split(key)
        obs, state = env.reset(reset_key, env_params)
        step_keys = jax.random.split(loop_key, max_steps)

        def running(ep: _Episode) -> jax.Array:
            return (ep.length < num_steps) & ~ep.done

        def step(ep: _Episode) -> _Episode:
            act_key, env_key = jax.random.split(step_keys[ep.length])
            action = act(ep.obs, act_key)
            obs, state, reward, terminated, truncated, _ = env.step(
                env_key, ep.state, action, env_params
            )
            return _Episode(
                obs, state, ep.ret + reward, ep.length + 1, ep.done | terminated | truncated
            )

        init = _Episode(obs, state, jnp.zeros(()), jnp.zeros((), jnp.int32), jnp.zeros((), bool))
        ep = jax.lax.while_loop(running, step, init)
        return ep.ret, ep.length

    returns, lengths = jax.vmap(episode)(jax.random.split(key, num_episodes))
    return EvalResult(returns, lengths)


def evaluate(
    act: Callable[[jax.Array, jax.Array], jax.Array],
    env: Environment,
    env_params: Any,
    key: jax.Array,
    num_episodes: int = 16,
    max_steps: int = 1000,
) -> EvalResult:
    """Roll out ``num_episodes`` episodes of ``act`` on ``env`` (pure; jit/vmap-able)."""
    check_positive_int("num_episodes", num_episodes)
    check_positive_int("max_steps", max_steps)
    return _rollouts(act, env, env_params, key, num_episodes, max_steps, max_steps)


@flax.struct.dataclass
class EvalCarry:
    """The carry of a trainer wrapped by :func:`with_evaluation`."""

    train: Carry  # the wrapped trainer's carry, untouched by evaluation
    key: jax.Array  # the evaluation stream (update n evaluates with fold_in(key, n))
    update: jax.Array  # [] int32 updates done


def with_evaluation(
    trainer: Trainer,
    act: Callable[[Carry, jax.Array, jax.Array | None], jax.Array],
    env: Environment,
    env_params: Any,
    eval_every: int,
    eval_episodes: int,
    max_steps: int = 1000,
) -> Trainer:
    """``trainer`` with a greedy evaluation every ``eval_every`` updates and after the last.

    ``act(carry, obs, key)`` is the learner's policy (``make_policy(config, env,
    env_params)``), called greedily (``key=None``) on the trainer's carry. Update ``n``
    (1-based) adds the metric ``"eval_return"``: the mean undiscounted return of
    ``eval_episodes`` parallel episodes of at most ``max_steps`` steps when ``n`` is a
    multiple of ``eval_every`` or ``n == trainer.num_updates``, else ``nan``.

    The carry becomes an :class:`EvalCarry`. The wrapped trainer's init gets the same key
    and its updates run unchanged, so training (carry and its metrics) is bit-identical to
    ``trainer``'s; evaluation keys come from ``fold_in(key, 0x6576616C)``. ``params`` and
    ``finalize`` act on the wrapped carry (``finalize`` also receives ``"eval_return"``), so
    ``wrapped(key)`` returns what ``trainer(key)`` returns, with the extra metric. Under
    ``vmap`` the evaluation still runs only on its updates (its loop has zero trips
    elsewhere).

    A trainer with a :class:`~jaxrl.training.Program` keeps one: the wrapped program receives
    the same hyperparameters (``wrapped.with_hparams`` rebinds both).
    """
    check_positive_int("eval_every", eval_every)
    check_positive_int("eval_episodes", eval_episodes)
    check_positive_int("max_steps", max_steps)
    ctx = _EvalContext(trainer, act, env, env_params, eval_every, eval_episodes, max_steps)
    params = None if trainer.params is None else functools.partial(_eval_params, trainer.params)
    if trainer.program is None:  # plain closures: wrap them as they are
        return Trainer(
            init=functools.partial(_eval_init, trainer.init),
            update=functools.partial(_eval_update, ctx, trainer.update),
            num_updates=trainer.num_updates,
            finalize=functools.partial(_eval_finalize, trainer.finalize),
            params=params,
        )
    program = Program(
        init=functools.partial(_eval_program_init, trainer.program),
        update=functools.partial(_eval_program_update, ctx),
        finalize=functools.partial(_eval_program_finalize, trainer.program),
    )
    return Trainer.from_program(program, trainer.hparams, trainer.num_updates, params)


class _EvalContext(NamedTuple):
    """The static pieces of :func:`with_evaluation` (the greedy ``act`` reads no numeric
    hyperparameter, so it is built once on the concrete config)."""

    trainer: Trainer
    act: Callable[[Carry, jax.Array, jax.Array | None], jax.Array]
    env: Environment
    env_params: Any
    eval_every: int
    eval_episodes: int
    max_steps: int


def _eval_init(init: Callable[[jax.Array], Carry], key: jax.Array) -> EvalCarry:
    return EvalCarry(
        train=init(key), key=jax.random.fold_in(key, _EVAL_STREAM), update=jnp.zeros((), jnp.int32)
    )


def _eval_update(
    ctx: _EvalContext, update: Callable[[Carry], tuple[Carry, Metrics]], carry: EvalCarry
) -> tuple[EvalCarry, Metrics]:
    train, metrics = update(carry.train)
    n = carry.update + 1
    due = (n % ctx.eval_every == 0) | (n == ctx.trainer.num_updates)
    result = _rollouts(
        lambda obs, _key: ctx.act(train, obs, None),
        ctx.env,
        ctx.env_params,
        jax.random.fold_in(carry.key, n),
        ctx.eval_episodes,
        ctx.max_steps,
        jnp.where(due, ctx.max_steps, 0),
    )
    eval_return = jnp.where(due, jnp.mean(result.returns), jnp.nan).astype(jnp.float32)
    return EvalCarry(train, carry.key, n), {**metrics, "eval_return": eval_return}


def _eval_finalize(finalize: Callable[[Carry, Metrics], Any], carry: EvalCarry, metrics) -> Any:
    return finalize(carry.train, metrics)


def _eval_params(params: Callable[[Carry], Any], carry: EvalCarry) -> Any:
    return params(carry.train)


def _eval_program_init(program: Program, hparams: Any, key: jax.Array) -> EvalCarry:
    return _eval_init(functools.partial(program.init, hparams), key)


def _eval_program_update(
    ctx: _EvalContext, hparams: Any, carry: EvalCarry
) -> tuple[EvalCarry, Metrics]:
    return _eval_update(ctx, functools.partial(ctx.trainer.program.update, hparams), carry)


def _eval_program_finalize(program: Program, hparams: Any, carry: EvalCarry, metrics) -> Any:
    return _eval_finalize(functools.partial(program.finalize, hparams), carry, metrics)


__all__ = ["EvalCarry", "EvalResult", "evaluate", "with_evaluation"]
