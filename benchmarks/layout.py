"""The package's layout in figures: its public top-level names, its longest module, its modules per subpackage.

Public top-level names: ``peridax.__all__`` where defined, else ``dir(peridax)`` less
dunders, private names and modules. Lines are ``str.splitlines`` of each ``.py`` file
under ``peridax/``; a subpackage is a folder holding ``.py`` files.

    python -m benchmarks layout      # prints the figures, writes benchmarks/results/layout.json
"""

from __future__ import annotations

import collections
import pathlib
import types

from benchmarks import harness

LIMIT = 400  # lines: no module of peridax/ longer than this


def public_names(package) -> list[str]:
    """``package.__all__``, else its names that are neither dunders, private, nor modules (sorted)."""
    if hasattr(package, "__all__"):
        return sorted(package.__all__)
    return sorted(n for n in dir(package) if not n.startswith("_") and not isinstance(getattr(package, n), types.ModuleType))


def module_lines(root: pathlib.Path) -> dict[str, int]:
    """Lines of every ``.py`` file below ``root``, by path relative to ``root.parent``, longest first."""
    lines = {str(p.relative_to(root.parent)): len(p.read_text().splitlines()) for p in root.rglob("*.py")}
    return dict(sorted(lines.items(), key=lambda kv: (-kv[1], kv[0])))


def main(argv=None) -> dict:
    args = harness.parser(__doc__, "layout.json", quick="the same figures (reading files only)").parse_args(argv)
    import peridax

    root = pathlib.Path(peridax.__file__).parent
    names, lines = public_names(peridax), module_lines(root)
    per_package = collections.Counter(str(pathlib.Path(p).parent) for p in lines)
    longest = next(iter(lines.items()))
    over = {p: n for p, n in lines.items() if n > LIMIT}
    print(f"public top-level names of peridax: {len(names)}")
    print(
        f"longest module: {longest[0]} ({longest[1]} lines); over {LIMIT} lines: "
        + (", ".join(f"{p} ({n})" for p, n in over.items()) or "none")
    )
    print("modules per (sub)package: " + ", ".join(f"{p} {n}" for p, n in sorted(per_package.items())))
    return harness.write_json(
        args.out,
        {
            "top_level_names": len(names),
            "names": names,
            "longest_module": {"path": longest[0], "lines": longest[1]},
            "limit_lines": LIMIT,
            "modules_over_limit": over,
            "modules_per_package": dict(sorted(per_package.items())),
            "module_lines": lines,
        },
    )


if __name__ == "__main__":
    main()
