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
from ..fracture import SAVED, CrackSet, crack_rows, crack_set, crack_speed
from ..integrate import MAX_ENERGY_RESIDUAL, RunError, simulate_chunks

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
    cracks = CrackTrack(setup, io.load(writer.path) if checkpoint else None)
    if checkpoint and writer.add_missing(cracks.done):  # a file written before the crack group existed
        print(f"{writer.path}: no crack group (an older peridax wrote it); written for the {len(cracks.t)} saved saves")
    try:
        for c, part in enumerate(chunks, start=start):
            fields, diagnostics = _diagnose(setup, part)
            crack = cracks.rows(part)
            writer.append(
                part,
                fields=fields,
                diagnostics=diagnostics,
                checkpoint=io.Checkpoint.after_chunk(part, c + 1, setup.steps_per_save, setup.key),
                crack=crack,
            )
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
    return _finish(setup, writer, wall, steps_run=(setup.saves - start) * S, cracks=cracks)


class CrackTrack:
    """The crack set at each save of a run, chained for irreversible runs: rows of the results file's ``crack`` group.

    ``speed`` of a chunk's rows uses the saves so far (a one-sided window at the newest);
    :meth:`speed` gives the final values once the run has ended. A resumed run rebuilds the
    chain from the committed saves ``done``; their rows (``crack/<name>``) are :attr:`done`.
    """

    MAX_TIPS = 8  # tip rows stored per save (tip_count holds the number found)

    def __init__(self, setup: _scene.Setup, done=None):
        self.setup = setup
        self.last: CrackSet | None = None
        self.t: list[float] = []
        self.length: list[float] = []
        self.done: dict[str, np.ndarray] = {}
        if done is not None:
            assert done.u is not None  # a results file holds u
            t = [float(s) for s in np.asarray(done.t)]
            self.done = {f"crack/{k}": v for k, v in self._rows([self._add(s, u) for s, u in zip(t, done.u)], t).items()}

    def _add(self, t: float, u):
        previous = self.last if self.setup.irreversible else None
        last = crack_set(self.setup.model, np.asarray(u), collar=_host(self.setup.collar_at(t)), previous=previous)
        self.last = last
        self.t.append(t)
        self.length.append(last.length)
        return last

    def rows(self, part) -> dict:
        t = [float(s) for s in np.asarray(part.t)]
        return self._rows([self._add(s, u) for s, u in zip(t, part.u)], t)

    def _rows(self, sets, t: list[float]) -> dict:
        return crack_rows(sets, t, self.MAX_TIPS) | {"speed": self.speed()[-len(t) :]}

    def speed(self) -> np.ndarray:
        return crack_speed(self.t, self.length)


def _host(a):
    return None if a is None else np.asarray(a, dtype=np.float64)


def _diagnose(setup: _scene.Setup, part) -> tuple[dict, dict]:
    """Requested derived fields and diagnostics at each save of a chunk."""
    names = setup.fields + setup.diagnostics
    values: dict[str, list] = {n: [] for n in names}
    for t, u in zip(np.asarray(part.t), part.u):  # bonds broken now (irreversible runs too: see the module doc)
        collar = setup.collar_at(float(t))
        for n in names:
            values[n].append(np.asarray(SAVED[n](setup.model, u, collar)))
    stacked = {n: np.stack(v) for n, v in values.items()}
    return {n: stacked[n] for n in setup.fields}, {n: stacked[n] for n in setup.diagnostics}


def _finish(setup: _scene.Setup, writer: io.ResultsWriter, wall: float, steps_run: int, cracks: CrackTrack) -> int:
    sol = io.load(writer.path)
    residual = float(np.max(np.abs(np.asarray(sol.energy_residual))))
    t_end = float(sol.t[-1])
    assert sol.u is not None  # a results file holds u
    broken = float(SAVED["crack_length"](setup.model, sol.u[-1], setup.collar_at(t_end)))
    speed = cracks.speed()
    crack = {"crack_length": cracks.length[-1], "crack_speed": float(speed[-1]), "all_broken_bonds_length": broken}
    writer.set_status("complete", rows={"crack/speed": speed}, energy_residual=residual, wall_time=wall, **crack)
    figures = redraw(setup, writer.path, np.asarray(sol.t), crack=cracks.last) if setup.scene.data["outputs"]["figures"] else []
    print(
        f"done: {steps_run} steps in {wall:.1f} s ({steps_run / max(wall, 1e-9):.0f} steps/s, compile included), t = {t_end:.4g} s"
    )
    print(f"  energy balance: max |residual| = {residual:.2e} of the energy scale")
    print("  " + constants_line(setup))
    for line in crack_summary(setup, cracks, broken):
        print("  " + line)
    print(f"  results: {writer.path}, {writer.path.with_name(io.XDMF)} (ParaView)")
    if figures:
        print("  figures: " + ", ".join(str(p.name) for p in figures))
    return 0


def constants_line(setup: _scene.Setup) -> str:
    """The constants the run has: the discrete model's ``G_h``, ``c_s,h = sqrt(G_h / rho)``, ``G_c,h``, beside the continuum ones."""
    d, U = describe(setup), {name: unit(name) for name in UNITS}
    return (
        f"constants of the run (discrete model on its grid): G_h = {d['discrete_shear_modulus']:.5g} {U['shear_modulus']}, "
        f"c_s,h = {d['discrete_wave_speed']:.5g} {U['wave_speed']}, G_c,h = {d['discrete_energy_release_rate']:.5g} "
        f"{U['energy_release_rate']} (continuum G = {d['shear_modulus']:.5g}, c_s = {d['wave_speed']:.5g}, "
        f"G_c = {d['energy_release_rate']:.5g})"
    )


def crack_summary(setup: _scene.Setup, cracks: CrackTrack, broken: float) -> list[str]:
    """The summary's crack lines: crack-set length from the first save to the last, tips, tip speed (m/s and v / c_s,h).

    Speeds are fractions of the discrete model's long-wave speed ``c_s,h = sqrt(G_h / rho)``, the
    shear wave speed the run has (the continuum ``c_s`` differs by the stencil's error in ``G_h``).
    """
    t, length, speed = cracks.t, cracks.length, cracks.speed()
    cs, tips = float(setup.model.wave_speed), cracks.last.tips if cracks.last is not None else np.zeros((0, 2))
    peak = int(np.argmax(speed))
    where = ", ".join(f"({x:.3f}, {y:.3f})" for x, y in tips) or "none"
    lines = [
        f"crack length (crack set): {length[0]:.4g} m at t = {t[0]:.4g} s -> {length[-1]:.4g} m at t = {t[-1]:.4g} s "
        f"(all broken bonds, crack_length: {broken:.4g} m)",
        f"crack tips at t = {t[-1]:.4g} s: {where} m",
        f"tip speed: {speed[-1]:.3g} m/s ({speed[-1] / cs:.3f} c_s,h) at the end; "
        f"fastest {speed[peak]:.3g} m/s ({speed[peak] / cs:.3f} c_s,h) at t = {t[peak]:.4g} s",
    ]
    if speed[peak] > cs:  # a mode III tip runs below c_s,h: the length grew by more than one tip can run
        lines.append(
            "  (faster than c_s,h: the crack set grew by more than a running tip can add, as when several cells break at once "
            "or a ligament fails; refine the grid or save more often to resolve the tip)"
        )
    return lines


def redraw(setup: _scene.Setup, results: Path, t: np.ndarray, times=None, crack=None) -> list[Path]:
    """The run's figures; ``crack`` the last save's crack set (default: rebuilt over the stored saves)."""
    from ..plots import draw

    collars = [setup.collar_at(float(s)) for s in t]
    crack = CrackTrack(setup, io.load(results)).last if crack is None else crack
    return draw(results, setup.model, collars, times or setup.scene.data["outputs"]["figure_times"] or None, crack)


# -- what is printed and stored about a run ---------------------------------------------------------


def create_writer(setup: _scene.Setup, out: Path, *, overwrite: bool = False) -> io.ResultsWriter:
    """The results writer of a run of ``setup`` in ``out``: its scene, constants, grid and planned saves."""
    return io.ResultsWriter.create(
        out,
        scene_text=setup.scene.text,
        name=setup.scene.name,
        info=describe(setup),
        grid=grid_record(setup),
        saves=setup.saves,
        overwrite=overwrite,
    )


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
        "discrete_wave_speed": float(model.wave_speed),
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
        f"  shear modulus G = {d['shear_modulus']:.5g} {U['shear_modulus']} (discrete G_h {d['discrete_shear_modulus']:.5g}), "
        f"wave speed c_s = {d['wave_speed']:.5g} {U['wave_speed']} (discrete c_s,h {d['discrete_wave_speed']:.5g}), "
        f"G_c = {d['energy_release_rate']:.5g} {U['energy_release_rate']} (discrete G_c,h {d['discrete_energy_release_rate']:.5g})"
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
