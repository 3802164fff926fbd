"""The run loop of ``peridax run`` and ``resume``: chunks into the results file, the summary, the figures, the header."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path
from typing import TextIO

import numpy as np
from tqdm import tqdm

from .. import io
from .. import scene as _scene
from .._units import UNITS, unit
from ..integrate._chunks import simulate_chunks
from ..integrate._simulate import MAX_ENERGY_RESIDUAL, RunError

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


def execute(setup: _scene.Setup, writer: io.ResultsWriter, checkpoint: io.Checkpoint | None) -> int:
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
    from ..plots import DIAGNOSTICS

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
    from ..plots import crack_length_of

    sol = io.load(writer.path)
    residual = float(np.max(np.abs(np.asarray(sol.energy_residual))))
    t_end = float(sol.t[-1])
    assert sol.u is not None  # a results file holds u
    length = float(crack_length_of(setup.model, sol.u[-1], setup.collar_at(t_end)))
    length0 = float(crack_length_of(setup.model, sol.u[0], setup.collar_at(float(sol.t[0]))))
    writer.set_status("complete", energy_residual=residual, crack_length=length, wall_time=wall)
    figures = redraw(setup, writer.path, np.asarray(sol.t)) if setup.scene.data["outputs"]["figures"] else []
    print(
        f"done: {steps_run} steps in {wall:.1f} s ({steps_run / max(wall, 1e-9):.0f} steps/s, compile included), t = {t_end:.4g} s"
    )
    print(f"  energy balance: max |residual| = {residual:.2e} of the energy scale")
    print(f"  crack length: {length0:.4g} m at t = 0 -> {length:.4g} m at t = {t_end:.4g} s")
    print(f"  results: {writer.path}, {writer.path.with_name(io.XDMF)} (ParaView)")
    if figures:
        print("  figures: " + ", ".join(str(p.name) for p in figures))
    return 0


def redraw(setup: _scene.Setup, results: Path, t: np.ndarray, times=None) -> list[Path]:
    from ..plots import draw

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


def grid_record(setup: _scene.Setup) -> dict:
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


def print_header(setup: _scene.Setup, out: Path) -> None:
    """The run's header: material, constants, grid, options and time stepping, units from :data:`peridax._units.UNITS`."""
    d, grid = describe(setup), setup.model.grid
    U = {name: unit(name) for name in UNITS}
    print(f"peridax run: {setup.scene.source} -> {out}")
    print(
        f"  material: {d['potential']} potential (f'(0) = {d['fp0']:.4g} {U['fp0']}, f_inf = {d['finf']:.4g} {U['finf']}), {d['influence']} influence, "
        f"horizon {d['horizon']:.4g} {U['horizon']} (m = {d['horizon'] / grid.spacing:.3g}), density {d['density']:.4g} {U['density']}"
    )
    print(
        f"  shear modulus G = {d['shear_modulus']:.5g} {U['shear_modulus']} (discrete {d['discrete_shear_modulus']:.5g}), wave speed c_s = {d['wave_speed']:.5g} {U['wave_speed']}, "
        f"G_c = {d['energy_release_rate']:.5g} {U['energy_release_rate']} (discrete {d['discrete_energy_release_rate']:.5g})"
    )
    print(
        f"  grid {grid.shape[0]} x {grid.shape[1]}, spacing {grid.spacing:.4g} {U['spacing']}, {grid.boundary} boundary"
        + (f", {int(np.sum(~grid.mask))} void nodes" if grid.is_masked else "")
    )
    data = setup.scene.data
    limits = _limits(setup.limits)
    print(
        f"  {data['quadrature']} quadrature, {len(data['notch'])} notch polyline(s), "
        f"{'irreversible' if setup.irreversible else 'reversible'} bonds; health limits: {limits}"
    )
    print(
        f"  stable step {d['stable_time_step']:.4g} {U['stable_time_step']}; dt = {setup.dt:.4g} {U['dt']} ({setup.dt / d['stable_time_step']:.3f} of it); "
        f"{setup.steps} steps, {setup.saves} saves of {setup.steps_per_save} steps",
        flush=True,
    )


def _limits(set_limits: dict) -> str:
    """The run's health limits as the header prints them: the energy alarm's default named, ``inf`` as off."""
    shown = [] if "max_energy_residual" in set_limits else [f"max_energy_residual = {MAX_ENERGY_RESIDUAL:g} (default)"]
    shown += [f"{k} = {v:g}" if v != float("inf") else f"{k} off" for k, v in set_limits.items()]
    return ", ".join(shown)
