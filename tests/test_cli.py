"""The command line through its real entry point: a shortened default run, SIGKILL and resume, progress, bad input.

Subprocesses run ``python -m peridax`` (the same ``main`` as the ``peridax``
script) in float32, as a user would; they share a persistent compilation cache
so that only the first pays the compile.
"""

import contextlib
import fcntl
import os
import pty
import random
import resource
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

import h5py
import numpy as np
import pytest

import peridax as pdx
from peridax import cli, io

ROOT = Path(__file__).resolve().parents[1]
# the default scene, shortened: 20 x 20 nodes, an 8-bond stencil, 48 saves of 2 steps
SHORT = ["--set", "grid.shape=[20,20]", "--set", "material.horizon=0.06", "--set", "time.duration=1.5", "--set", "outputs.saves=48"]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([e["PYTHONPATH"]] if e.get("PYTHONPATH") else []))
    e["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax-cache"))
    e["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    return e


def _peridax(args, env, **kw):
    return subprocess.Popen([sys.executable, "-m", "peridax", *args], env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture(scope="module")
def reference(env, tmp_path_factory):
    """The uninterrupted shortened default run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    p = _peridax(["run", "--out", str(out), *SHORT], env)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    return out, stdout, stderr


def test_run_through_the_entry_point_writes_everything(reference):
    out, stdout, stderr = reference
    for name in ("results.h5", "results.xdmf", "fields.png", "crack.png", "energy.png", "residual.png"):
        assert (out / name).stat().st_size > 0, name
    for words in ("shear modulus G = 0.5236 Pa", "stable step", "48 saves", "energy balance: max |residual|", "crack length", "steps/s"):
        assert words in stdout, words
    assert stderr == ""  # not a terminal: no progress bar
    info = io.read_info(out, with_fields=False)
    assert info.status == "complete" and info.saves_completed == 49
    assert np.isfinite(pdx.io.load(out).u).all()


def _wait_for(path: Path, more_than: int, proc, timeout=240.0) -> bool:
    """Poll until the results file holds more than ``more_than`` saves; False if the process ended first."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            return False
        try:
            if (path / io.RESULTS).exists() and io.completed_saves(path) > more_than:
                return True
        except io.ResultsError:
            pass  # between the copy and the swap nothing is half-written, but the first file may not exist yet
        time.sleep(0.01)
    raise AssertionError("no progress")


def test_sigkill_at_random_points_then_resume_is_identical(reference, env, tmp_path):
    ref_dir, _, _ = reference
    ref = pdx.io.load(ref_dir)
    out, rng, kills, done = tmp_path / "run", random.Random(1234), 0, 0
    proc = _peridax(["run", "--out", str(out), *SHORT], env)
    while kills < 5:
        assert _wait_for(out, done, proc), "the run ended before it could be killed"
        time.sleep(rng.uniform(0.0, 0.12))
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
        kills += 1
        sol = pdx.io.load(out)  # opens, every time
        done = sol.t.shape[0]
        assert done == io.completed_saves(out) and 1 < done < ref.t.shape[0]
        for name in ("t", "u", "v", "kinetic", "potential", "collar_work"):
            np.testing.assert_array_equal(getattr(sol, name), getattr(ref, name)[:done], err_msg=name)  # only completed chunks
        np.testing.assert_array_equal(io.read_checkpoint(out).u, ref.u[done - 1])
        proc = _peridax(["resume", str(out)], env)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "resuming" in stdout
    final = pdx.io.load(out)
    for name in ("t", "u", "v", "kinetic", "potential", "work", "load_work", "collar_work"):
        np.testing.assert_array_equal(getattr(final, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(io.read_info(out).fields["damage"], io.read_info(ref_dir).fields["damage"])


def test_plot_redraws_figures(reference, tmp_path, capsys):
    out, _, _ = reference
    for png in out.glob("*.png"):
        png.unlink()
    assert cli.main(["plot", str(out), "--times", "0", "0.75"]) == 0
    assert {p.name for p in out.glob("*.png")} == {"fields.png", "crack.png", "energy.png", "residual.png"}


def test_resume_of_a_complete_run_does_nothing(reference, capsys):
    out, _, _ = reference
    assert cli.main(["resume", str(out)]) == 0
    assert "nothing to resume" in capsys.readouterr().out


def test_refuses_a_folder_holding_another_run(reference, capsys):
    out, _, _ = reference
    assert cli.main(["run", "--out", str(out), *SHORT]) == 1
    err = capsys.readouterr().err
    assert f"{out} already holds a run" in err and "--overwrite" in err


def test_unwritable_output_folder(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert cli.main(["run", "--out", str(tmp_path / "file" / "out"), *SHORT]) == 1
    assert "cannot write to the output folder" in capsys.readouterr().err


def test_bad_scene_fails_before_writing(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", "--out", str(out), *SHORT, "--set", "time.dt_fraction=2"]) == 2
    err = capsys.readouterr().err
    assert "time.dt_fraction: must be a finite number in (0, 1]" in err and not out.exists()


@pytest.mark.parametrize("command", ["resume", "plot"])
@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_damaged_results_give_clear_errors(reference, tmp_path, capsys, command, damage):
    out, _, _ = reference
    data = (out / io.RESULTS).read_bytes()
    (tmp_path / io.RESULTS).write_bytes(b"\0garbage" * 64 if damage == "garbage" else data[: len(data) // 3])
    assert cli.main([command, str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert str(tmp_path / io.RESULTS) in err and "truncated or corrupted" in err and "Traceback" not in err


def test_scenes_and_show(capsys):
    assert cli.main(["scenes"]) == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in ("mode3_edge_crack", "standing_wave", "nucleation"))
    assert cli.main(["show", "nucleation"]) == 0
    assert "[calibration]" in capsys.readouterr().out


@pytest.mark.parametrize("command", [[], ["run"], ["scenes"], ["show"], ["resume"], ["plot"]])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([*command, "--help"])
    assert info.value.code == 0 and "usage: peridax" in capsys.readouterr().out


@pytest.mark.parametrize("rows, columns", [(24, 100), (0, 0)])  # 0 x 0: a pseudo-terminal that reports no size
def test_progress_on_a_terminal_not_in_a_pipe(rows, columns):
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, columns, 0, 0))
    with os.fdopen(slave, "w") as terminal:
        bar = cli.progress(10, stream=terminal)
        bar.update(4)
        bar.close()
    shown = b""
    while select.select([master], [], [], 0.2)[0]:  # a pty hands its output over in pieces
        try:
            shown += os.read(master, 4096)
        except OSError:  # EIO: the terminal side is closed and drained
            break
    shown = shown.decode()
    os.close(master)
    assert "4/10" in shown and "step/s" in shown
    r, w = os.pipe()
    with os.fdopen(w, "w") as pipe:
        bar = cli.progress(10, stream=pipe)
        bar.update(4)
        bar.close()
    with os.fdopen(r) as pipe:
        assert pipe.read() == ""


def test_calibrate_command_prints_the_table_and_writes_a_scene_material(tmp_path):
    """`peridax calibrate` hits the discrete targets, and its TOML is a [material] table that scenes read."""
    from peridax import cli
    from peridax._scene import material

    out = tmp_path / "pmma.toml"
    args = ["calibrate", "--shear-modulus", "1.7e9", "--wave-speed", "1300", "--energy-release-rate", "400",
            "--horizon", "1e-3", "--spacing", "3.3333333333e-4", "--out", str(out)]
    assert cli.main(args) == 0
    mat = material(tomllib.loads(out.read_text()))
    grid = pdx.Grid((12, 12), 3.3333333333e-4)
    model = pdx.Model(mat, grid)
    assert float(model.shear_modulus) == pytest.approx(1.7e9, rel=1e-8)
    assert float(model.energy_release_rate) == pytest.approx(400, rel=1e-8)
    assert cli.main(args) == 1  # FILE exists: refused without --overwrite


@pytest.mark.parametrize("bad", [["--potential", "gauss"], ["--influence", "cubic"], ["--shear-modulus", "-1"]])
def test_calibrate_command_rejects_bad_input(bad, capsys):
    from peridax import cli

    args = ["calibrate", "--shear-modulus", "1e9", "--wave-speed", "1000", "--energy-release-rate", "10", "--horizon", "1e-3"]
    with pytest.raises(SystemExit) if bad[0] != "--shear-modulus" else contextlib.nullcontext():
        assert cli.main(args + bad) == 2
    assert bad[0].lstrip("-").replace("-", "_") in capsys.readouterr().err.replace("-", "_")


# -- output folders, locks, resume checks, interrupts, full disks -----------------------------------


def _interrupted_copy(reference, tmp_path, edit=None):
    """A copy of the reference run marked as interrupted, its stored scene optionally edited (``edit(text)``, hash kept or not)."""
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    with h5py.File(out / io.RESULTS, "a") as f:
        f.attrs["status"] = "running"
        if edit is not None:
            text, rehash = edit(f["scene"][()].decode())
            del f["scene"]
            f["scene"] = text
            if rehash:
                f.attrs["scene_sha256"] = io.scene_hash(text)
    return out


@pytest.mark.parametrize("name", ["/tmp/abs", "../../escape", "a/b", "two\nlines", "tab\there", ".."])
def test_run_refuses_a_scene_name_that_is_a_path(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    value = name.replace("\\", "\\\\").replace("\n", "\\n").replace("\t", "\\t")
    assert cli.main(["run", *SHORT, "--set", f'name="{value}"']) == 2
    err = capsys.readouterr().err
    assert "name: " in err and "plain folder name" in err
    assert list(tmp_path.iterdir()) == [] and not Path("/tmp/abs").exists()


def test_lock_refuses_a_resume_of_a_folder_a_live_process_holds(reference, tmp_path, capsys):
    out = _interrupted_copy(reference, tmp_path)
    code = "import sys, time; from peridax import _lock; _lock.acquire(sys.argv[1]); print('locked', flush=True); time.sleep(600)"
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert cli.main(["resume", str(out)]) == 1
        assert f"in use by another peridax process (pid {holder.pid} on host {socket.gethostname()})" in capsys.readouterr().err
        assert cli.main(["run", "--out", str(out), "--overwrite", *SHORT]) == 1
        assert f"pid {holder.pid}" in capsys.readouterr().err and (out / "energy.png").exists()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("edit, message", [
    (lambda t: (t.replace("shape = [20, 20]", "shape = [24, 24]"), False), "is not the"),
    (lambda t: (t.replace("saves = 48", "saves = 5"), True), "the scene plans 6 saves, the file 49"),
    (lambda t: (t.replace("shape = [20, 20]", "shape = [24, 24]"), True), "the checkpoint's u has shape (20, 20), the scene's grid (24, 24)"),
])
def test_resume_refuses_a_stored_scene_that_does_not_match_the_run(reference, tmp_path, capsys, edit, message):
    out = _interrupted_copy(reference, tmp_path, edit)
    assert io.read_info(out, with_fields=False).scene_text != io.read_info(reference[0], with_fields=False).scene_text  # the edit took
    assert cli.main(["resume", str(out)]) == 1
    err = capsys.readouterr().err
    assert "does not match the stored run, refusing to resume" in err and message in err
    assert io.completed_saves(out) == 49


def test_plot_refuses_times_outside_the_run_and_nan(reference, capsys):
    out, _, _ = reference
    assert cli.main(["plot", str(out), "--times", "-5", "1e9", "nan", "0.75"]) == 2
    err = capsys.readouterr().err
    assert "--times -5.0 1000000000.0 nan:" in err and "[0, 1.5] s" in err
    assert cli.main(["plot", str(out), "--times", "5", "-1"]) == 2


@pytest.mark.parametrize("command", ["resume", "plot"])
def test_resume_and_plot_of_damaged_metadata_name_the_file(reference, tmp_path, capsys, command):
    out = _interrupted_copy(reference, tmp_path)
    data = bytearray((out / io.RESULTS).read_bytes())
    at = data.find(io.FORMAT.encode()) - 24  # the global heap of the root's string attributes
    data[at : at + 4] = bytes(b ^ 0xFF for b in data[at : at + 4])
    (out / io.RESULTS).write_bytes(bytes(data))
    assert cli.main([command, str(out)]) == 1
    err = capsys.readouterr().err
    assert f"{out / io.RESULTS}: damaged results file" in err and "Traceback" not in err


def test_sigint_during_start_up_exits_130_in_one_line(env, tmp_path):
    """Ctrl-C once the results file exists (the model is being built and compiled): one line, status 130."""
    out = tmp_path / "run"
    proc = _peridax(["run", "--out", str(out), *SHORT], env)
    end = time.monotonic() + 120
    while not (out / io.RESULTS).exists() and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert "interrupted" in stderr


def test_run_under_a_file_size_limit_ends_with_a_clear_error(env, tmp_path):
    """A file-size limit below what the run needs: the documented message, exit status 1, no temporary file."""
    limit = 200 * 1024
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "peridax", "run", "standing_wave", "--out", str(out), "--set", "grid.shape=[24,24]", "--set", "outputs.saves=60",
                        "--set", "outputs.figures=false"], check=False, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300,
                       preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    assert p.returncode == 1, p.stderr
    assert "the file-size limit is reached" in p.stderr and "The file keeps the 0 saves completed before" in p.stderr
    assert "Traceback" not in p.stderr and not (out / (io.RESULTS + ".tmp")).exists()
    assert io.completed_saves(out) == 0 and io.read_info(out).status == "running"
