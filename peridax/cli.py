"""The peridax command: run scenes, list and show them, resume interrupted runs, redraw figures, calibrate.

    peridax run [SCENE] [--out DIR] [--set key=value ...] [--overwrite]
    peridax scenes
    peridax show SCENE
    peridax resume DIR
    peridax plot DIR [--times T ...]
    peridax calibrate --shear-modulus G --wave-speed C --energy-release-rate GC --horizon EPS [...]

SCENE is the name of an embedded scene (see: peridax scenes) or a TOML file;
without one, run runs the mode III edge crack. The saved damage and crack length
count the bonds broken at each save (past the critical stretch now, or cut by a notch),
also in irreversible runs, where counting every bond that ever passed critical would add
the whole process zone swept by the tip.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import TextIO

import numpy as np
from tqdm import tqdm

from . import __version__, io
from . import scene as _scene
from .integrate._chunks import simulate_chunks
from .integrate._simulate import RunError
from .scene._errors import SceneError

INTERRUPTED = "peridax: interrupted; every committed chunk is kept (`peridax resume DIR` continues a run that had started)"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``peridax`` and ``python -m peridax``; returns the exit status."""
    args = _parser().parse_args(_numbers_as_values(sys.argv[1:] if argv is None else argv))
    try:
        return args.command(args)
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
    except SceneError as e:
        print(f"peridax: error in the scene: {e}", file=sys.stderr)
        return 2
    except (io.ResultsError, RunError) as e:
        print(f"peridax: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # a figure or sidecar that cannot be written
        print(f"peridax: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 1


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="peridax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"peridax {__version__}")
    sub = p.add_subparsers(title="commands", metavar="COMMAND", required=True)
    run = sub.add_parser(
        "run",
        help="run a scene (default: the mode III edge crack)",
        description="Run a scene and write results.h5, results.xdmf and figures into DIR.",
    )
    run.add_argument(
        "scene",
        nargs="?",
        default=None,
        metavar="SCENE",
        help="embedded scene name or TOML file (default: %(default)s -> mode3_edge_crack)",
    )
    run.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scene name>)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key, e.g. --set grid.shape=[64,64] (TOML value syntax)",
    )
    run.add_argument("--overwrite", action="store_true", help="replace a run already in DIR")
    run.set_defaults(command=cmd_run)
    scenes = sub.add_parser("scenes", help="list the embedded scenes", description="List the embedded scenes.")
    scenes.set_defaults(command=cmd_scenes)
    show = sub.add_parser(
        "show",
        help="print a scene's TOML (to copy and edit)",
        description="Print an embedded scene, a scene file, or the scene stored in a results folder.",
    )
    show.add_argument("scene", metavar="SCENE", help="embedded scene name, TOML file, or results folder")
    show.set_defaults(command=cmd_show)
    resume = sub.add_parser(
        "resume",
        help="continue an interrupted run",
        description="Continue the run in DIR from its last completed chunk (bit for bit what the uninterrupted run computes).",
    )
    resume.add_argument("directory", metavar="DIR", help="folder holding results.h5")
    resume.set_defaults(command=cmd_resume)
    plot = sub.add_parser(
        "plot",
        help="redraw the figures of a run",
        description="Redraw fields.png, crack.png, energy.png and residual.png from DIR/results.h5.",
    )
    plot.add_argument("directory", metavar="DIR", help="folder holding results.h5")
    plot.add_argument("--times", type=float, nargs="+", metavar="T", help="times (s) of the field snapshots")
    plot.set_defaults(command=cmd_plot)
    _calibrate_parser(sub)
    return p


def _calibrate_parser(sub) -> None:
    from ._potentials import POTENTIALS
    from ._stencil import QUADRATURES

    c = sub.add_parser(
        "calibrate",
        help="fit f'(0), f_inf (and density) to measured constants",
        description="Fit the material to a shear modulus, wave speed and fracture energy (SI units), for the "
        "continuum model or, with --spacing, for the discrete model on a grid of that spacing; print the "
        "targets, fitted parameters, residuals and identifiability, and optionally write the [material] table of a scene.",
    )
    c.add_argument("--shear-modulus", type=_positive, metavar="G", help="shear modulus G (Pa)")
    c.add_argument("--wave-speed", type=_positive, metavar="C", help="shear wave speed c_s (m/s); fixes the density with G")
    c.add_argument("--energy-release-rate", type=_positive, metavar="GC", help="critical energy release rate G_c (J/m^2)")
    c.add_argument("--horizon", type=_positive, required=True, metavar="EPS", help="horizon eps (m)")
    c.add_argument("--density", type=_positive, metavar="RHO", help="density (kg/m^3), when no wave speed is given")
    c.add_argument("--potential", default="exponential", choices=sorted(POTENTIALS), help="bond potential (default: %(default)s)")
    c.add_argument(
        "--influence", default="linear", choices=["constant", "linear"], help="influence function J (default: %(default)s)"
    )
    c.add_argument("--spacing", type=_positive, metavar="H", help="calibrate the discrete model on a grid of this spacing (m)")
    c.add_argument(
        "--quadrature",
        default="partial_area",
        choices=QUADRATURES,
        help="quadrature of the discrete model (default: %(default)s)",
    )
    c.add_argument("--out", metavar="FILE", help="write the fitted [material] table (TOML) to FILE")
    c.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")
    c.set_defaults(command=cmd_calibrate)


_CALIBRATE_NUMBERS = ("--shear-modulus", "--wave-speed", "--energy-release-rate", "--horizon", "--density", "--spacing")
_TARGETS = ("--shear-modulus", "--wave-speed", "--energy-release-rate")
_NEGATIVE = re.compile(r"-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|-(inf|infinity|nan)", re.IGNORECASE)


def _numbers_as_values(argv: list[str]) -> list[str]:
    """``--horizon -1e-3`` as ``--horizon=-1e-3``: argparse takes ``-1e-3`` for an option, and its error would not say the range."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] in _CALIBRATE_NUMBERS and _NEGATIVE.fullmatch(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def _positive(text: str) -> float:
    """An argparse type: a finite number > 0 (argparse names the option in its error)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, in (0, inf); got {text!r}")
    return value


# -- commands ---------------------------------------------------------------------------------------


def cmd_calibrate(args) -> int:
    from ._grid import Grid
    from .calibration._calibrate import calibrate
    from .calibration._report import calibration_table, fit_to_toml

    targets = {
        "shear_modulus": args.shear_modulus,
        "wave_speed": args.wave_speed,
        "energy_release_rate": args.energy_release_rate,
    }
    if all(v is None for v in targets.values()):
        print(f"peridax calibrate: error: give at least one target: {', '.join(_TARGETS)}", file=sys.stderr)
        return 2
    if args.out and Path(args.out).exists() and not args.overwrite:
        raise io.ResultsError(f"{args.out}: exists; pass --overwrite to replace it")
    grid = None
    try:
        if args.spacing is not None:
            # G_h and G_c,h depend on m = eps / h alone: a grid a few horizons wide suffices
            n = max(8, int(math.ceil(4 * args.horizon / args.spacing)))
            grid = Grid((n, n), args.spacing, boundary="periodic")
        fit = calibrate(
            **targets,
            horizon=args.horizon,
            density=args.density,
            potential=args.potential,
            influence=args.influence,
            grid=grid,
            quadrature=args.quadrature,
        )
    except (ValueError, TypeError) as e:
        print(f"peridax calibrate: error: {e}", file=sys.stderr)
        return 2
    print(calibration_table(fit))
    if args.out:
        io.write_text(args.out, fit_to_toml(fit), overwrite=args.overwrite)
        print(f"\nwrote the [material] table to {args.out}")
    return 0 if fit.converged else 1


def cmd_scenes(args) -> int:
    for name in io.embedded_scenes():
        scene = _scene.load(name)
        print(f"{name:24s} {scene.data['description']}")
    return 0


def cmd_show(args) -> int:
    if Path(args.scene).is_dir():
        print(io.read_info(Path(args.scene), with_fields=False).scene_text, end="")
    elif args.scene in io.embedded_scenes():
        print(io.embedded_scene_text(args.scene), end="")
    else:
        print(io.read_scene_file(args.scene), end="")
    return 0


def cmd_run(args) -> int:
    scene = _scene.load(args.scene, tuple(args.overrides))
    _check_name(scene)
    setup = _scene.build(scene)
    out = Path(args.out) if args.out else Path("runs") / scene.name
    writer = io.ResultsWriter.create(
        out,
        scene_text=scene.text,
        name=scene.name,
        info=describe(setup),
        grid=_grid_record(setup),
        saves=setup.saves,
        overwrite=args.overwrite,
    )
    _print_header(setup, out)
    return _execute(setup, writer, checkpoint=None)


def _check_name(scene: _scene.Scene) -> None:
    """The scene name names the default output folder ``runs/<name>``: one plain path component only."""
    name = scene.name
    bad = (
        not name
        or name in (".", "..")
        or "/" in name
        or "\\" in name
        or os.sep in name
        or any(ord(c) < 32 or ord(c) == 127 for c in name)
    )
    if bad:
        why = f"{name!r} must be a plain folder name (no path separators, '..', absolute paths or control characters): runs/<name> is the default output folder"
        raise SceneError(scene.source, [("name", why)])


def cmd_resume(args) -> int:
    directory = Path(args.directory)
    writer = io.ResultsWriter.reopen(directory)  # the folder's lock first: nothing else may write while we read
    try:
        info = io.read_info(directory, with_fields=False)
        if info.status == "complete":
            print(f"{info.path}: the run is complete ({info.saves_completed} saves); nothing to resume")
            writer.close(xdmf=False)
            return 0
        setup = _scene.build(_scene.parse(info.scene_text, f"{info.path}:/scene"))
        checkpoint = io.read_checkpoint(directory) if info.saves_completed else None
        _check_resumable(info, setup, checkpoint)
    except BaseException:
        writer.close(xdmf=False)
        raise
    done = checkpoint.chunk if checkpoint else 0
    print(f"resuming {info.path} at save {done} of {setup.saves} (step {done * setup.steps_per_save} of {setup.steps})")
    return _execute(setup, writer, checkpoint=checkpoint)


def _check_resumable(info: io.RunInfo, setup: _scene.Setup, checkpoint: io.Checkpoint | None) -> None:
    """Refuse a stored scene that does not describe the stored run (edited, swapped, or another run's)."""
    stored = info.attrs.get("scene_sha256")
    problems = (
        []
        if stored == io.scene_hash(info.scene_text)
        else [f"the scene's hash {io.scene_hash(info.scene_text)[:12]}... is not the {str(stored)[:12]}... stored at `run` time"]
    )
    expected = {"dt": setup.dt, "steps_per_save": setup.steps_per_save, "steps": setup.steps}
    problems += [
        f"{k} = {setup_value!r} from the scene, {info.material.get(k)!r} stored"
        for k, setup_value in expected.items()
        if info.material.get(k) != setup_value
    ]
    if info.saves_planned != setup.saves + 1:
        problems.append(f"the scene plans {setup.saves + 1} saves, the file {info.saves_planned}")
    if checkpoint is not None:
        if np.shape(checkpoint.u) != tuple(setup.model.grid.shape):
            problems.append(
                f"the checkpoint's u has shape {np.shape(checkpoint.u)}, the scene's grid {tuple(setup.model.grid.shape)}"
            )
        if not 0 < checkpoint.chunk <= setup.saves or checkpoint.chunk != info.saves_completed - 1:
            problems.append(
                f"the checkpoint is at chunk {checkpoint.chunk} with {info.saves_completed} saves of {setup.saves + 1}"
            )
    if problems:
        raise io.ResultsError(
            f"{info.path}: the stored scene does not match the stored run, refusing to resume: " + "; ".join(problems)
        )


def cmd_plot(args) -> int:
    directory = Path(args.directory)
    info = io.read_info(directory, with_fields=False)
    setup = _scene.build(_scene.parse(info.scene_text, f"{info.path}:/scene"))
    sol = io.load(directory)
    t_end = float(sol.t[-1])
    bad = [t for t in args.times or [] if not 0.0 <= t <= t_end]
    if bad:
        print(
            f"peridax plot: error: --times {' '.join(map(str, bad))}: each time must lie in [0, {t_end:.6g}] s (the saved run)",
            file=sys.stderr,
        )
        return 2
    paths = _draw(setup, info.path, np.asarray(sol.t), args.times)
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


# -- the run loop -----------------------------------------------------------------------------------


def progress(total: int, initial: int = 0, stream: TextIO | None = None) -> tqdm:
    """Progress bar over steps (steps/s, ETA; simulated time as postfix), shown only when ``stream`` is a terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        size = os.get_terminal_size(stream.fileno())
    except (OSError, ValueError, AttributeError):
        size = os.terminal_size((0, 0))
    sized = min(size) > 0  # some ptys report 0 x 0, which tqdm would take as "no room for a bar"
    return tqdm(
        total=total,
        initial=initial,
        unit="step",
        file=stream,
        disable=not stream.isatty(),
        leave=True,
        dynamic_ncols=sized,
        ncols=None if sized else 80,
        nrows=None if sized else 24,
    )


def _execute(setup: _scene.Setup, writer: io.ResultsWriter, checkpoint: io.Checkpoint | None) -> int:
    """Run the remaining chunks into ``writer``, then finish; the folder's lock is released whatever happens."""
    try:
        status = _loop(setup, writer, checkpoint)
    except BaseException:
        with contextlib.suppress(io.ResultsError):  # the sidecar is best effort once the run has failed
            writer.close()
        raise
    writer.close()
    return status


def _loop(setup: _scene.Setup, writer: io.ResultsWriter, checkpoint: io.Checkpoint | None) -> int:
    S, start = setup.steps_per_save, (checkpoint.chunk if checkpoint else 0)
    u, v = (checkpoint.u, checkpoint.v) if checkpoint else (setup.u0, setup.v0)
    work = (checkpoint.load_work, checkpoint.collar_work) if checkpoint else (0.0, 0.0)
    chunks = simulate_chunks(
        setup.model,
        u,
        v,
        dt=setup.dt,
        chunks=setup.saves,
        steps_per_chunk=S,
        start_chunk=start,
        work_so_far=work,
        body_force=setup.body_force,
        boundary_displacement=setup.boundary_displacement,
        irreversible=setup.irreversible,
        history0=checkpoint.history if checkpoint else None,
        **setup.limits,
    )
    wall = time.perf_counter()
    bar = progress(setup.steps, start * S)
    try:
        for c, part in enumerate(chunks, start=start):
            fields, diagnostics = _diagnose(setup, part)
            writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=_checkpoint(setup, part, c + 1))
            bar.update(S)
            bar.set_postfix_str(f"t = {float(part.t[-1]):.4g} s", refresh=False)
    except RunError as e:
        bar.close()
        writer.set_status("failed", error=str(e))
        raise
    except KeyboardInterrupt:
        bar.close()
        print(
            f"\ninterrupted; the completed chunks are saved: continue with `peridax resume {writer.directory}`", file=sys.stderr
        )
        return 130
    bar.close()
    wall = time.perf_counter() - wall
    return _finish(setup, writer, wall, steps_run=(setup.saves - start) * S)


def _diagnose(setup: _scene.Setup, part) -> tuple[dict, dict]:
    """Requested derived fields and diagnostics at each save of a chunk."""
    from .plots import DIAGNOSTICS

    names = setup.fields + setup.diagnostics
    values: dict[str, list] = {n: [] for n in names}
    for t, u in zip(np.asarray(part.t), part.u):  # bonds broken now (irreversible runs too: see the module doc)
        collar = setup.collar_at(float(t))
        for n in names:
            values[n].append(np.asarray(DIAGNOSTICS[n](setup.model, u, collar)))
    stacked = {n: np.stack(v) for n, v in values.items()}
    return {n: stacked[n] for n in setup.fields}, {n: stacked[n] for n in setup.diagnostics}


def _checkpoint(setup: _scene.Setup, part, chunks_done: int) -> io.Checkpoint:
    return io.Checkpoint(
        u=np.asarray(part.u[-1]),
        v=np.asarray(part.v[-1]),
        chunk=chunks_done,
        step=chunks_done * setup.steps_per_save,
        time=float(part.t[-1]),
        load_work=float(part.load_work[-1]),
        collar_work=float(part.collar_work[-1]),
        key=np.asarray(setup.key),
        history=None if part.history is None else np.asarray(part.history),
    )


def _finish(setup: _scene.Setup, writer: io.ResultsWriter, wall: float, steps_run: int) -> int:
    from .plots import crack_length_of

    sol = io.load(writer.path)
    residual = float(np.max(np.abs(np.asarray(sol.energy_residual))))
    t_end = float(sol.t[-1])
    assert sol.u is not None  # a results file holds u
    length = float(crack_length_of(setup.model, sol.u[-1], setup.collar_at(t_end)))
    length0 = float(crack_length_of(setup.model, sol.u[0], setup.collar_at(float(sol.t[0]))))
    writer.set_status("complete", energy_residual=residual, crack_length=length, wall_time=wall)
    figures = _draw(setup, writer.path, np.asarray(sol.t)) if setup.scene.data["outputs"]["figures"] else []
    print(
        f"done: {steps_run} steps in {wall:.1f} s ({steps_run / max(wall, 1e-9):.0f} steps/s, compile included), t = {t_end:.4g} s"
    )
    print(f"  energy balance: max |residual| = {residual:.2e} of the energy scale")
    print(f"  crack length: {length0:.4g} m at t = 0 -> {length:.4g} m at t = {t_end:.4g} s")
    print(f"  results: {writer.path}, {writer.path.with_name(io.XDMF)} (ParaView)")
    if figures:
        print("  figures: " + ", ".join(str(p.name) for p in figures))
    return 0


def _draw(setup: _scene.Setup, results: Path, t: np.ndarray, times=None) -> list[Path]:
    from .plots import draw

    collars = [setup.collar_at(float(s)) for s in t]
    return draw(results, setup.model, collars, times or setup.scene.data["outputs"]["figure_times"] or None)


# -- what is printed and stored about a run ---------------------------------------------------------


def describe(setup: _scene.Setup) -> dict:
    """Material constants, discrete constants and time stepping of a setup (stored in /material)."""
    m, model = setup.model.material, setup.model
    return {
        "potential": type(m.potential).__name__,
        "influence": type(m.influence).__name__,
        "fp0": float(m.potential.fp0),
        "finf": float(m.potential.finf),
        "horizon": float(m.horizon),
        "density": float(m.density),
        "shear_modulus": float(m.shear_modulus),
        "wave_speed": float(m.wave_speed),
        "energy_release_rate": float(m.energy_release_rate),
        "discrete_shear_modulus": float(model.shear_modulus),
        "discrete_energy_release_rate": float(model.energy_release_rate),
        "stable_time_step": setup.stable_time_step,
        "dt": setup.dt,
        "steps": setup.steps,
        "steps_per_save": setup.steps_per_save,
    }


def _grid_record(setup: _scene.Setup) -> dict:
    grid = setup.model.grid
    x = np.asarray(grid.coordinates(), np.float64)
    return {
        "shape": grid.shape,
        "spacing": grid.spacing,
        "boundary": grid.boundary,
        "x": x[:, 0, 0],
        "y": x[0, :, 1],
        "xy": x.reshape(-1, 2),
        "mask": grid.mask.astype(np.uint8),
    }


def _print_header(setup: _scene.Setup, out: Path) -> None:
    d, grid = describe(setup), setup.model.grid
    print(f"peridax run: {setup.scene.source} -> {out}")
    print(
        f"  material: {d['potential']} potential (f'(0) = {d['fp0']:.4g}, f_inf = {d['finf']:.4g}), {d['influence']} influence, "
        f"horizon {d['horizon']:.4g} m (m = {d['horizon'] / grid.spacing:.3g}), density {d['density']:.4g} kg/m^3"
    )
    print(
        f"  shear modulus G = {d['shear_modulus']:.5g} Pa (discrete {d['discrete_shear_modulus']:.5g}), wave speed c_s = {d['wave_speed']:.5g} m/s, "
        f"G_c = {d['energy_release_rate']:.5g} J/m^2 (discrete {d['discrete_energy_release_rate']:.5g})"
    )
    print(
        f"  grid {grid.shape[0]} x {grid.shape[1]}, spacing {grid.spacing:.4g} m, {grid.boundary} boundary"
        + (f", {int(np.sum(~grid.mask))} void nodes" if grid.is_masked else "")
    )
    data = setup.scene.data
    limits = ", ".join(f"{k} = {v:g}" for k, v in setup.limits.items()) or "none"
    print(
        f"  {data['quadrature']} quadrature, {len(data['notch'])} notch polyline(s), "
        f"{'irreversible' if setup.irreversible else 'reversible'} bonds; health limits: {limits}"
    )
    print(
        f"  stable step {d['stable_time_step']:.4g} s; dt = {setup.dt:.4g} s ({setup.dt / d['stable_time_step']:.3f} of it); "
        f"{setup.steps} steps, {setup.saves} saves of {setup.steps_per_save} steps",
        flush=True,
    )
