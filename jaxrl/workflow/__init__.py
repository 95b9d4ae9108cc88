"""The host-side workflow around the jittable library: everything here runs in Python on the
host, driving compiled programs and writing files.

* :mod:`jaxrl.workflow.sweep`: seed x hyperparameter sweeps as one program per structural
  group (:func:`~jaxrl.workflow.sweep.run_sweep`, :class:`~jaxrl.workflow.sweep.SweepResult`,
  :class:`~jaxrl.workflow.sweep.SegmentedSweep`).
* :mod:`jaxrl.workflow.run_dir`, :mod:`jaxrl.workflow.runs`, :mod:`jaxrl.workflow.summary`:
  run directories, their files and summaries.
* :mod:`jaxrl.workflow.checkpoint` (orbax), :mod:`jaxrl.workflow.progress`,
  :mod:`jaxrl.workflow.plotting`, :mod:`jaxrl.workflow.stats` (IQM and bootstrap CIs).

The command line (:mod:`jaxrl.cli`) is built on these. Nothing in the jittable library
(``jaxrl.dp``, ``jaxrl.tabular``, ``jaxrl.agents``, ``jaxrl.nets``, ...) imports this package.
"""
