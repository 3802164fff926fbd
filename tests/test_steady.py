"""A steadily running crack: speed fit, crack-line tip and the energy accounting per unit advance (docs/fracture.md)."""

import math

import numpy as np
import pytest

import peridax as pdx
from peridax.integrate._chunks import concatenate


def test_speed_fit_of_an_exact_line_is_exact():
    t = np.linspace(0.0, 4.0, 41)
    tip = 0.3 + 0.45 * t
    tip[:3] = np.nan  # saves without a tip are left out
    fit = pdx.fracture.tip_speed_fit(t, tip, x_from=1.0, x_to=1.8)
    inside = np.flatnonzero((tip >= 1.0) & (tip <= 1.8))
    assert fit["speed"] == pytest.approx(0.45, rel=1e-12)
    assert fit["intercept"] == pytest.approx(0.3, rel=1e-12)
    assert fit["residual"] < 1e-13
    np.testing.assert_array_equal(fit["saves"], inside)
    assert fit["x_window"] == (tip[inside[0]], tip[inside[-1]])


def test_speed_fit_residual_is_the_rms_of_the_deviation():
    t = np.arange(10.0)
    wiggle = 0.01 * (-1.0) ** np.arange(10)  # orthogonal to a line only approximately: compare with lstsq
    tip = 1.0 + 0.5 * t + wiggle
    fit = pdx.fracture.tip_speed_fit(t, tip, x_from=0.0, x_to=10.0)
    coef, *_ = np.linalg.lstsq(np.stack([t, np.ones_like(t)], 1), tip, rcond=None)
    assert fit["speed"] == pytest.approx(coef[0], rel=1e-12)
    assert fit["residual"] == pytest.approx(np.sqrt(np.mean((tip - coef[0] * t - coef[1]) ** 2)), rel=1e-10)


@pytest.fixture(scope="module")
def strip():
    """A small notched strip, irreversible bonds, collar ramped to twice the Griffith load, run in chunks."""
    scene = pdx.experiments.edge_crack_scene(
        resolution=12, width=2.0, notch_length=0.5, load=math.sqrt(2.0), ramp_time=0.5, duration=1.5, saves=6, irreversible=True
    )
    model, (u0, v0), kw = scene.model(), scene.initial(), scene.simulate_kwargs()
    parts, history = [], []
    for sol in pdx.integrate.simulate_chunks(
        model,
        u0,
        v0,
        dt=kw["dt"],
        chunks=kw["steps"] // kw["save_every"],
        steps_per_chunk=kw["save_every"],
        boundary_displacement=kw["boundary_displacement"],
        irreversible=True,
    ):
        history += [np.zeros(np.shape(sol.history))] if not history else []
        parts.append(sol)
        history.append(np.asarray(sol.history))
    return model, concatenate(parts), np.stack(history), kw["boundary_displacement"]


@pytest.mark.slow
def test_energy_parts_sum_to_the_run_energy(strip):
    """line + off_line + wake + ahead = kinetic + stored + dissipated at every save (an identity: round-off)."""
    model, sol, history, collar = strip
    xc = model.collar_coordinates()
    crosses, where = pdx.fracture.line_bonds(model, line_y=0.5)
    for i in range(len(sol.t)):
        g = collar(sol.t[i], xc)
        tip = pdx.fracture.line_tip(model, sol.u[i], line_y=0.5)
        line = crosses & (where < tip)
        parts = pdx.fracture.energy_partition(model, sol.u[i], sol.v[i], collar=g, history=history[i], tip=tip, line=line)
        total = float(sol.kinetic[i] + sol.potential[i] + sol.dissipated[i])
        assert parts["total"] == pytest.approx(total, rel=1e-9, abs=1e-15)
        assert parts["line"] >= 0 and parts["off_line"] >= 0
    assert float(sol.dissipated[-1]) > 0  # bonds did break: the history and line parts were exercised
    by_crack_set = pdx.fracture.energy_partition(model, sol.u[-1], sol.v[-1], collar=g, history=history[-1], tip=tip)
    assert by_crack_set["total"] == pytest.approx(total, rel=1e-9)


def test_steady_crack_per_advance_closes_on_the_released_energy(strip):
    """line + off_line + wake = released + drift (slopes of parts summing to the total); the drift is the run's energy error."""
    model, sol, history, collar = strip
    out = pdx.fracture.steady_crack(model, sol, history=history, collar=collar, line_y=0.5, x_from=0.0, x_to=2.0)
    per = out["per_advance"]
    assert per["sum"] == pytest.approx(per["released"] + per["drift"], rel=1e-9)
    total = np.asarray(sol.kinetic + sol.potential + sol.dissipated)[out["fit"]["saves"]]
    np.testing.assert_allclose(out["parts"]["total"], total, rtol=1e-9)
    # the notch is open at every save (its faces count), so the tip never lies behind it
    assert np.all(out["tip"] >= 0.5)


def test_line_tip_of_an_opened_field():
    h = 1.0 / 16
    material = pdx.calibrate(shear_modulus=1.0, energy_release_rate=0.01, horizon=3 * h, density=1.0).material
    model = pdx.Model(material, pdx.Grid((32, 16), h, boundary="dirichlet"))
    x = np.asarray(model.grid.coordinates())
    jump = 10 * float(np.max(pdx.fracture.bond_critical_stretch(model)))
    u = np.where(x[..., 0] < 0.75, 0.5 * jump * np.sign(x[..., 1] - 0.5), 0.0)
    assert pdx.fracture.line_tip(model, u, line_y=0.5) == pytest.approx(0.75, abs=1e-12)
    u[3, :8] = u[3, 8:] = 0.0  # one closed face behind the tip (shorter than eps): bridged
    assert pdx.fracture.line_tip(model, u, line_y=0.5) == pytest.approx(0.75, abs=1e-12)
    crosses, where = pdx.fracture.line_bonds(model, line_y=0.5)
    assert np.all(np.isfinite(where[crosses])) and not np.any(np.isfinite(where[~crosses]))


def test_bad_input_is_refused_naming_the_argument(strip):
    model, sol, history, collar = strip
    t = np.arange(5.0)
    with pytest.raises(ValueError, match="x_from"):
        pdx.fracture.tip_speed_fit(t, t, x_from=3.0, x_to=1.0)
    with pytest.raises(ValueError, match="holds 1 saves"):
        pdx.fracture.tip_speed_fit(t, t, x_from=0.5, x_to=1.5)
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        pdx.fracture.tip_speed_fit(t[::-1], t, x_from=0.0, x_to=5.0)
    with pytest.raises(ValueError, match="tip"):
        pdx.fracture.tip_speed_fit(t, t[:3], x_from=0.0, x_to=5.0)
    with pytest.raises(ValueError, match="line_y"):
        pdx.fracture.line_tip(model, sol.u[0], line_y=0.51)
    with pytest.raises(ValueError, match="u"):
        pdx.fracture.energy_partition(model, sol.u[0][:-1], sol.v[0], tip=1.0)
    with pytest.raises(ValueError, match="tip"):
        pdx.fracture.energy_partition(model, sol.u[0], sol.v[0], tip=float("nan"))
    with pytest.raises(ValueError, match="history"):
        pdx.fracture.steady_crack(model, sol, history=history[:-1], collar=collar, line_y=0.5, x_from=0.0, x_to=2.0)
    with pytest.raises(ValueError, match="parts"):
        pdx.fracture.energy_per_advance(t, {"line": t}, [0, 1, 2])
