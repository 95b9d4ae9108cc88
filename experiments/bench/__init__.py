"""Benchmarks: each module prints and saves JSON (and PNG) results; see docs/benchmarks.md.

The GPU report (:mod:`.gpu_report`) runs the sections listed in its ``SECTIONS``, each a module
run as ``python -m experiments.bench.<module> --out DIR [--quick]`` (:func:`.common.section_main`).
``vi_batch`` (``make bench``) and ``ppo_schemes`` have that command line too; ``scaling``
(several devices) takes its own flags through :mod:`experiments.cli`.
"""

__all__: list[str] = []
