"""The peridax command: run scenes, list and show them, resume interrupted runs, redraw figures, calibrate.

The usage and the commands are in :mod:`peridax.cli._usage` (``peridax --help`` prints them);
``peridax`` alone prints the help too, with exit status 0. This module imports the standard
library only: :func:`main` answers the help and the version before importing the commands,
which import jax and the model.
"""

from __future__ import annotations

import argparse
import sys

from ._usage import answer_without_the_library, shadowed_message, shadowing_folder

__all__ = ["main", "describe", "progress"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``peridax`` and ``python -m peridax``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    folder = shadowing_folder()
    if folder is not None:  # the package's own modules would fail to import, in a circular import
        print(shadowed_message(folder), file=sys.stderr)
        return 2
    answered = answer_without_the_library(argv)
    if answered is not None:
        return answered
    # Imported here, not at the top, for start-up time: the commands import jax and the model
    # (a second or more), which the help and the version do without.
    from ._commands import dispatch

    return dispatch(argv)


def _parser() -> argparse.ArgumentParser:
    """The full parser of ``peridax``, every command's options included (imports the library)."""
    from ._commands import parser  # here, not at the top: start-up time, as in main

    return parser()


def __getattr__(name: str):
    """``describe`` and ``progress`` of the run loop, imported on first use (start-up time, as in main)."""
    if name in ("describe", "progress"):
        from . import _execute

        return getattr(_execute, name)
    raise AttributeError(f"module 'peridax.cli' has no attribute {name!r}")
