"""``evaluate`` (hand-computed rollouts) and ``with_evaluation`` (evaluation inside the
training program: training unchanged bit for bit, ``eval_return`` on the expected updates,
equal to ``evaluate`` of the same greedy policy with the same key)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl.evaluate import EvalCarry, evaluate, with_evaluation
from jaxrl.tabular import TabularConfig, make_policy, make_train

# FrozenLake 4x4 ("SFFF", "FHFH", "FFFH", "HFFG"); actions 0 left, 1 down, 2 right, 3 up.
LAKE, LAKE_PARAMS = envs.make("FrozenLake-v1", is_slippery=False, max_steps_in_episode=5)
# The shortest path to the goal: 0 v 4 v 8 > 9 v 13 > 14 > 15 (6 steps, return 1).
PATH = (
    jnp.zeros(16, jnp.int32).at[jnp.array([0, 4, 8, 9, 13, 14])].set(jnp.array([1, 1, 2, 1, 2, 2]))
)


def _lake(limit):
    return envs.make("FrozenLake-v1", is_slippery=False, max_steps_in_episode=limit)


@pytest.mark.parametrize("jit", [False, True])
def test_evaluate_hand_computed(jit):
    env, params = _lake(20)

    def run(act, max_steps, env=env, params=params):
        fn = lambda k: evaluate(act, env, params, k, 3, max_steps)  # noqa: E731
        return (jax.jit(fn) if jit else fn)(jax.random.key(0))

    down = run(lambda obs, key: jnp.int32(1), 10)  # 0 -> 4 -> 8 -> 12 (a hole)
    np.testing.assert_array_equal(down.returns, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(down.lengths, [3, 3, 3])
    right = run(lambda obs, key: jnp.int32(2), 7)  # stuck at the wall of state 3: capped
    np.testing.assert_array_equal(right.lengths, [7, 7, 7])
    env5, params5 = _lake(5)  # ... or truncated by the env's own time limit
    np.testing.assert_array_equal(
        run(lambda obs, key: jnp.int32(2), 7, env5, params5).lengths, [5, 5, 5]
    )
    best = run(lambda obs, key: PATH[obs], 50)
    np.testing.assert_array_equal(best.returns, [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(best.lengths, [6, 6, 6])


def test_evaluate_rejects_bad_sizes():
    with pytest.raises(ValueError, match="num_episodes"):
        evaluate(lambda o, k: 0, LAKE, LAKE_PARAMS, jax.random.key(0), 0)


# --------------------------------------------------------------------------- with_evaluation

SLIPPERY, SLIPPERY_PARAMS = envs.make("FrozenLake-v1", max_steps_in_episode=100)
CONFIG = TabularConfig(algorithm="q_learning", alpha=0.5, epsilon=0.3, num_episodes=7, gamma=0.95)


def _trainers(eval_every=3):
    trainer = make_train(CONFIG, SLIPPERY, SLIPPERY_PARAMS)
    act = make_policy(CONFIG, SLIPPERY, SLIPPERY_PARAMS)
    wrapped = with_evaluation(trainer, act, SLIPPERY, SLIPPERY_PARAMS, eval_every, 32, 100)
    return trainer, act, wrapped


def _equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.fixture(scope="module")
def evaluated():
    """The trainer, its policy, the wrapped trainer (eval_every=3) and, jitted once for the
    tests below, the wrapped trainer's 7 updates from a key with the fused call of the same
    key: ``k -> ((carry, metrics), wrapped(k))``. One compilation: the fused call repeats
    the 7 updates, and XLA merges the identical computations."""
    trainer, act, wrapped = _trainers(eval_every=3)
    return trainer, act, wrapped, jax.jit(lambda k: (wrapped.run(wrapped.init(k), 7), wrapped(k)))


def test_with_evaluation_keeps_training_and_evaluates_on_schedule(evaluated):
    trainer, act, wrapped, run_all = evaluated
    key = jax.random.key(0)
    (carry, metrics), result = run_all(key)

    @jax.jit
    def plain_and_evaluate(key, eval_key):
        """The plain run, and evaluate() of its greedy policy with ``eval_key``."""
        plain_carry, plain = trainer.run(trainer.init(key), 7)
        act_plain = lambda obs, _k: act(plain_carry, obs)  # noqa: E731
        return plain_carry, plain, evaluate(act_plain, SLIPPERY, SLIPPERY_PARAMS, eval_key, 32, 100)

    # eval_return is evaluate() of the greedy policy of the carry, with the update's key
    plain_carry, plain, want = plain_and_evaluate(key, jax.random.fold_in(carry.key, 7))
    assert isinstance(carry, EvalCarry) and int(carry.update) == 7
    _equal(carry.train, plain_carry)  # training is bit-identical ...
    _equal({k: v for k, v in metrics.items() if k != "eval_return"}, plain)
    assert set(metrics) == set(plain) | {"eval_return"}
    # ... evaluation ran after updates 3, 6 and the last (7), nowhere else
    finite = np.isfinite(np.asarray(metrics["eval_return"]))
    np.testing.assert_array_equal(np.flatnonzero(finite) + 1, [3, 6, 7])
    assert float(metrics["eval_return"][-1]) == float(jnp.mean(want.returns))

    # params, finalize and the fused call keep the wrapped trainer's semantics
    _equal(wrapped.params(carry), trainer.params(plain_carry))
    _equal(result, trainer.finalize(plain_carry, plain))
    assert wrapped.num_updates == trainer.num_updates


def test_with_evaluation_segmented_and_batched_equal_fused(evaluated):
    """Seven one-update segments (every segment boundary, on and off the evaluation
    schedule) and seed 1 of a vmapped batch equal the fused run bit for bit."""
    _, _, wrapped, run_all = evaluated
    keys = jax.random.split(jax.random.key(1), 2)
    fused = run_all(keys[1])[0]
    run1 = jax.jit(lambda c: wrapped.run(c, 1))
    carry, parts = jax.jit(wrapped.init)(keys[1]), []
    for _ in range(7):
        carry, m = run1(carry)
        parts.append(m)
    _equal((carry, jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)), fused)
    batched = jax.jit(jax.vmap(lambda k: wrapped.run(wrapped.init(k), 7)))(keys)
    _equal(jax.tree.map(lambda x: x[1], batched), fused)
    finite = np.isfinite(np.asarray(batched[1]["eval_return"]))
    np.testing.assert_array_equal(finite, [[0, 0, 1, 0, 0, 1, 1]] * 2)


def test_with_evaluation_rejects_bad_arguments():
    trainer, act, _ = _trainers()
    for kwargs, field in [
        ({"eval_every": 0, "eval_episodes": 4}, "eval_every"),
        ({"eval_every": 2, "eval_episodes": 0}, "eval_episodes"),
        ({"eval_every": 2.5, "eval_episodes": 4}, "eval_every"),
    ]:
        with pytest.raises(ValueError, match=field):
            with_evaluation(trainer, act, SLIPPERY, SLIPPERY_PARAMS, **kwargs)
