"""Kernel counts of a compiled XLA program, per loop: what a GPU launches per iteration.

``loop_kernels(compiled)`` parses the optimised HLO text (``compiled.as_text()``) into its
computations and walks the entry computation: every instruction that launches work (a
``fusion``, a ``custom-call`` such as cuBLAS, a lone elementwise op, a ``sort``, a
``copy``...) counts as one kernel; ``parameter``, ``tuple``, ``get-tuple-element``,
``bitcast``, ``constant`` launch nothing. The bodies of ``while`` loops (and the branches of
``conditional``) are counted separately, each as a :class:`Loop` with its own kernel count and
XLA's ``known_trip_count`` when it has one, so "kernels per environment step" is the count
of the loop whose trip count is the rollout length. Counts are static (an instruction in a
``while`` body runs once per iteration; a nested loop counts as one launch in its parent plus
its own loop entry; a ``conditional`` counts one launch plus its largest branch, and
:attr:`Loop.branches` lists those largest branches, e.g. an off-policy learner's gradient
update behind its ``learning_starts`` switch) and depend on the backend: compare libraries on
the same one. On CPU, XLA lowers every PRNG call (threefry) to a small ``while`` loop of its
own (about ten launches), where GPUs get it unrolled and fused: PRNG-heavy programs count
more launches on CPU.
"""

from __future__ import annotations

import re
from typing import NamedTuple

_FREE = {"parameter", "tuple", "get-tuple-element", "bitcast", "constant", "after-all"}
_COMP = re.compile(r"^(ENTRY\s+)?%?([\w.\-]+)\s*\(.*\{\s*$")
_INSTR = re.compile(r"^(?:ROOT\s+)?%?[\w.\-]+\s*=\s*.*?\s([a-z][a-z0-9\-]*)\((.*)$")
_TRIP = re.compile(r'"known_trip_count":\{"n":"(\d+)"\}')
_REF = re.compile(r"(body|condition|true_computation|false_computation)=%?([\w.\-]+)")
_BRANCHES = re.compile(r"branch_computations=\{([^}]*)\}")


class Loop(NamedTuple):
    """One ``while`` loop: its body's kernels per iteration (condition included)."""

    name: str  # the body computation's name
    trip_count: int | None  # XLA's known_trip_count, if any
    kernels: int  # launches per iteration (a nested loop counts as 1)
    depth: int  # 1 = a loop of the entry computation
    ops: dict[str, int]  # launches by opcode (fusion, copy, ...; every conditional branch)
    branches: list[int]  # per conditional of the body (in order): its largest branch's kernels


def _computations(text: str) -> tuple[dict[str, list[str]], str]:
    comps: dict[str, list[str]] = {}
    entry, current = "", None
    for line in text.splitlines():
        s = line.strip()
        m = _COMP.match(s)
        if m and "=" not in s.split("(")[0]:
            current = m.group(2)
            comps[current] = []
            if m.group(1):
                entry = current
            continue
        if s == "}":
            current = None
        elif current is not None and s:
            comps[current].append(s)
    return comps, entry


def _count(
    name: str, comps: dict[str, list[str]], depth: int, loops: list[Loop], ops=None, branches=None
) -> int:
    """Kernels of computation ``name`` per execution; records the loops inside it (and, in
    ``ops``, the launches by opcode; in ``branches``, each conditional's largest branch)."""
    kernels = 0
    ops = {} if ops is None else ops
    branches = [] if branches is None else branches
    for s in comps.get(name, []):
        m = _INSTR.match(s)
        if not m:
            continue
        op, rest = m.group(1), m.group(2)
        if op in _FREE:
            continue
        kernels += 1
        ops[op] = ops.get(op, 0) + 1
        if op == "while":
            refs = dict(_REF.findall(rest))
            body, body_ops, body_branches = refs.get("body", ""), {}, []
            per_iter = _count(body, comps, depth + 1, loops, body_ops, body_branches) + _count(
                refs.get("condition", ""), comps, depth + 1, loops, body_ops, body_branches
            )
            trip = _TRIP.search(rest)
            trip_count = int(trip.group(1)) if trip else None
            loops.append(Loop(body, trip_count, per_iter, depth, body_ops, body_branches))
        elif op == "conditional":
            names = [n for k, n in _REF.findall(rest) if k.endswith("computation")]
            b = _BRANCHES.search(rest)
            if b:
                names += [x.strip().lstrip("%") for x in b.group(1).split(",")]
            largest = max((_count(n, comps, depth, loops, ops) for n in names), default=0)
            branches.append(largest)
            kernels += largest
        elif op == "call":
            callee = re.search(r"to_apply=%?([\w.\-]+)", rest)
            if callee:
                kernels += _count(callee.group(1), comps, depth, loops, ops, branches) - 1
    return kernels


def loop_kernels(compiled) -> dict:
    """``{"entry_kernels": int, "loops": [Loop as dict, ...]}`` of a compiled program."""
    comps, entry = _computations(compiled.as_text())
    loops: list[Loop] = []
    entry_kernels = _count(entry, comps, 1, loops)
    return {"entry_kernels": entry_kernels, "loops": [lp._asdict() for lp in loops]}


def kernels_per_iteration(counts: dict, trip_count: int) -> int | None:
    """Kernels per iteration of the innermost loop running ``trip_count`` times (None: none)."""
    hits = [lp for lp in counts["loops"] if lp["trip_count"] == trip_count]
    return max(hits, key=lambda lp: lp["depth"])["kernels"] if hits else None


__all__ = ["Loop", "kernels_per_iteration", "loop_kernels"]
