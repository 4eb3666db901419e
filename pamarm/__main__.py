"""``python -m pamarm``: the same command line as the ``pamarm`` console script."""

from pamarm.cli import main

raise SystemExit(main())
