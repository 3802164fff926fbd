"""A Ctrl-C while the command line starts (``import peridax``: jax, jaxlib) exits at once: status 130, one line.

Imported first by ``peridax/__init__.py``. Python's own handler raises ``KeyboardInterrupt`` wherever
the import happens to be, which prints a traceback of tens of lines; when ``peridax`` is the
program being run (the ``peridax`` command or ``python -m peridax``), this module installs a handler
that writes one line and exits with 130 (nothing has been written yet: no file to clean up).
:func:`peridax.cli.main` restores Python's handler once start-up is over, so that a Ctrl-C during
a run is handled there (committed chunks kept, the resume hint printed). In a library import it does nothing.

``peridax`` alone, ``peridax --help`` and ``peridax --version`` are answered here, before jax is
imported (:func:`peridax.cli.answer_without_the_library`): the process prints and exits. The module
belongs to the command line's layer (it reads ``peridax.cli``'s face), imported by the top level only.
"""

from __future__ import annotations

import os
import signal
import sys

MESSAGE = "peridax: interrupted during start-up; nothing was written\n"


def is_command_line() -> bool:
    """True when the program is ``peridax`` (its console script) or ``python -m peridax``."""
    argv = list(getattr(sys, "orig_argv", []))
    run_as_module = any(a == "-m" and b == "peridax" for a, b in zip(argv, argv[1:]))
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    return run_as_module or script in ("peridax", "peridax.exe", "peridax-script.py")


def _interrupted(signum, frame) -> None:
    os.write(2, MESSAGE.encode())
    os._exit(130)


def install() -> None:
    """Answer the help and the version, else exit cleanly on SIGINT until :func:`done` (only when peridax is the program)."""
    if is_command_line():
        _answer_help_and_version()
        signal.signal(signal.SIGINT, _interrupted)


def _answer_help_and_version() -> None:
    """``peridax``, ``peridax --help``, ``peridax --version``: print and exit now, before jax is imported."""
    # Imported here, only when peridax is the program: the usage imports the standard library only,
    # and a library import never reads the command line.
    from .cli import answer_without_the_library

    status = answer_without_the_library(sys.argv[1:])
    if status is not None:
        sys.stdout.flush()
        raise SystemExit(status)


def done() -> None:
    """Start-up is over: Ctrl-C raises ``KeyboardInterrupt`` again (handled by the command line)."""
    if signal.getsignal(signal.SIGINT) is _interrupted:
        signal.signal(signal.SIGINT, signal.default_int_handler)


install()
