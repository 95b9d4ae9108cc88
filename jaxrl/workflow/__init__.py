"""The host-side workflow around the jittable library: everything here runs in Python on the
host, driving compiled programs and writing files.

* :mod:`jaxrl.workflow.sweep`: seed x hyperparameter sweeps as one program per structural
  group (:func:`~jaxrl.workflow.sweep.run_sweep`, :class:`~jaxrl.workflow.sweep.SweepResult`,
  :class:`~jaxrl.workflow.sweep.SegmentedSweep`).
* :mod:`jaxrl.workflow.build`: a run's environment, learner and sweep from its spec;
  :mod:`jaxrl.workflow.policy`: a run directory's trained policies (:func:`jaxrl.load_policy`,
  ``jaxrl eval``).
* Run directories and their files: :mod:`~jaxrl.workflow.run_dir`, :mod:`~jaxrl.workflow.spec`
  (``config.yaml``), :mod:`~jaxrl.workflow.coercion` (its values against a config's type
  hints), :mod:`~jaxrl.workflow.metrics_csv`, :mod:`~jaxrl.workflow.summary`,
  :mod:`~jaxrl.workflow.atomic_io` (atomic writes, the leaf below them all) and
  :mod:`~jaxrl.workflow.runs` (all of these in one import, and ``environment.json``).
* :mod:`jaxrl.workflow.checkpoint` (orbax), :mod:`jaxrl.workflow.progress`,
  :mod:`jaxrl.workflow.plotting`, :mod:`jaxrl.workflow.stats` (IQM and bootstrap CIs).

The command line (:mod:`jaxrl.cli`) is built on these and nothing here imports it; nothing in
the jittable library (``jaxrl.dp``, ``jaxrl.tabular``, ``jaxrl.agents``, ``jaxrl.nets``, ...)
imports this package.
"""
