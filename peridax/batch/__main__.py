"""``python -m peridax.batch --processes N -- script.py ARGS``: the launcher of :mod:`peridax.batch._launch`."""

import sys

from ._launch import main

sys.exit(main())
