"""The settings advisor: a wave-speed recommendation checked by a run, monotone in the target, bad input, the CLI table."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax import cli, io

# the standing wave at eps = 1/8 on a short run: m = 2, 3 give 16² and 24² grids
SMALL = ("material.horizon=0.125", "grid.shape=[16, 16]", "time.duration=0.4", "outputs.saves=8")
FAST = dict(ratios=(2, 3), fractions=(0.9, 0.3), quadratures=("full_compatible",), dtypes=("float64",), rate=1e8)


@pytest.fixture(scope="module")
def wave():
    return pdx.scene.load("standing_wave", SMALL)


def test_wave_speed_recommendation_meets_its_target_in_a_run(wave):
    target = 0.005
    rec = pdx.limit.recommend(wave, {"wave_speed": target}, **FAST)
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


def test_a_tighter_target_is_never_cheaper(wave):
    loose = pdx.limit.recommend(wave, {"wave_speed": 0.05, "shear_modulus": 0.05}, **FAST)
    tight = pdx.limit.recommend(wave, {"wave_speed": 0.002, "shear_modulus": 0.05}, **FAST)
    assert tight.best.seconds >= loose.best.seconds
    assert tight.best.errors["wave_speed"] <= 0.002 < loose.best.errors["wave_speed"] or tight.best == loose.best
    assert [c.seconds for c in loose.candidates] == sorted(c.seconds for c in loose.candidates)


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
        pdx.limit.recommend(wave, targets, **kw)


def test_a_target_out_of_budget_is_refused_with_the_best_reachable_figure(wave):
    kw = {**FAST, "ratios": (2,), "rate": 1e3}  # a slow machine: every run is over 1 s
    with pytest.raises(ValueError, match=r"best reachable wave_speed inf .*cheapest setting that meets them needs"):
        pdx.limit.recommend(wave, {"wave_speed": 0.05}, budget={"seconds": 1.0}, **kw)
    with pytest.raises(ValueError, match=r"best reachable wave_speed [0-9.e-]+ \(target 1e-06\).*at any cost"):
        pdx.limit.recommend(wave, {"wave_speed": 1e-6}, **{**FAST, "ratios": (2,)})


def test_cli_prints_the_table(tmp_path, capsys):
    text = io.embedded_scene_text("standing_wave")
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
