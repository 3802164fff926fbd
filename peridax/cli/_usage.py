"""The command line's usage: its commands, the top-level parser, and the answers that need no library.

``peridax`` alone, ``peridax -h`` / ``--help`` and ``peridax -V`` / ``--version`` are answered
from this module, which imports the standard library and the version string only: called by
:mod:`peridax._startup` before ``peridax/__init__.py`` imports jax, they print at once instead of
after the second or more that importing jax and the model takes. The commands' own options list
the library's potentials, quadratures and advisor targets, so they are added later, by
:mod:`peridax.cli._commands`.
"""

from __future__ import annotations

import argparse
import sys

from .._version import __version__

USAGE = """\
The peridax command: run scenes, list and show them, resume interrupted runs, redraw figures, calibrate.

    peridax run [SCENE] [--out DIR] [--set key=value ...] [--overwrite]
    peridax scenes
    peridax show SCENE
    peridax resume DIR
    peridax plot DIR [--times T ...]
    peridax calibrate --shear-modulus G --wave-speed C --energy-release-rate GC --horizon EPS [...]
    peridax advise SCENE --target NAME=ERROR [...]

SCENE is the name of an embedded scene (see: peridax scenes) or a TOML file;
without one, run runs the mode III edge crack. The saved damage and crack length
count the bonds broken at each save (past the critical stretch now, or cut by a notch),
also in irreversible runs, where counting every bond that ever passed critical would add
the whole process zone swept by the tip. peridax alone prints this help (exit status 0).
"""

COMMANDS = (  # name, help, description, positional (name, metavar, help) or None
    (
        "run",
        "run a scene (default: the mode III edge crack)",
        "Run a scene and write results.h5, results.xdmf and figures into DIR.",
        None,
    ),
    ("scenes", "list the embedded scenes", "List the embedded scenes.", None),
    (
        "show",
        "print a scene's TOML (to copy and edit)",
        "Print an embedded scene, a scene file, or the scene stored in a results folder.",
        ("scene", "SCENE", "embedded scene name, TOML file, or results folder"),
    ),
    (
        "resume",
        "continue an interrupted run",
        "Continue the run in DIR from its last completed chunk (bit for bit what the uninterrupted run computes).",
        ("directory", "DIR", "folder holding results.h5"),
    ),
    (
        "plot",
        "redraw the figures of a run",
        "Redraw fields.png, crack.png, energy.png and residual.png from DIR/results.h5.",
        ("directory", "DIR", "folder holding results.h5"),
    ),
    (
        "calibrate",
        "fit f'(0), f_inf (and density) to measured constants",
        "Fit the material to a shear modulus, wave speed and fracture energy (SI units), for the "
        "continuum model or, with --spacing, for the discrete model on a grid of that spacing; print the "
        "targets, fitted parameters, residuals and identifiability, and optionally write the [material] table of a scene.",
        None,
    ),
    (
        "advise",
        "the cheapest m, quadrature, dt and dtype of a scene that meet error targets",
        "Predict error and cost (time, memory) of each setting of SCENE (m = horizon / h, quadrature, dt / stable step, "
        "dtype) from the model's error formulas and short pilot runs, and print the cheapest settings that meet every "
        "--target (its help names the targets).",
        ("scene", "SCENE", "embedded scene name or TOML file"),
    ),
)

HELP = ("-h", "--help")
VERSION = ("-V", "--version")


def top_level() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The parser of ``peridax`` and one subparser per command (name, help, positional; no options yet)."""
    p = argparse.ArgumentParser(prog="peridax", description=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-V", "--version", action="version", version=f"peridax {__version__}")
    sub = p.add_subparsers(title="commands", metavar="COMMAND", required=True)
    commands = {}
    for name, help, description, positional in COMMANDS:
        commands[name] = sub.add_parser(name, help=help, description=description)
        if positional:
            commands[name].add_argument(positional[0], metavar=positional[1], help=positional[2])
    return p, commands


def answer_without_the_library(argv: list[str]) -> int | None:
    """Print the help (no arguments, or ``-h`` / ``--help`` first) or the version (``-V`` / ``--version`` first).

    Returns the exit status, 0, once printed; ``None`` for any other command line (the commands need the library).
    """
    first = argv[0] if argv else HELP[0]
    if first in VERSION:
        print(f"peridax {__version__}")
        return 0
    if first in HELP:
        top_level()[0].print_help()
        return 0
    return None


def shadowing_folder() -> str | None:
    """The folder that ``import peridax`` found instead of the package, when it is an empty namespace package.

    A clone of the repository is a folder named ``peridax`` without ``__init__.py``: run from the folder
    holding it, Python imports it as a namespace package unless a later ``sys.path`` entry holds the
    package (setuptools' default editable install maps the package after that search, so it loses).
    """
    package = sys.modules.get("peridax")
    if package is None or getattr(package, "__file__", None) is not None:
        return None
    return ", ".join(getattr(package, "__path__", [])) or "?"


def shadowed_message(folder: str) -> str:
    """What to do when ``folder`` shadows the package (:func:`shadowing_folder`)."""
    return (
        f"peridax: error: 'import peridax' found the folder {folder} (no __init__.py: a clone of the repository?), "
        "not the package. Run from another folder, or install the clone with "
        "`pip install -e . --config-settings editable_mode=strict` (or `pip install .`), which put the package "
        "on sys.path so that it wins over such a folder"
    )
