"""The command line through its real entry point: a shortened default run, SIGKILL and resume, progress, bad input.

Subprocesses run ``python -m peridax`` (the same ``main`` as the ``peridax``
script) in float32, as a user would; they share a persistent compilation cache
so that only the first pays the compile.
"""

import fcntl
import os
import pty
import random
import re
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
SHORT = [
    "--set",
    "grid.shape=[20,20]",
    "--set",
    "material.horizon=0.06",
    "--set",
    "time.duration=1.5",
    "--set",
    "outputs.saves=48",
]


@pytest.fixture(scope="module")
def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([e["PYTHONPATH"]] if e.get("PYTHONPATH") else []))
    return e


def _peridax(args, env, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "peridax", *args],
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.fixture(scope="module")
def reference(env, tmp_path_factory):
    """The uninterrupted shortened default run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    p = _peridax(["run", "--out", str(out), *SHORT], env)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    return out, stdout, stderr


@pytest.mark.slow  # a shortened default run through the entry point
def test_run_through_the_entry_point_writes_everything(reference):
    out, stdout, stderr = reference
    for name in ("results.h5", "results.xdmf", "results.xdmf.h5", "fields.png", "crack.png", "energy.png", "residual.png"):
        assert (out / name).stat().st_size > 0, name
    for words in (
        "shear modulus G = 0.5236 Pa",
        "stable step",
        "48 saves",
        "energy balance: max |residual|",
        "crack length",
        "steps/s",
    ):
        assert words in stdout, words
    assert stderr == ""  # not a terminal: no progress bar
    # on this 20 x 20 grid (m = 1.2) the crack set grows by whole cells between saves: the fastest rate of
    # advance printed is above c_s, so the summary says why
    fastest = float(re.search(r"fastest \S+ m/s \((\S+) c_s,h\)", stdout).group(1))
    assert (fastest > 1.0) == ("faster than c_s,h" in stdout), stdout
    info = io.read_info(out, with_fields=False)
    assert info.status == "complete" and info.saves_completed == 49
    assert np.isfinite(pdx.io.load(out).u).all()


@pytest.mark.slow
def test_summary_prints_the_constants_the_run_has(reference):
    """The summary gives the discrete G_h, c_s,h, G_c,h (the run's) beside the continuum ones, and tip speeds in c_s,h.

    Printed to 5 significant digits (rel 1e-4 covers the rounding; the run is float32, the model
    here float64: 1e-6 apart). On this grid (m = 1.2) c_s,h is 30% below c_s.
    """
    _, stdout, _ = reference
    model = pdx.scene.load(None, tuple(SHORT[1::2])).model()
    number = r"([-+0-9.e]+)"
    line = re.search(
        rf"G_h = {number} Pa, c_s,h = {number} m/s, G_c,h = {number} J/m\^2 \(continuum G = {number}, c_s = {number}", stdout
    )
    assert line, stdout
    printed = [float(x) for x in line.groups()]
    expected = [
        model.shear_modulus,
        model.wave_speed,
        model.energy_release_rate,
        model.material.shear_modulus,
        model.material.wave_speed,
    ]
    np.testing.assert_allclose(printed, [float(x) for x in expected], rtol=1e-4)
    assert printed[1] < 0.75 * printed[4]
    speed, fraction = re.search(rf"fastest {number} m/s \({number} c_s,h\)", stdout).groups()
    # the speed is printed to 3 digits (rel 5e-3), the fraction to 3 decimals
    assert abs(float(fraction) - float(speed) / float(model.wave_speed)) <= 5e-3 * float(fraction) + 5e-4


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


@pytest.mark.slow  # a shortened default run through the entry point
def test_sigkill_at_random_points_then_resume_is_identical(reference, env, tmp_path):
    ref_dir, _, _ = reference
    ref = pdx.io.load(ref_dir)
    out, rng, kills, done = tmp_path / "run", random.Random(1234), 0, 0
    proc = _peridax(["run", "--out", str(out), *SHORT], env)
    while (
        kills < 2
    ):  # two kills at random points (the second of a resumed run); the statistics are python -m benchmarks robustness kill's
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


@pytest.mark.slow  # a shortened default run through the entry point
def test_plot_redraws_figures(reference, tmp_path, capsys):
    out, _, _ = reference
    for png in out.glob("*.png"):
        png.unlink()
    assert cli.main(["plot", str(out), "--times", "0", "0.75"]) == 0
    assert {p.name for p in out.glob("*.png")} == {"fields.png", "crack.png", "energy.png", "residual.png"}


@pytest.mark.slow  # a shortened default run through the entry point
def test_plot_writes_figures_without_a_display_under_an_interactive_backend(reference, env, tmp_path):
    """MPLBACKEND names an interactive backend and no display exists: ``peridax plot`` still writes the PNGs (Agg)."""
    out = tmp_path / "run"
    shutil.copytree(reference[0], out, ignore=shutil.ignore_patterns("*.png"))
    headless = {k: v for k, v in env.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = _peridax(["plot", str(out)], {**headless, "MPLBACKEND": "TkAgg"})
    _, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    assert {q.name for q in out.glob("*.png")} == {"fields.png", "crack.png", "energy.png", "residual.png"}


@pytest.mark.slow  # a shortened default run through the entry point
def test_resume_of_a_complete_run_does_nothing(reference, capsys):
    out, _, _ = reference
    assert cli.main(["resume", str(out)]) == 0
    assert "nothing to resume" in capsys.readouterr().out


@pytest.mark.slow  # a shortened default run through the entry point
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


@pytest.mark.slow  # a shortened default run through the entry point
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


@pytest.mark.parametrize("command", [["run"], ["scenes"], ["show"], ["resume"], ["plot"]])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([*command, "--help"])
    assert info.value.code == 0 and "usage: peridax" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [[], ["-h"], ["--help"]])
def test_peridax_alone_or_with_help_prints_the_help_and_succeeds(argv, capsys):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: peridax") and all(name in out for name in ("run", "scenes", "show", "resume", "calibrate"))


@pytest.mark.parametrize("flag", ["-V", "--version"])
def test_version_short_and_long(flag, capsys):
    assert cli.main([flag]) == 0
    assert capsys.readouterr().out.strip() == f"peridax {pdx.__version__}"


def _imported_modules(importtime: str) -> set[str]:
    """The modules named by ``python -X importtime`` (its stderr: ``import time: self | cumulative | name``)."""
    rows = [line.split("|") for line in importtime.splitlines() if line.startswith("import time:")]
    return {row[-1].strip() for row in rows if len(row) == 3}


@pytest.mark.parametrize("argv", [[], ["--help"], ["-V"], ["--version"]])
def test_help_and_version_do_not_import_jax(argv, env):
    """Answered from the standard library alone: neither jax nor numpy (nor the model) is imported."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "peridax", *argv],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("usage: peridax" if argv[:1] in ([], ["--help"]) else f"peridax {pdx.__version__}")
    modules = _imported_modules(done.stderr)
    assert "peridax" in modules and "argparse" in modules  # the listing is read
    heavy = {m for m in modules if m.split(".")[0] in ("jax", "jaxlib", "numpy", "equinox", "h5py", "matplotlib")}
    assert not heavy, sorted(heavy)[:10]


@pytest.mark.parametrize(
    "argv, typed, meant",
    [(["run", "mode3_edge_crak"], "mode3_edge_crak", "mode3_edge_crack"), (["show", "nucleaton"], "nucleaton", "nucleation")],
)
def test_a_mistyped_scene_name_gets_a_did_you_mean(argv, typed, meant, tmp_path, capsys):
    assert cli.main([*argv]) == 2
    err = capsys.readouterr().err
    assert f"{typed}: 1 error in the scene" in err and f"did you mean {meant!r}?" in err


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
    from peridax.scene import material

    out = tmp_path / "pmma.toml"
    args = [
        "calibrate",
        "--shear-modulus",
        "1.7e9",
        "--wave-speed",
        "1300",
        "--energy-release-rate",
        "400",
        "--horizon",
        "1e-3",
        "--spacing",
        "3.3333333333e-4",
        "--out",
        str(out),
    ]
    assert cli.main(args) == 0
    assert out.read_text().endswith("\n")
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
    with pytest.raises(SystemExit) as exit_:
        cli.main(args + bad)
    assert exit_.value.code == 2
    assert bad[0] in capsys.readouterr().err


CALIBRATE = ["calibrate", "--shear-modulus", "1.11e9", "--wave-speed", "966", "--energy-release-rate", "292", "--horizon", "1e-3"]


@pytest.mark.parametrize(
    "option", ["--shear-modulus", "--wave-speed", "--energy-release-rate", "--horizon", "--density", "--spacing"]
)
@pytest.mark.parametrize("value", ["-1.7e9", "-1e-3", "-.5", "0", "nan", "-inf", "inf", "ten"])
def test_calibrate_refuses_non_positive_numbers_naming_the_option_and_range(option, value, tmp_path, capsys):
    """Scientific negatives are values, not options; every bad number is refused before FILE is written."""
    out = tmp_path / "m.toml"
    with pytest.raises(SystemExit) as exit_:
        cli.main([*CALIBRATE, option, value, "--out", str(out)])
    err = capsys.readouterr()
    assert exit_.value.code == 2 and err.out == "" and not out.exists()
    assert f"argument {option}" in err.err and f"must be a finite number > 0, in (0, inf); got '{value}'" in err.err
    assert "expected one argument" not in err.err


def test_calibrate_without_targets_lists_the_options_it_has(capsys):
    assert cli.main(["calibrate", "--horizon", "1e-3"]) == 2
    err = capsys.readouterr().err
    assert "--shear-modulus, --wave-speed, --energy-release-rate" in err
    assert "dispersion" not in err and "shear_strength" not in err and "phase_speed" not in err


def test_calibrate_refuses_an_existing_out_before_printing(tmp_path, capsys):
    out = tmp_path / "m.toml"
    out.write_text("keep\n")
    assert cli.main([*CALIBRATE, "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and "exists; pass --overwrite" in captured.err and out.read_text() == "keep\n"
    assert cli.main([*CALIBRATE, "--out", str(out), "--overwrite"]) == 0
    text = out.read_text()
    assert text.endswith("\n") and 'quadrature = "partial_area"' in text


def test_readme_calibrate_example_is_pmma():
    """The README's command line uses PMMA's constants from pdx.materials (so its density is PMMA's)."""
    readme = (ROOT / "README.md").read_text()
    line = next(row for row in readme.splitlines() if row.startswith("peridax calibrate"))
    words = line.split()
    g, c = float(words[words.index("--shear-modulus") + 1]), float(words[words.index("--wave-speed") + 1])
    pmma = pdx.materials.get("pmma")
    assert g / c**2 == pytest.approx(pmma.density, rel=2e-3)  # 3 significant digits in the README
    assert g == pytest.approx(pmma.shear_modulus, rel=5e-3)


def test_help_has_no_markup(capsys):
    assert cli.main(["--help"]) == 0
    assert "``" not in capsys.readouterr().out
    for args in (["calibrate", "--help"], ["run", "--help"]):
        with pytest.raises(SystemExit):
            cli.main(args)
        assert "``" not in capsys.readouterr().out


NOTCHED = """
name = "notched"
quadrature = "partial_area_compatible"
irreversible = true
notch = [[[-0.1, 0.5], [0.35, 0.5]]]
[material]
potential = "exponential"
fp0 = 1.0
finf = 0.05
horizon = 0.075
[grid]
shape = [20, 20]
boundary = "dirichlet"
[loading.collar]
amplitude = 0.3
ramp = 0.4
[health]
max_displacement = 10.0
[time]
duration = 1.2
[outputs]
saves = 6
diagnostics = ["crack_length"]
figures = false
"""


@pytest.mark.slow
def test_notched_irreversible_scene_from_the_command_line_equals_python(tmp_path, capsys):
    """A TOML scene with a notch, irreversible bonds and the compatible quadrature: `peridax run` equals simulate (bitwise)."""
    (tmp_path / "notched.toml").write_text(NOTCHED)
    assert cli.main(["run", str(tmp_path / "notched.toml"), "--out", str(tmp_path / "run")]) == 0
    assert (
        "partial_area_compatible quadrature, 1 notch polyline(s), irreversible bonds; health limits: max_energy_residual = 1 (default), max_displacement = 10"
        in capsys.readouterr().out
    )
    ran = io.load(tmp_path / "run")
    scene = pdx.scene.load(str(tmp_path / "notched.toml"))
    sol = pdx.simulate(scene.model(), *scene.initial(), **scene.simulate_kwargs())
    for name in ("t", "u", "v", "kinetic", "potential", "dissipated"):
        assert np.array_equal(getattr(ran, name), getattr(sol, name)), name
    assert float(sol.dissipated[-1]) > 0  # bonds broke past the notch
    np.testing.assert_array_equal(io.read_checkpoint(tmp_path / "run").history, sol.history)
    lengths = io.read_info(tmp_path / "run").diagnostics["crack_length"]
    assert lengths[-1] > lengths[0] > 0  # the notch counts from the start; the crack grew


@pytest.mark.parametrize(
    "override, key",
    [
        ("time.duration=1e9", "time.duration"),
        ("time.duration=1e308", "time.duration"),
        ("loading.collar.amplitude=1e300", "loading.collar.amplitude"),
        ("initial.noise=1e300", "initial.noise"),
    ],
)
def test_values_the_run_cannot_represent_fail_before_any_file(tmp_path, capsys, override, key):
    out = tmp_path / "out"
    assert cli.main(["run", "--out", str(out), *SHORT, "--set", override]) == 2
    err = capsys.readouterr().err
    assert f"{key}: " in err and "Traceback" not in err and not out.exists()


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


@pytest.mark.slow  # a shortened default run through the entry point
def test_lock_refuses_a_resume_of_a_folder_a_live_process_holds(reference, tmp_path, capsys):
    out = _interrupted_copy(reference, tmp_path)
    code = "import sys, time; from peridax.io import _lock as _lock; _lock.acquire(sys.argv[1]); print('locked', flush=True); time.sleep(600)"
    holder = subprocess.Popen(
        [sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT))
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert cli.main(["resume", str(out)]) == 1
        assert f"in use by another peridax process (pid {holder.pid} on host {socket.gethostname()})" in capsys.readouterr().err
        assert cli.main(["run", "--out", str(out), "--overwrite", *SHORT]) == 1
        assert f"pid {holder.pid}" in capsys.readouterr().err and (out / "energy.png").exists()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow  # a shortened default run through the entry point
@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: (t.replace("shape = [20, 20]", "shape = [24, 24]"), False), "is not the"),
        (lambda t: (t.replace("saves = 48", "saves = 5"), True), "the scene plans 6 saves, the file 49"),
        (
            lambda t: (t.replace("shape = [20, 20]", "shape = [24, 24]"), True),
            "the checkpoint's u has shape (20, 20), the scene's grid (24, 24)",
        ),
    ],
)
def test_resume_refuses_a_stored_scene_that_does_not_match_the_run(reference, tmp_path, capsys, edit, message):
    out = _interrupted_copy(reference, tmp_path, edit)
    assert (
        io.read_info(out, with_fields=False).scene_text != io.read_info(reference[0], with_fields=False).scene_text
    )  # the edit took
    assert cli.main(["resume", str(out)]) == 1
    err = capsys.readouterr().err
    assert "does not match the stored run, refusing to resume" in err and message in err
    assert io.completed_saves(out) == 49


@pytest.mark.slow  # a shortened default run through the entry point
def test_plot_refuses_times_outside_the_run_and_nan(reference, capsys):
    out, _, _ = reference
    assert cli.main(["plot", str(out), "--times", "-5", "1e9", "nan", "0.75"]) == 2
    err = capsys.readouterr().err
    assert "--times -5.0 1000000000.0 nan:" in err and "[0, 1.5] s" in err
    assert cli.main(["plot", str(out), "--times", "5", "-1"]) == 2


@pytest.mark.slow  # a shortened default run through the entry point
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


@pytest.mark.slow  # a shortened default run through the entry point
def test_sigint_during_start_up_exits_130_in_one_line(env, tmp_path):
    """Ctrl-C once the results file exists (the model is being built and compiled): one line, status 130."""
    out = tmp_path / "run"
    proc = _peridax(["run", "--out", str(out), *SHORT], env)
    end = time.monotonic() + 120
    while not (out / io.RESULTS).exists() and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0 and "Exception ignored in" in stderr and "KeyboardInterrupt" in stderr:
        # Python swallows a KeyboardInterrupt raised inside a finalizer (a weakref callback during garbage
        # collection): that Ctrl-C is lost and the run completes. Not start-up; retried by the next run.
        pytest.skip("the signal landed in a finalizer, where Python ignores KeyboardInterrupt")
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert "interrupted" in stderr


@pytest.mark.slow  # a shortened default run through the entry point
def test_run_under_a_file_size_limit_ends_with_a_clear_error(env, tmp_path):
    """A file-size limit below what the run needs: the documented message, exit status 1, no temporary file."""
    limit = 200 * 1024
    out = tmp_path / "run"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "peridax",
            "run",
            "standing_wave",
            "--out",
            str(out),
            "--set",
            "grid.shape=[24,24]",
            "--set",
            "outputs.saves=60",
            "--set",
            "outputs.figures=false",
        ],
        check=False,
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)),
    )
    assert p.returncode == 1, p.stderr
    assert "the file-size limit is reached" in p.stderr and "The file keeps the 0 saves completed before" in p.stderr
    assert "Traceback" not in p.stderr and not (out / (io.RESULTS + ".tmp")).exists()
    assert io.completed_saves(out) == 0 and io.read_info(out).status == "running"
