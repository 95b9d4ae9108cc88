"""Multi-device scaling: seed sweeps, single-run data parallelism, batched value iteration.

For N in ``--devices`` (each <= the local device count) it measures, on the first N devices:

(a) a PPO CartPole seed sweep (``jaxrl.workflow.sweep``, batch axis sharded over devices) and checks that
    its results equal the one-device results seed for seed;
(b) one PPO run whose environments and batch are split over devices (``shard_map`` with
    ``PPOConfig.pmean_axis``: gradients and statistics averaged with ``pmean``), on
    ``--dp-env`` (``ant`` on a GPU; ``CartPole-v1`` for a CPU smoke run);
(c) ``jaxrl.dp.value_iteration`` over a batch of Garnet MDPs, batch axis sharded.

Throughput is steady state (compile excluded); scaling efficiency is
``throughput(N) / (N * throughput(1))``. Test the code path on CPU with
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` (the efficiencies then mean nothing:
the "devices" share the same cores).

    XLA_FLAGS=--xla_force_host_platform_device_count=4 python -m experiments.bench.scaling --quick
    python -m experiments.bench.scaling --devices 1 2 4 8            # on a multi-GPU host
"""

from __future__ import annotations

import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

import envs
from envs.tabular import garnet
from experiments import cli
from experiments.bench.common import with_meta, write_json
from jaxrl import dp
from jaxrl.agents import ppo
from jaxrl.workflow.sweep import config_fn, make_batched, plan_sweep, run_chunk

try:  # jax >= 0.7 exposes shard_map at the top level
    from jax import shard_map
except ImportError:  # pragma: no cover
    from jax.experimental.shard_map import shard_map


def _median_time(fn, repeats: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def seed_sweep(devices, num_seeds: int, steps: int, repeats: int):
    env, params = envs.make("CartPole-v1")
    base = ppo.PPOConfig(num_envs=4, unroll_length=128, total_timesteps=steps)
    fn = config_fn(lambda c: ppo.make_train(c, env, params), base)

    def final_return(key, hp):
        _, metrics = fn(key, hp)
        return metrics["episode_return"]

    plan = plan_sweep(final_return, None, num_seeds, chunk_size=num_seeds, devices=devices)
    batched = make_batched(final_return, plan.base_seed)
    run = lambda: run_chunk(final_return, plan, 0, devices, batched)  # noqa: E731
    run()  # compile
    seconds, out = _median_time(run, repeats)
    return num_seeds * base.num_updates * base.num_envs * base.unroll_length / seconds, out


def data_parallel(devices, env_name: str, total_envs: int, updates: int, repeats: int):
    env, params = envs.make(env_name)
    n = len(devices)
    per_replica = total_envs // n
    base = ppo.PPOConfig.from_brax(
        num_envs=per_replica,
        batch_size=max(1, per_replica // 2),
        unroll_length=5,
        num_minibatches=2,
        num_updates_per_batch=2,
        num_timesteps=updates * per_replica * 5,
        pmean_axis="d",
        normalize_observations=True,
    )
    trainer = ppo.make_train(base, env, params)
    mesh = Mesh(np.asarray(devices), ("d",))

    def replica(key):
        carry, metrics = trainer(key)
        return jax.tree.map(lambda x: x[None], (carry.params, metrics["env_steps"]))

    f = jax.jit(
        # Replicas start from one key and diverge through their env streams (axis_index),
        # which the varying-manual-axes checker rejects in scan carries: disable it.
        shard_map(
            replica,
            mesh=mesh,
            in_specs=PartitionSpec(),
            out_specs=PartitionSpec("d"),
            check_vma=False,
        )
    )
    key = jax.random.key(0)
    jax.block_until_ready(f(key))
    seconds, (params_out, env_steps) = _median_time(lambda: f(key), repeats)
    same = all(bool(jnp.all(x == x[:1])) for x in jax.tree.leaves(params_out))
    return int(np.asarray(env_steps)[0, -1]) / seconds, same


def batched_vi(devices, num_mdps: int, states: int, actions: int, sweeps: int, repeats: int):
    keys = jax.random.split(jax.random.key(0), num_mdps)
    mdps = jax.vmap(lambda k: garnet(k, states, actions, 5))(keys)
    sharding = NamedSharding(Mesh(np.asarray(devices), ("b",)), PartitionSpec("b"))
    mdps = jax.device_put(mdps, sharding)
    solve = jax.jit(jax.vmap(lambda m: dp.value_iteration(m, tol=0.0, max_iters=sweeps).values))
    jax.block_until_ready(solve(mdps))
    seconds, out = _median_time(lambda: solve(mdps), repeats)
    return num_mdps * sweeps / seconds, np.asarray(out)


def main(argv: list[str] | None = None) -> list[dict]:
    p = cli.parser(
        __doc__, __spec__.name, out="results/bench_scaling", quick="tiny sizes for a CPU smoke run"
    )
    p.add_argument("--devices", type=int, nargs="+", default=None)
    p.add_argument("--dp-env", default=None)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    all_devices = jax.devices()
    counts = args.devices or [n for n in (1, 2, 4, 8) if n <= len(all_devices)]
    if args.quick:
        sizes = dict(seeds=8, steps=2048, dp_envs=8, dp_updates=2, mdps=16, S=32, A=4, sweeps=20)
    else:
        sizes = dict(
            seeds=4096,
            steps=100_000,
            dp_envs=4096,
            dp_updates=20,
            mdps=1024,
            S=512,
            A=8,
            sweeps=100,
        )
    dp_env = args.dp_env or ("CartPole-v1" if args.quick else "ant")
    print(f"devices: {len(all_devices)} x {all_devices[0].device_kind}; measuring N = {counts}")
    rows, ref = [], {}
    for n in counts:
        devs = all_devices[:n]
        sweep_tp, sweep_out = seed_sweep(devs, sizes["seeds"], sizes["steps"], args.repeats)
        ref.setdefault("sweep", sweep_out)
        sweep_equal = bool(np.array_equal(sweep_out, ref["sweep"], equal_nan=True))
        dp_tp, replicas_agree = data_parallel(
            devs, dp_env, sizes["dp_envs"], sizes["dp_updates"], args.repeats
        )
        vi_tp, vi_out = batched_vi(
            devs, sizes["mdps"], sizes["S"], sizes["A"], sizes["sweeps"], args.repeats
        )
        ref.setdefault("vi", vi_out)
        row = dict(
            devices=n,
            sweep_env_steps_per_s=sweep_tp,
            sweep_equals_one_device=sweep_equal,
            dp_env=dp_env,
            dp_env_steps_per_s=dp_tp,
            dp_replicas_identical=replicas_agree,
            vi_mdp_sweeps_per_s=vi_tp,
            vi_equals_one_device=bool(np.allclose(vi_out, ref["vi"])),
        )
        base = rows[0] if rows else row
        for k in ("sweep_env_steps_per_s", "dp_env_steps_per_s", "vi_mdp_sweeps_per_s"):
            row[k.replace("_per_s", "_efficiency")] = row[k] / (n * base[k])
        rows.append(row)
        print(json.dumps(row))
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"sizes": sizes, "rows": rows}
    write_json(
        args.out / "bench_scaling.json",
        with_meta("scaling", args.quick, time.perf_counter() - t0, result, argv),
    )
    print("\n| N | sweep steps/s | eff. | equal | DP steps/s | eff. | VI sweeps/s | eff. |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['devices']} | {r['sweep_env_steps_per_s']:.3g} | {r['sweep_env_steps_efficiency']:.0%} | "
            f"{r['sweep_equals_one_device']} | {r['dp_env_steps_per_s']:.3g} | {r['dp_env_steps_efficiency']:.0%} | "
            f"{r['vi_mdp_sweeps_per_s']:.3g} | {r['vi_mdp_sweeps_efficiency']:.0%} |"
        )
    return rows


if __name__ == "__main__":
    main()
