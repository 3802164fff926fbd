"""peridax's benchmarks: one script per study, each with ``main(argv=None)``, run by ``python -m benchmarks NAME``.

:func:`scripts` names them with the first line of each one's docstring, read from the source
(nothing is imported to list them).
"""

from __future__ import annotations

import ast
import pathlib

FOLDER = pathlib.Path(__file__).parent
NOT_SCRIPTS = ("__init__", "__main__")


def scripts() -> dict[str, str]:
    """Every script of the suite (module name) and its one-line description, in name order."""
    out = {}
    for path in sorted(FOLDER.glob("*.py")):
        if path.stem not in NOT_SCRIPTS:
            doc = ast.get_docstring(ast.parse(path.read_text())) or ""
            out[path.stem] = doc.strip().splitlines()[0] if doc.strip() else ""
    return out
