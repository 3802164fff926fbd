"""``python -m benchmarks --list`` lists the scripts; ``python -m benchmarks NAME [args]`` runs one (``NAME --help``)."""

from __future__ import annotations

import importlib
import sys

from benchmarks import scripts


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    known = scripts()
    if not argv or argv[0] in ("--list", "-l", "--help", "-h"):
        width = max(map(len, known))
        print("python -m benchmarks NAME [--quick] [--out FILE] [args]   (NAME --help: its options)\n")
        print("\n".join(f"{name:<{width}}  {line}" for name, line in known.items()))
        return 0
    name, rest = argv[0], argv[1:]
    if name not in known:
        print(f"python -m benchmarks: no script {name!r}; the scripts are: {', '.join(known)} (see --list)", file=sys.stderr)
        return 2
    importlib.import_module(f"benchmarks.{name}").main(rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())
