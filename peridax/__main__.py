"""``python -m peridax``: the same command line as ``peridax``."""

from .cli import main

raise SystemExit(main())
