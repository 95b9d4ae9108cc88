"""``python -m jaxrl``: the ``jaxrl`` command line (see :mod:`jaxrl.cli`)."""

from jaxrl.cli import main

raise SystemExit(main())
