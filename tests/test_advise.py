"""The settings advisor: a wave-speed recommendation checked by a run, monotone in the target, the crack tip's
estimate from three tracks, bad input, the CLI table."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax import cli
from peridax.advise import _pilot

# the standing wave at eps = 1/8 on a short run: m = 2, 3 give 16² and 24² grids
SMALL = ("material.horizon=0.125", "grid.shape=[16, 16]", "time.duration=0.4", "outputs.saves=8")
FAST = dict(ratios=(2, 3), fractions=(0.9, 0.3), quadratures=("full_compatible",), dtypes=("float64",), rate=1e8)


@pytest.fixture(scope="module")
def wave():
    return pdx.scene.load("standing_wave", SMALL)


def test_wave_speed_recommendation_meets_its_target_in_a_run(wave):
    target = 0.005  # met at m = 2 (16², dt = 0.9 stable): the m = 3 candidates would only cost a build
    rec = pdx.advise.recommend(wave, {"wave_speed": target}, **{**FAST, "ratios": (2,)})
    best = rec.best
    assert best.errors["wave_speed"] <= target
    setup = pdx.scene.load("standing_wave", SMALL + best.overrides()).build()
    assert setup.steps == best.steps and tuple(setup.model.grid.shape) == best.shape
    sol = pdx.simulate(setup.model, setup.u0, setup.v0, **setup.simulate_kwargs())
    u0 = np.asarray(setup.u0)
    a = np.einsum("tij,ij->t", np.asarray(sol.u), u0) / np.sum(u0 * u0)  # = cos(W t) for the eigenmode
    k = pdx.limit.wave_vector(setup.model.grid, (1, 1))
    w = float(setup.model.material.dispersion(jnp.linalg.norm(k)))
    t = np.asarray(sol.t)
    inside = (w * t > 0.3) & (w * t < math.pi - 0.3)  # arccos is one-to-one and well conditioned there
    measured = np.arccos(a[inside]) / t[inside]
    # measured phase speed against the continuum's: within the target, and within 2% of the predicted error
    assert np.all(np.abs(measured / w - 1) <= target)
    np.testing.assert_allclose(np.abs(measured / w - 1), best.errors["wave_speed"], rtol=0.02)


@pytest.mark.parametrize("extra", [0, 1])
def test_the_cost_fit_recovers_synthetic_timings_exactly(extra):
    # t = t_call + steps t_step + saves t_save, sampled at the pilot's three calls (and one more):
    # least squares on exact data recovers the three to round-off
    t_call, t_step, t_save, bonds = 0.031, 2.5e-4, 6.2e-4, 16 * 16 * 12
    shapes = [(100, 1), (200, 1), (100, 10), (300, 30)][: 3 + extra]
    cost = _pilot.fit_cost([(n, k, t_call + n * t_step + k * t_save) for n, k in shapes], bonds)
    assert cost.call_s == pytest.approx(t_call, rel=1e-10)
    assert cost.rate == pytest.approx(bonds / t_step, rel=1e-10)
    assert cost.save_steps == pytest.approx(t_save / t_step, rel=1e-10)
    assert cost.seconds(4 * bonds, 50, 5) == pytest.approx(t_call + 4 * (50 * t_step + 5 * t_save), rel=1e-10)
    with pytest.raises(ValueError, match="need three calls with independent"):
        _pilot.fit_cost([(100, 1, 0.1), (200, 2, 0.2), (300, 3, 0.3)], bonds)


def test_bond_rates_measure_a_positive_finite_cost_and_the_candidates_use_it(wave):
    setup = pdx.advise._advise._setup(wave, 2, "full_compatible")  # one dtype: each (steps, saves) compiles
    costs, pilots = _pilot.bond_rates(setup, ("float64",), steps=100, saves=10, seconds=0.0, rounds=3)
    assert set(costs) == {"float64"} and len(pilots) == 3
    for c in costs.values():
        assert math.isfinite(c.rate) and c.rate > 0
        assert math.isfinite(c.call_s) and c.call_s >= 0 and math.isfinite(c.save_steps) and c.save_steps >= 0
    assert all(p.wall_s > 0 and p.shape == (16, 16) for p in pilots)
    rec = pdx.advise.recommend(wave, {"wave_speed": 0.05}, **{**FAST, "ratios": (2,), "rate": {"float64": costs["float64"]}})
    c, bonds = rec.best, 16 * 16 * len(setup.model.offsets)
    assert rec.cost == {"float64": costs["float64"]} and rec.rate == {"float64": costs["float64"].rate}
    assert c.seconds == costs["float64"].seconds(bonds, c.steps, setup.saves)


def test_a_tighter_target_is_never_cheaper(wave):
    loose = pdx.advise.recommend(wave, {"wave_speed": 0.05, "shear_modulus": 0.05}, **FAST)
    tight = pdx.advise.recommend(wave, {"wave_speed": 0.002, "shear_modulus": 0.05}, **FAST)
    assert tight.best.seconds >= loose.best.seconds
    assert tight.best.errors["wave_speed"] <= 0.002 < loose.best.errors["wave_speed"] or tight.best == loose.best
    assert [c.seconds for c in loose.candidates] == sorted(c.seconds for c in loose.candidates)


@pytest.mark.parametrize("order", [0.5, 1.0, 1.5, 1.99])
def test_tip_errors_of_tracks_converging_at_one_order_are_exact(order):
    # d_i(t) = d(t) + C h_i^p g(t), 0 <= g <= 1 peaking once: |d_i - d_j| = C (h_i^p - h_j^p) g, so the
    # observed order is p and each estimate is the true error C h_i^p max g / L, to round-off
    t = np.linspace(0.0, 3.0, 31)
    limit, g, c, length = 0.4 + 0.2 * t, np.exp(-((t - 1.2) ** 2)), 5.0, 0.7
    spacings = (1 / 32, 1 / 48, 1 / 64)
    tracks = [(t, limit + c * h**order * g) for h in spacings]
    p, errors = _pilot.tip_errors(tracks, spacings, length)
    assert p == pytest.approx(order, rel=1e-12)
    np.testing.assert_allclose(errors, [c * h**order * g.max() / length for h in spacings], rtol=1e-10)


def test_tip_errors_bound_tracks_whose_errors_peak_at_different_times():
    # the coarse track errs early, the finer ones late, at second order: D12 = e1 is not e1 - e2, and the
    # ratio D12 / D23 reads as an order above 2, kept at 2: each estimate bounds the true error
    t = np.linspace(0.0, 3.0, 61)
    spacings, length = (1 / 32, 1 / 48, 1 / 64), 0.7
    bumps = [np.exp(-((t - c) ** 2) / 0.05) for c in (0.8, 2.0, 2.0)]
    tracks = [(t, 0.4 + 0.2 * t + 5.0 * h**2 * b) for h, b in zip(spacings, bumps)]
    p, errors = _pilot.tip_errors(tracks, spacings, length)
    true = [5.0 * h**2 * b.max() / length for h, b in zip(spacings, bumps)]
    assert p == pytest.approx(2.0, abs=1e-12)
    assert all(e >= x * (1 - 1e-12) for e, x in zip(errors, true))


def test_crack_tip_needs_three_ratios():
    crack = pdx.scene.load("mode3_edge_crack")
    with pytest.raises(ValueError, match=r"ratios = \[2, 3\]: the crack tip's estimate needs at least three m"):
        pdx.advise.recommend(crack, {"crack_tip": 0.3}, ratios=(2, 3), rate=1e8)


@pytest.mark.parametrize(
    "targets, kw, match",
    [
        ({"speed": 0.01}, {}, "unknown target 'speed'; supported: wave_speed, energy_balance, crack_tip"),
        ({"wave_speed": 1.5}, {}, r"wave_speed = 1.5 must be a relative error in \(0, 1\)"),
        ({"wave_speed": 0.0}, {}, r"wave_speed = 0.0 must be"),
        ({"energy_balance": 1e-3}, {"pilot": False}, "pilot=False forbids"),
        ({"crack_tip": 0.05}, {}, "crack_tip needs a scene with a notch"),
        ({"wave_speed": 0.01}, {"budget": {"hours": 1}}, "unknown budget 'hours'"),
        ({"wave_speed": 0.01}, {"budget": {"seconds": -1}}, "budget seconds = -1 must be a positive number"),
        ({"wave_speed": 0.01}, {"dtypes": ("float16",)}, "dtypes"),
        ({"wave_speed": 0.01}, {"ratios": (1,)}, "ratios"),
        ({"wave_speed": 0.01}, {"fractions": (1.5,)}, "fractions"),
        ({"wave_speed": 0.01}, {"quadratures": ("simpson",)}, "quadratures"),
    ],
)
def test_bad_input_is_refused_naming_it(wave, targets, kw, match):
    with pytest.raises(ValueError, match=match):
        pdx.advise.recommend(wave, targets, **kw)


def test_a_target_out_of_budget_is_refused_with_the_best_reachable_figure(wave):
    kw = {**FAST, "ratios": (2,), "rate": 1e3}  # a slow machine: every run is over 1 s
    with pytest.raises(ValueError, match=r"best reachable wave_speed inf .*cheapest setting that meets them needs"):
        pdx.advise.recommend(wave, {"wave_speed": 0.05}, budget={"seconds": 1.0}, **kw)
    with pytest.raises(ValueError, match=r"best reachable wave_speed [0-9.e-]+ \(target 1e-06\).*at any cost"):
        pdx.advise.recommend(wave, {"wave_speed": 1e-6}, **{**FAST, "ratios": (2,)})


def test_cli_prints_the_table(tmp_path, capsys):
    text = pdx.scene.embedded_scene_text("standing_wave")
    for key, value in (("horizon = 0.046875", "horizon = 0.125"), ("shape = [64, 64]", "shape = [16, 16]")):
        assert key in text
        text = text.replace(key, value)
    path = tmp_path / "wave.toml"
    path.write_text(text)
    args = ["advise", str(path), "--target", "wave_speed=0.05", "--target", "shear_modulus=0.01"]
    fast = ["--ratios", "2", "--fractions", "0.9", "0.3", "--quadrature", "full_compatible", "--rate", "1e8"]
    assert cli.main(args + fast) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "wave_speed" in lines[0] and "shear_modulus" in lines[0] and "target" in lines[1]
    assert lines[2].startswith(" *  2     16x16         full_compatible")
    assert "run it: peridax run" in out and "--set grid.shape=[16, 16]" in out
    assert cli.main(["advise", str(path), "--target", "speed=0.1"]) == 2
    assert "supported: wave_speed, energy_balance" in capsys.readouterr().err
