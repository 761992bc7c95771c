"""``python -m baselines`` is ``bimanual-bench-baselines``."""

from .cli import main

raise SystemExit(main())
