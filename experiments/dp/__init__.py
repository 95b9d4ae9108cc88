"""Dynamic programming experiments: ``python -m experiments.dp.solve`` (what ``make run`` runs)
solves the textbook MDPs with ``jaxrl.dp``, checks the books' numbers and batch-solves Garnet
MDPs."""

__all__: list[str] = []
