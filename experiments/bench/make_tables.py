"""Regenerate the benchmark tables in ``docs/*.md`` from the committed JSON.

    python -m experiments.bench.make_tables [--bench-dir benchmarks] [--docs docs] [--check]

A table lives between two markers in a Markdown file::

    <!-- table:NAME -->            every device that has NAME's JSON, GPUs first
    <!-- table:NAME@SLUG -->       one device folder only
    ...generated text, replaced on every run...
    <!-- /table -->

The JSON is ``benchmarks/<device-slug>/<section>.json`` as written by
``python -m experiments.bench.gpu_report``. Every table names its device,
JAX version, date, command and JSON file; a section without JSON renders as *pending*.
``NAME`` picks a renderer from :data:`RENDERERS` (``targets``, ``sections`` and ``status``
are the report's overviews); an unknown NAME that matches a section gets the generic
renderer (its ``rows`` as a table). ``--check`` exits 1 if a file would change.

Nothing is left blank: an unknown NAME, an unreadable JSON, a JSON without the fields its
renderer reads or a module a renderer needs that cannot be imported stops the run with a
:class:`TableError` naming the table and the file (exit status 2), and no file is written.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(
    r"(?P<open><!-- table:(?P<name>[\w\-]+)(?:@(?P<device>[\w\-]+))? -->)(?P<body>.*?)"
    r"(?P<close><!-- /table -->)",
    re.S,
)
NOT_SECTIONS = {"report"}
OVERVIEWS = ("targets", "sections", "status", "mjx_expect")


class TableError(Exception):
    """A table cannot be generated (its JSON or a module it needs is missing or malformed)."""


# Every target of issue 12 (and the DP / tabular ones it reruns), by section: shown as
# pending until a device's JSON has it.
EXPECTED_TARGETS: dict[str, list[tuple[str, str, str]]] = {
    "rejax_ppo": [
        ("ppo_speed_256", "PPO throughput vs rejax, 256 seeds", ">= 1.5x"),
        ("ppo_never_slower", "PPO never slower than rejax (1-1,024 seeds)", ">= 1.0x"),
        ("ppo_return_256", "PPO final greedy return at rejax's settings, 256 seeds", ">= rejax"),
        ("ppo_return_256_best", "PPO final greedy return, best jaxrl variant", ">= rejax"),
    ],
    "rejax_dqn": [
        ("dqn_speed_256", "DQN throughput vs rejax, 256 seeds", ">= 2x"),
        ("dqn_never_slower", "DQN never slower than rejax (1-1,024 seeds)", ">= 1.0x"),
        ("dqn_return_256", "DQN final greedy return at rejax's settings, 256 seeds", ">= rejax"),
    ],
    **{
        section: [
            (
                "return_iqm",
                f"{what}: greedy-return IQM vs brax's own setup, 5 seeds, brax's budget",
                ">= brax",
            ),
            (
                "wall_all_seeds",
                f"{what}: wall-clock of 5 jaxrl seeds (one program) vs 5 brax runs",
                "<= 0.35x",
            ),
            (
                "speed_per_seed",
                f"{what}: steady env steps/s of one seed vs brax's own setup",
                ">= 1.2x",
            ),
        ]
        for section, what in (
            ("mjx_ppo_ant", "PPO Ant"),
            ("mjx_ppo_humanoid", "PPO Humanoid"),
            ("mjx_sac", "SAC Hopper"),
            ("mjx_sac_walker2d", "SAC Walker2d"),
        )
    },  # fmt: skip
    "mjx_seeds": [("ppo_ant_8_seeds", "8 seeds of Ant PPO in one program vs 1 seed", "<= 3x")],
    "pqn": [("pqn_time_to_475", "PQN wall-clock to a greedy 475 (16 seeds)", "< DQN, < PPO")],
    "suite": [("suite_targets", "classic-control suite pairs reaching their targets", "all")],
    "tabular": [
        ("tabular_steps_per_s", "tabular Q-learning env steps/s at 2^17 seeds", ">= 2e9"),
        ("tabular_vs_numpy", "tabular Q-learning vs the NumPy loop", ">= 10,000x"),
    ],
    "workflow": [
        ("workflow_overhead", "workflow vs the fused program, steady state", "<= 3%"),
        ("workflow_relaunch", "relaunch with the compilation cache", ">= 5x"),
        ("workflow_checkpoints", "a checkpoint every segment, % of the fused run", "reported"),
    ],
    "vi_unroll": [("dp_large_dense_numpy", "single large dense MDP vs NumPy", ">= 50x")],
    "dp_amg": [
        ("amg_vs_vi_0.999", "1024^2 grid, gamma 0.999: VI time / AMG-iPI time", ">= 10x"),
        ("amg_vs_vi_0.9999", "1024^2 grid, gamma 0.9999: VI time / AMG-iPI time", ">= 50x"),
        ("largest_under_30s", "largest sparse MDP that fits, to eps-optimal", "< 30 s"),
        ("vs_pymdptoolbox", "pymdptoolbox time / AMG-iPI time, S >= 4,096", ">= 100x"),
    ],
    "dp_solvers": [
        ("sparse_vs_dense", "single sparse S=4096 b=8 sweep vs dense", ">= 10x"),
        ("best_vs_vi_0.999", "grid, gamma 0.999: VI time / best solver", ">= 10x"),
        ("best_vs_vi_0.9999", "grid, gamma 0.9999: VI time / best solver", ">= 50x"),
        ("vs_pymdptoolbox", "pymdptoolbox time / best jaxrl time", ">= 100x"),
        ("big_under_60s", "S=2^24 to an eps-optimal policy", "< 60 s"),
    ],
}


# ----------------------------------------------------------------------------- loading


def load(bench_dir: Path) -> dict[str, dict[str, dict]]:
    """``{device_slug: {section: json}}`` of every device folder under ``bench_dir``."""
    if not Path(bench_dir).is_dir():
        raise TableError(f"no benchmark folder {bench_dir}")
    out: dict[str, dict[str, dict]] = {}
    for folder in sorted(p for p in Path(bench_dir).iterdir() if p.is_dir()):
        sections = {}
        for path in sorted(folder.glob("*.json")):
            name = path.stem
            if "." in name or name in NOT_SECTIONS:  # x.error.json, x.skipped.json
                continue
            try:
                data = json.loads(path.read_text())
            except json.JSONDecodeError as e:
                raise TableError(f"{path}: not valid JSON ({e})") from e
            data.setdefault("_path", str(path.relative_to(Path(bench_dir).parent)))
            sections[name] = data
        if sections:
            out[folder.name] = sections
    return out


def device_names(data: dict, devices: list[str]) -> list[str]:
    """Column headings: each folder's device name, with the folder added where two folders
    hold the same device (an older script's folder beside the report's)."""
    names = [next((js["device"] for js in data[d].values() if js.get("device")), d)
             for d in devices]  # fmt: skip
    return [
        f"{n} (benchmarks/{d})" if names.count(n) > 1 else n
        for n, d in zip(names, devices, strict=True)
    ]


def _devices(data: dict, section: str, device: str | None) -> list[str]:
    if device is not None:
        return [device] if section in data.get(device, {}) else []
    found = [d for d in data if section in data[d]]
    return sorted(found, key=lambda d: (d == "cpu", d))


# ----------------------------------------------------------------------------- formatting


def fmt(x, digits: int = 3) -> str:
    """Numbers for tables: 3 significant digits, thousands separators, '-' for missing."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}"
    if isinstance(x, float):
        if x != 0 and (abs(x) >= 1e6 or abs(x) < 1e-3):
            return f"{x:.{digits - 1}e}"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        return f"{x:.{max(0, digits - 1 - int(math.floor(math.log10(abs(x)))) if x else 1)}f}"
    return str(x)


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def command_text(js: dict) -> str:
    """The command a JSON records (and the report that launched it), or that it has none."""
    cmd = js.get("command")
    if not cmd:
        return "not recorded (the JSON's `command_note` says why)"
    text = f"`{cmd}`"
    if js.get("report_command"):
        text += f", launched by `{js['report_command']}`"
    if js.get("command_note"):
        text += f" ({js['command_note']})"
    return text


def caption(js: dict, section: str) -> str:
    device = js.get("device", "unknown device")
    bits = [f"**{device}**"]
    version = js.get("jax") or js.get("jax_version")
    if version:
        bits.append(f"jax {version}")
    if js.get("date"):
        bits.append(js["date"][:10])
    text = ", ".join(bits) + f". Command: {command_text(js)}; JSON: `{js.get('_path')}`."
    if js.get("quick"):
        text += " *Quick (smoke-test) sizes: not a measurement.*"
    if incomplete(js):
        text += (" *Incomplete: the section stopped before it finished; only the rows it"
                 " completed are shown.*")  # fmt: skip
    if js.get("note"):
        text += f" Note: {js['note']}."
    return text


def incomplete(js: dict) -> bool:
    """The section wrote rows but did not finish (a time cap; ``write_partial``)."""
    return js.get("complete") is False and not js.get("note")


def pending(section: str) -> str:
    return (f"*Pending: not measured yet. Run `python -m experiments.bench.gpu_report --only "
            f"{section}` on a GPU (docs/benchmarks.md, \"Running the GPU report\").*")  # fmt: skip


# ----------------------------------------------------------------------------- renderers


def render_rows(js: dict) -> str:
    """Generic: the JSON's ``rows`` (list of flat dicts) as a table of their scalar fields."""
    rows = js["rows"]
    if not rows:
        raise ValueError("no rows")
    keys: list[str] = []
    for r in rows:
        keys += [k for k, v in r.items() if k not in keys and not isinstance(v, (list, dict))]
    keys = [k for k in keys if k not in ("device", "args")][:10]
    return table(keys, [[r.get(k) for k in keys] for r in rows])


def render_rejax(js: dict, algo: str) -> str:
    rows = [r for r in js["rows"] if r.get("algo", algo) == algo]
    if not rows:
        raise ValueError(f"no {algo} rows")
    ret = "greedy_return_mean" if "greedy_return_mean" in rows[0] else "final_return_mean"
    out = []
    for n in sorted({r["seeds"] for r in rows}):
        mine = [r for r in rows if r["seeds"] == n and r["lib"] == "jaxrl"
                and r.get("variant", "default") == "default"]  # fmt: skip
        peer = [r for r in rows if r["seeds"] == n and r["lib"] == "rejax"]
        if not mine:
            continue
        o, q = mine[0], (peer[0] if peer else {})
        speed = q["run_s"] / o["run_s"] if q else None
        out.append([n, o["run_s"], q.get("run_s"), None if speed is None else f"{speed:.2f}x",
                    o.get(ret), q.get(ret), q.get("own_eval_return_mean"),
                    f"{fmt(o['compile_s'])} / {fmt(q.get('compile_s'))}"])  # fmt: skip
    head = ["seeds", "jaxrl run s", "rejax run s", "jaxrl / rejax throughput",
            "jaxrl return", "rejax return", "rejax own eval", "compile s (jaxrl / rejax)"]  # fmt: skip
    text = table(head, out)
    if ret == "final_return_mean":
        text += "\n\nReturns: each library's final evaluation (older script)."
    else:
        text += ("\n\nReturns: mean greedy return of the final policies, both evaluated by "
                 "`jaxrl.evaluate` on 128 episodes; *rejax own eval*: rejax's own evaluator.")  # fmt: skip
    variants = [r for r in rows if r.get("variant", "default") != "default"]
    if variants:
        text += "\n\n" + table(
            ["jaxrl variant", "seeds", "greedy return", "sampled return", "run s"],
            [[r["variant"], r["seeds"], r.get("greedy_return_mean"),
              r.get("sampled_return_mean"), r["run_s"]] for r in variants],
        )  # fmt: skip
    kernels = js.get("kernels") or {}
    if kernels:
        keys = [k for k in ("per_env_step", "per_sgd_step", "per_train_iteration", "entry_kernels")
                if any(k in v for v in kernels.values())]  # fmt: skip
        text += "\n\nKernels launched (compiled one-seed program, this device):\n\n" + table(
            ["library", *[k.replace("_", " ") for k in keys]],
            [[lib, *[v.get(k) for k in keys]] for lib, v in kernels.items()],
        )
    return text


def render_ppo_schemes(js: dict) -> str:
    def pm(r, k):
        return f"{fmt(r.get(k + '_mean'))} ± {fmt(r.get(k + '_stderr'))}"

    return table(["library", "variant", "seeds", "greedy return (± s.e.)", "sampled return"],
                 [[r["lib"], r["variant"], r["seeds"], pm(r, "greedy"), pm(r, "sampled")]
                  for r in js["rows"]])  # fmt: skip


def render_tabular(js: dict) -> str:
    rows = js["modes"]["steps"]
    text = table(["seeds", "compile s", "run s", "env steps/s", "x NumPy loop"],
                 [[r["num_seeds"], r["compile_s"], r["run_s"], r["steps_per_s"],
                   r["speedup_vs_numpy"]] for r in rows])  # fmt: skip
    return text + f"\n\nNumPy loop on the same host: {fmt(js.get('numpy_steps_per_s'))} steps/s."


def _steady_rows(js: dict) -> list[dict]:
    """The workflow's steady-state rows; a run stopped before them (launches only) has none."""
    return js.get("steady_state", []) if incomplete(js) else js["steady_state"]


def render_workflow(js: dict) -> str:
    text = table(["mode", "compile s", "run s", "env steps/s", "overhead",
                  "overhead w/o the final checkpoint"],
                 [[r["mode"], r["compile_s"], r["run_s"], r["env_steps_per_s"],
                   f"{r['overhead_pct']:+.1f}%",
                   f"{r['overhead_no_ckpt_pct']:+.1f}%" if "overhead_no_ckpt_pct" in r else "-"]
                  for r in _steady_rows(js)])  # fmt: skip
    ck = js.get("checkpoints")
    if ck and ck.get("per_checkpoint_s") is not None:
        text += (f"\n\nA checkpoint after every segment: {ck['checkpoints_written']:g} written "
                 f"in {ck['segments']} segments, {fmt(ck['per_checkpoint_s'])} s each, "
                 f"{ck['pct_of_fused']:+.1f}% of the fused run.")  # fmt: skip
    la = js.get("launches")
    if la:
        text += "\n\n" + table(
            ["launch", "to training start s", "trace+lower s", "compile s", "wall s"],
            [[n, la[n]["process_start_to_train_start_s"], la[n]["lower_s"], la[n]["compile_s"],
              la[n]["wall_s"]] for n in ("first", "second")],
        ) + f"\n\nSecond launch reaches training {fmt(la['speedup'])}x sooner."  # fmt: skip
    return text


def render_mjx_env(js: dict) -> str:
    return table(["env", "impl", "variant", "env steps/s", "vs brax", "compile reset / step s"],
                 [[r["env"], r["impl"], "wrapped" if r["wrapped"] else "raw",
                   r["env_steps_per_s"],
                   f"{r['speed_vs_brax']:.2f}x" if r.get("speed_vs_brax") else None,
                   f"{fmt(r['reset_compile_s'])} / {fmt(r['step_compile_s'])}"]
                  for r in js["rows"]])  # fmt: skip


def render_pqn(js: dict) -> str:
    return table(["learner", "time to 475 s", "env steps to 475 (per seed)", "final greedy",
                  "compile s", "config"],
                 [[r["agent"], r["time_to_475_s"], r["env_steps_to_475"],
                   r["final_greedy_mean"], r["compile_s"], r["config_source"]]
                  for r in js["rows"]])  # fmt: skip


def render_suite(js: dict) -> str:
    return table(["agent", "env", "seeds", "greedy eval mean", "95% CI", "IQM", "target",
                  "reached", "run s", "compile s"],
                 [[p["agent"], p["env"], p["num_seeds"], p["eval"]["mean"],
                   f"{fmt(p['eval']['ci95'][0])} - {fmt(p['eval']['ci95'][1])}",
                   p["eval"]["iqm"], p.get("target"), p.get("reached_target"),
                   p.get("run_seconds"), p.get("compile_seconds")]
                  for p in js["pairs"]])  # fmt: skip


def render_suite_robustness(js: dict) -> str:
    """``experiments.bench.suite_robustness``: per pair, the per-seed greedy returns, their
    mean and the worst window of ``block`` consecutive seeds against the criterion."""
    header = ["agent", "env", "env steps", "seeds", "greedy return per seed", "mean", "target",
              "worst block (seeds)", "floor", "robust"]  # fmt: skip
    rows = [[r["agent"], r["env"], r["budget"], r["seeds"],
             " ".join(f"{x:.0f}" for x in r["per_seed"]), r["mean"], r["target"],
             f"{fmt(r['min_block_mean'])} ({r['min_block_seeds'][0]}-{r['min_block_seeds'][1]})",
             r["block_floor"], "yes" if r["robust"] else "no"]
            for r in js["rows"]]  # fmt: skip
    return table(header, rows)


def render_vi_unroll(js: dict) -> str:
    la = js["large_dense"]
    return table(
        ["S x A", "P bytes", "jaxrl ms/sweep", "NumPy ms/sweep", "x NumPy", "device GB/s",
         "host GB/s"],
        [[f"{la['S']} x {la['A']}", la["P_bytes"], la["jaxrl_ms"], la["numpy_ms"],
          f"{la['speedup_vs_numpy']:.1f}x", la["device_GBps"], la["host_GBps"]]],
    )  # fmt: skip


def render_test_run(js: dict) -> str:
    """``experiments.bench.test_run``: one row per recorded run of the suite."""
    header = ["command", "passed", "failed", "errors", "skipped", "pytest s", "wall s"]
    keys = ["passed", "failed", "errors", "skipped", "pytest_s", "wall_s"]
    return table(header, [[f"`{r['ran']}`", *[r[k] for k in keys]] for r in js["rows"]])


def render_determinism(js: dict) -> str:
    """``experiments.bench.determinism``: repeats bit for bit, and the deterministic-ops cost
    (steady-state median against the same workload with XLA's defaults)."""
    default = {r["workload"]: r.get("median_s") for r in js["rows"] if r["mode"] == "default"}
    header = ["workload", "XLA_FLAGS", "seeds", "env steps", "runs compared", "bit for bit",
              "compile s", "median s", "vs default"]  # fmt: skip
    rows = []
    for r in js["rows"]:
        if "error" in r:
            rows.append([r["workload"], r["xla_flags"] or "-", *["-"] * 6, f"error: {r['error']}"])
            continue
        base = default.get(r["workload"])
        ratio = f"{r['median_s'] / base:.2f}x" if base else "-"
        rows.append([r["workload"], f"`{r['xla_flags']}`" if r["xla_flags"] else "(defaults)",
                     r["seeds"], r["total_timesteps"], r["repeats"],
                     "yes" if r["bit_for_bit"] else f"no (max diff {r['max_abs_diff']:.3g})",
                     r["compile_s"], r["median_s"], ratio])  # fmt: skip
    earlier = js.get("earlier_commands") or []
    note = "".join(f"Rows kept from an earlier run: `{c}`.\n\n" for c in earlier)
    return note + table(header, rows)


def render_dp_solvers(js: dict) -> str:
    """The renderer of ``experiments.bench.dp_solvers`` (the section owns its tables)."""
    module = "experiments.bench.dp_solvers"
    try:
        fn = importlib.import_module(module).render_dp_solvers
    except (ImportError, AttributeError) as e:
        raise TableError(f"{module}.render_dp_solvers is needed: {type(e).__name__}: {e}") from e
    return fn(js)


def _budget():
    return importlib.import_module("experiments.bench.mjx_budget")


# Figures generated beside the tables: section -> (file under docs/figures, plotting function)
FIGURES: dict[str, tuple[str, Callable[[dict, Path], None]]] = {
    "mjx_ppo_ant": ("mjx_ppo_ant_curves.png", lambda js, path: _budget().plot_curves(js, path)),
    "mjx_ppo_humanoid": (
        "mjx_ppo_humanoid_curves.png",
        lambda js, path: _budget().plot_curves(js, path),
    ),
    "mjx_env_batch": (
        "mjx_env_batch.png",
        lambda js, path: importlib.import_module("experiments.bench.mjx_env_batch").plot(js, path),
    ),
}


def render_mjx_env_batch(js: dict) -> str:
    return table(["env", "impl", "variant", "peak env steps/s", "at envs", "saturation (90% of peak)"],
                 [[s["env"], s["impl"], "wrapped" if s["wrapped"] else "raw",
                   s["peak_env_steps_per_s"], s["peak_num_envs"], s["saturation_num_envs"]]
                  for s in js["summary"]])  # fmt: skip


RENDERERS: dict[str, Callable[[dict], str]] = {
    "rejax_ppo": lambda js: render_rejax(js, "ppo"),
    "rejax_dqn": lambda js: render_rejax(js, "dqn"),
    "ppo_schemes": render_ppo_schemes,
    "tabular": render_tabular,
    "workflow": render_workflow,
    "mjx_env": render_mjx_env,
    "mjx_env_batch": render_mjx_env_batch,
    "compile_cost": lambda js: importlib.import_module("experiments.bench.compile_cost").render(js),
    "mjx_ppo_ant": lambda js: _budget().render(js),
    "mjx_ppo_humanoid": lambda js: _budget().render(js),
    "mjx_sac": lambda js: _budget().render(js),
    "mjx_sac_walker2d": lambda js: _budget().render(js),
    "mjx_seeds": render_rows,
    "pqn": render_pqn,
    "suite": render_suite,
    "suite_robustness": render_suite_robustness,
    "vi_unroll": render_vi_unroll,
    "dp_solvers": render_dp_solvers,
    "dp_amg": render_rows,
    "test_run": render_test_run,
    "determinism": render_determinism,
}


def render_section(name: str, data: dict, device: str | None) -> str:
    renderer = RENDERERS.get(name, render_rows)
    parts = []
    for d in _devices(data, name, device):
        js = data[d][name]
        try:
            body = renderer(js)
        except TableError:
            raise
        except Exception as e:  # a field the renderer reads is missing or malformed
            raise TableError(f"table {name}: cannot render {js.get('_path')}: "
                             f"{type(e).__name__}: {e}") from e  # fmt: skip
        parts.append(caption(js, name) + "\n\n" + body)
    return "\n\n".join(parts) if parts else pending(name)


def target_cell(t: dict | None) -> str:
    """``met (1.23)``, ``missed (0.8)``, ``pending``; an inconclusive target names what it
    rests on: ``inconclusive, n=3 at 12% of the budget (216)``."""
    if not t:
        return "pending"
    if t["value"] is None:
        return t["status"]
    value = f"({fmt(t['value'])})"
    if t["status"] != "inconclusive":
        return f"{t['status']} {value}"
    seeds, asked = t.get("seeds"), t.get("seeds_asked")
    bits = [f"n={seeds}" + (f" of {asked} asked" if asked and (seeds or 0) < asked else "")]
    if t.get("budget_asked") and (t.get("budget") or 0) < t["budget_asked"]:
        bits.append(f"at {100 * (t.get('budget') or 0) / t['budget_asked']:.0f}% of the budget")
    return f"inconclusive, {' '.join(bits)} {value}"


def render_targets(data: dict, device: str | None = None) -> str:
    """Every target of :data:`EXPECTED_TARGETS` (plus any other a JSON reports), per device:
    value and met / missed / pending."""
    devices = [device] if device else sorted(data, key=lambda d: (d == "cpu", d))
    devices = [d for d in devices if any("targets" in js and not js.get("quick")
                                         for js in data.get(d, {}).values())]  # fmt: skip
    rows = []
    sections = list(EXPECTED_TARGETS) + sorted(
        {s for d in devices for s in data[d] if s not in EXPECTED_TARGETS}
    )
    for section in sections:
        keys = [(k, label, goal) for k, label, goal in EXPECTED_TARGETS.get(section, [])]
        for d in devices:
            found = data[d].get(section, {}).get("targets") or {}
            if not isinstance(found, dict):
                raise TableError(f"{data[d][section].get('_path')}: 'targets' must be an object "
                                 "{key: target}, not a " + type(found).__name__)  # fmt: skip
            for k, t in found.items():
                if k not in [x[0] for x in keys]:
                    keys.append((k, t.get("label", k), t.get("goal", "")))
        for key, label, goal in keys:
            cells = []
            for d in devices:
                js = data[d].get(section, {})
                t = None if js.get("quick") else (js.get("targets") or {}).get(key)
                cell = target_cell(t)
                cells.append(f"{cell}, incomplete run" if t and incomplete(js) else cell)
            rows.append([section, label, goal, *cells] if devices else [section, label, goal,
                                                                          "pending"])  # fmt: skip
    names = device_names(data, devices)
    head = ["section", "target", "goal", *(names or ["(no device measured yet)"])]
    return table(head, rows)


def measured_cell(js: dict) -> str:
    """``measured in 80.0 s``; a section resumed over several runs (``calls``) names them, as
    its ``elapsed_s`` is the last run's time only (``report.json`` has each run's)."""
    calls, t = js.get("calls", 1), js.get("elapsed_s")
    if isinstance(calls, int) and calls > 1:
        return f"measured over {calls} runs" + (f" (the last {fmt(t)} s)" if t else "")
    return f"measured in {fmt(t)} s" if t else "measured"


def render_sections() -> str:
    """Every section of the GPU report: what it measures, how to run it alone, whether it
    resumes, and its expected time on one H100 (``gpu_report.SECTIONS``)."""
    from experiments.bench.gpu_report import SECTIONS

    total = sum(s.expected_s for s in SECTIONS)
    return table(
        ["section", "what it measures", "run alone", "resumable", "expected time (one H100)"],
        [[f"`{s.name}`", s.about, f"`python -m {s.module} --out DIR`", s.resumable,
          f"about {s.expected_s} s" + (" (estimate)" if s.estimate else "")]
         for s in SECTIONS]
        + [["all", "the whole report", "`make bench-gpu`", "-",
            f"about {total:,} s ({total / 60:.0f} min)"]],
    )  # fmt: skip


def render_status(data: dict, bench_dir: Path) -> str:
    """Per section and device folder: measured (with its elapsed time) / error / skipped."""
    from experiments.bench.gpu_report import SECTIONS

    devices = sorted(data, key=lambda d: (d == "cpu", d))
    rows = []
    for s in SECTIONS:
        cells = []
        for d in devices:
            folder = Path(bench_dir) / d
            js = data[d].get(s.name)
            if js is not None and incomplete(js):
                cells.append("incomplete (stopped before its end)")
            elif js is not None:
                cells.append(measured_cell(js))
            elif (folder / f"{s.name}.error.json").exists():
                cells.append("error")
            elif (folder / f"{s.name}.skipped.json").exists():
                cells.append("skipped")
            else:
                cells.append("pending")
        rows.append([s.name, *cells])
    names = device_names(data, devices)
    return table(["section", *names], rows)


def render_mjx_expect(data: dict) -> str:
    """docs/mjx.md's expectations: the MJX PPO sections of the first GPU that has them."""
    names = ("mjx_ppo_ant", "mjx_ppo_humanoid")
    devices = [d for d in _devices(data, names[0], None) if d != "cpu"]
    if not devices:
        return pending(names[0])
    found = {n: data[devices[0]][n] for n in names if n in data[devices[0]]}
    return _budget().render_expectation(found)


def render(name: str, device: str | None, data: dict, bench_dir: Path) -> str:
    known = set(RENDERERS) | {s for d in data.values() for s in d}
    if name not in known and name not in OVERVIEWS:
        raise TableError(f"unknown table {name!r}: no renderer and no JSON of that name")
    try:
        if name == "targets":
            return render_targets(data, device)
        if name == "sections":
            return render_sections()
        if name == "status":
            return render_status(data, bench_dir)
        if name == "mjx_expect":
            return render_mjx_expect(data)
    except ImportError as e:  # the report's own module lists the sections
        raise TableError(f"table {name} needs experiments.bench.gpu_report: {e}") from e
    return render_section(name, data, device)


def regenerate(bench_dir: Path = ROOT / "benchmarks", docs: Path = ROOT / "docs",
               check: bool = False) -> list[Path]:  # fmt: skip
    """Rewrite every marked table in ``docs/*.md``; returns the files that changed."""
    bench_dir, docs = Path(bench_dir), Path(docs)
    data = load(bench_dir)
    new_texts = {}
    for path in sorted(docs.glob("*.md")):
        text = path.read_text()

        def sub(m: re.Match, path=path) -> str:
            try:
                body = render(m["name"], m["device"], data, bench_dir)
            except TableError as e:
                raise TableError(f"{path}: {e}") from e
            return f"{m['open']}\n{body}\n{m['close']}"

        new = MARKER.sub(sub, text)
        if new != text:
            new_texts[path] = new
    if not check:  # every table rendered: only now is any file written
        for path, new in new_texts.items():
            path.write_text(new)
        write_figures(data, docs / "figures")
    return list(new_texts)


def write_figures(data: dict, folder: Path) -> list[Path]:
    """Draw :data:`FIGURES` from the first device (GPUs first) holding each section."""
    written = []
    for section, (name, draw) in FIGURES.items():
        devices = _devices(data, section, None)
        if devices:
            folder.mkdir(parents=True, exist_ok=True)
            draw(data[devices[0]][section], folder / name)
            written.append(folder / name)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bench-dir", type=Path, default=ROOT / "benchmarks")
    p.add_argument("--docs", type=Path, default=ROOT / "docs")
    p.add_argument("--check", action="store_true", help="exit 1 if a table is out of date")
    args = p.parse_args(argv)
    try:
        changed = regenerate(args.bench_dir, args.docs, args.check)
    except TableError as e:
        print(f"make_tables: error: {e}", file=sys.stderr)
        return 2
    for path in changed:
        print(("out of date: " if args.check else "updated: ") + str(path))
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    sys.exit(main())
