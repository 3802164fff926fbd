"""A Ctrl-C while the command line starts (importing jax) exits with 130 and one line, no traceback."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.mark.parametrize("delay", [0.5, 1.5, 3.0])
def test_sigint_during_start_up_exits_130_with_one_line(delay):
    p = subprocess.Popen(
        [sys.executable, "-m", "peridax", "scenes"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT
    )
    time.sleep(delay)
    if p.poll() is not None:  # start-up already over (a fast machine): nothing to interrupt
        pytest.skip(f"the command finished within {delay} s")
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    if "mode3_edge_crack" in out:  # the command had done its work: the signal met the interpreter's shutdown
        pytest.skip(f"start-up was over within {delay} s")
    assert p.returncode == 130, err
    assert "Traceback" not in err and err.strip().count("\n") == 0 and err.startswith("peridax: interrupted"), err


def test_a_library_import_keeps_pythons_handler():
    # the handler the child starts with (a parent may ignore SIGINT, as pytest-xdist's workers do) stays
    code = "import signal; before = signal.getsignal(signal.SIGINT); import peridax; print(signal.getsignal(signal.SIGINT) is before)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert out.stdout.strip() == "True", out.stderr


def test_after_start_up_the_command_line_handles_ctrl_c_itself():
    """``main`` restores Python's handler: a Ctrl-C in a command raises KeyboardInterrupt, which main turns into 130."""
    code = (
        "import signal, peridax.cli as c, peridax._startup as s\n"
        "signal.signal(signal.SIGINT, s._interrupted)\n"
        "c.main(['scenes'])\n"
        "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "True", out.stderr
