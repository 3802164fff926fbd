"""Input-validation audit: every public constructor and function rejects bad arguments, naming them.

Each row of ``BAD`` is one call with one bad argument, the exception type it must raise and a
regex the message must match (the argument's name, and where useful the allowed range).
A new public function gets its rows here, one line each.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx

POT = pdx.Exponential(fp0=1.0, finf=0.05)
MAT = pdx.Material(potential=POT, influence=pdx.Linear(), horizon=1.5 / 16)
GRID = pdx.Grid((16, 16), 1.0 / 16)
MODEL = pdx.Model(MAT, GRID)
DIRICHLET = pdx.Model(MAT, pdx.Grid((16, 16), 1.0 / 16, boundary="dirichlet"))
U = jnp.zeros((16, 16))
CRACK = [[0.25, 0.5], [0.75, 0.5]]
NOT_A_NUMBER = ["1.0", None, True, 1j]


def sim(**kw):
    args = dict(model=MODEL, u0=U, v0=U, dt=1e-3, steps=4)
    args.update(kw)
    return pdx.simulate(args.pop("model"), args.pop("u0"), args.pop("v0"), **args)


def chunks(**kw):
    """simulate_chunks with one argument changed; refusals come at the call, before any chunk runs."""
    args = dict(dt=1e-3, chunks=2, steps_per_chunk=2)
    args.update(kw)
    return pdx.integrate.simulate_chunks(MODEL, U, U, **args)


LOCAL = pdx.limit.LocalModel(MAT, GRID)


def _potential_rows():
    rows = []
    for cls in (pdx.Exponential, pdx.Arctan, pdx.Rational):
        for name, other in (("fp0", "finf"), ("finf", "fp0")):
            for bad in (0.0, -1.0, np.nan, np.inf, [1.0, -1.0]):
                rows.append(
                    (f"{cls.__name__}({name}={bad})", lambda c=cls, n=name, o=other, b=bad: c(**{n: b, o: 1.0}), ValueError, name)
                )
            for bad in NOT_A_NUMBER:
                rows.append(
                    (
                        f"{cls.__name__}({name}={bad!r})",
                        lambda c=cls, n=name, o=other, b=bad: c(**{n: b, o: 1.0}),
                        TypeError,
                        name,
                    )
                )
    return rows


BAD = _potential_rows() + [
    # -- influence functions
    ("Polynomial([])", lambda: pdx.Polynomial([]), ValueError, "coeffs"),
    ("Polynomial(2-D)", lambda: pdx.Polynomial([[1.0]]), ValueError, "coeffs"),
    ("Polynomial(nan)", lambda: pdx.Polynomial([np.nan]), ValueError, "coeffs"),
    ("Polynomial(inf)", lambda: pdx.Polynomial([1.0, np.inf]), ValueError, "coeffs"),
    ("Polynomial(negative J)", lambda: pdx.Polynomial([1.0, -3.0]), ValueError, "coeffs.*>= 0"),
    ("Polynomial(zero)", lambda: pdx.Polynomial([0.0, 0.0]), ValueError, "coeffs.*positive"),
    ("Polynomial(str)", lambda: pdx.Polynomial("abc"), TypeError, "coeffs"),
    ("Polynomial(None)", lambda: pdx.Polynomial(None), TypeError, "coeffs"),
    ("Polynomial(complex)", lambda: pdx.Polynomial([1j]), TypeError, "coeffs"),
    ("J.moment(p=-1)", lambda: pdx.Linear().moment(-1.0), ValueError, "p.*> -1"),
    ("J.moment(p=nan)", lambda: pdx.Constant().moment(np.nan), ValueError, "p"),
    ("J.moment(p=str)", lambda: pdx.Constant().moment("2"), TypeError, "p"),
    # -- material
    (
        "Material(potential=None)",
        lambda: pdx.Material(potential=None, influence=pdx.Linear(), horizon=0.1),
        TypeError,
        "potential",
    ),
    (
        "Material(potential=J)",
        lambda: pdx.Material(potential=pdx.Linear(), influence=pdx.Linear(), horizon=0.1),
        TypeError,
        "potential",
    ),
    ("Material(influence=f)", lambda: pdx.Material(potential=POT, influence=POT, horizon=0.1), TypeError, "influence"),
    ("Material(horizon=0)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=0.0), ValueError, "horizon.*> 0"),
    ("Material(horizon=-1)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=-1.0), ValueError, "horizon"),
    ("Material(horizon=nan)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=np.nan), ValueError, "horizon"),
    ("Material(horizon=inf)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=np.inf), ValueError, "horizon"),
    ("Material(horizon=str)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon="0.1"), TypeError, "horizon"),
    ("Material(horizon=None)", lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=None), TypeError, "horizon"),
    (
        "Material(density=0)",
        lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=0.1, density=0.0),
        ValueError,
        "density",
    ),
    (
        "Material(density=nan)",
        lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=0.1, density=np.nan),
        ValueError,
        "density",
    ),
    (
        "Material(density=bool)",
        lambda: pdx.Material(potential=POT, influence=pdx.Linear(), horizon=0.1, density=True),
        TypeError,
        "density",
    ),
    ("mat.dispersion(nan)", lambda: MAT.dispersion(np.nan), ValueError, "k"),
    ("mat.dispersion(inf)", lambda: MAT.dispersion([1.0, np.inf]), ValueError, "k"),
    ("mat.dispersion(complex)", lambda: MAT.dispersion(1j), TypeError, "k"),
    ("mat.critical_stretch(-1)", lambda: MAT.critical_stretch(-1.0), ValueError, "r.*>= 0"),
    ("mat.critical_stretch(nan)", lambda: MAT.critical_stretch(np.nan), ValueError, "r"),
    # -- grid
    ("Grid(shape=(1, 4))", lambda: pdx.Grid((1, 4), 0.1), ValueError, r"shape\[0\].*>= 2"),
    ("Grid(shape=(4,))", lambda: pdx.Grid((4,), 0.1), ValueError, "shape"),
    ("Grid(shape=(4, 4, 4))", lambda: pdx.Grid((4, 4, 4), 0.1), ValueError, "shape"),
    ("Grid(shape=16)", lambda: pdx.Grid(16, 0.1), ValueError, "shape"),
    ("Grid(shape=(2.5, 4))", lambda: pdx.Grid((2.5, 4), 0.1), TypeError, r"shape\[0\]"),
    ("Grid(shape=(True, 4))", lambda: pdx.Grid((True, 4), 0.1), TypeError, r"shape\[0\]"),
    ("Grid(shape=(4, -3))", lambda: pdx.Grid((4, -3), 0.1), ValueError, r"shape\[1\]"),
    ("Grid(spacing=0)", lambda: pdx.Grid((4, 4), 0.0), ValueError, "spacing"),
    ("Grid(spacing=nan)", lambda: pdx.Grid((4, 4), np.nan), ValueError, "spacing"),
    ("Grid(spacing=inf)", lambda: pdx.Grid((4, 4), np.inf), ValueError, "spacing"),
    ("Grid(spacing=str)", lambda: pdx.Grid((4, 4), "0.1"), TypeError, "spacing"),
    ("Grid(spacing=array)", lambda: pdx.Grid((4, 4), [0.1, 0.2]), TypeError, "spacing.*scalar"),
    ("Grid(boundary='torus')", lambda: pdx.Grid((4, 4), 0.1, boundary="torus"), ValueError, "boundary"),
    ("Grid(boundary=None)", lambda: pdx.Grid((4, 4), 0.1, boundary=None), ValueError, "boundary"),
    ("Grid(mask=int)", lambda: pdx.Grid((4, 4), 0.1, mask=np.ones((4, 4), int)), TypeError, "mask"),
    ("Grid(mask=shape)", lambda: pdx.Grid((4, 4), 0.1, mask=np.ones((4, 5), bool)), ValueError, "mask"),
    ("Grid(mask=empty)", lambda: pdx.Grid((4, 4), 0.1, mask=np.zeros((4, 4), bool)), ValueError, "mask"),
    ("grid.coordinates(pad=-1)", lambda: GRID.coordinates(pad=-1), ValueError, "pad"),
    ("grid.coordinates(pad=1.5)", lambda: GRID.coordinates(pad=1.5), TypeError, "pad"),
    # -- model
    ("Model(material=None)", lambda: pdx.Model(None, GRID), TypeError, "material"),
    ("Model(material=pot)", lambda: pdx.Model(POT, GRID), TypeError, "material"),
    ("Model(grid=None)", lambda: pdx.Model(MAT, None), TypeError, "grid"),
    ("Model(grid=tuple)", lambda: pdx.Model(MAT, (16, 16)), TypeError, "grid"),
    ("Model(quadrature='gauss')", lambda: pdx.Model(MAT, GRID, quadrature="gauss"), ValueError, "quadrature"),
    ("Model(horizon < spacing)", lambda: pdx.Model(MAT, pdx.Grid((16, 16), 0.2)), ValueError, "horizon.*spacing"),
    ("Model(horizon >= extent)", lambda: pdx.Model(MAT, pdx.Grid((2, 2), 0.04)), ValueError, "horizon.*extent"),
    (
        "Model(horizon array)",
        lambda: pdx.Model(pdx.Material(potential=POT, influence=pdx.Linear(), horizon=[0.1, 0.2]), GRID),
        TypeError,
        "horizon.*scalar",
    ),
    ("Model(stencil_radius=0)", lambda: pdx.Model(MAT, GRID, stencil_radius=0), ValueError, "stencil_radius"),
    ("Model(stencil_radius=1.5)", lambda: pdx.Model(MAT, GRID, stencil_radius=1.5), TypeError, "stencil_radius"),
    # -- simulate
    ("simulate(model=None)", lambda: sim(model=None), TypeError, "model"),
    ("simulate(model=material)", lambda: sim(model=MAT), TypeError, "model"),
    ("simulate(u0 shape)", lambda: sim(u0=jnp.zeros((16, 15))), ValueError, r"u0.*shape \(16, 16\)"),
    ("simulate(u0 1-D)", lambda: sim(u0=jnp.zeros(256)), ValueError, "u0.*shape"),
    ("simulate(u0 nan)", lambda: sim(u0=U.at[3, 4].set(jnp.nan)), ValueError, "u0.*finite"),
    ("simulate(u0 inf)", lambda: sim(u0=U.at[3, 4].set(jnp.inf)), ValueError, "u0.*finite"),
    ("simulate(u0 complex)", lambda: sim(u0=U + 0j), TypeError, "u0.*real"),
    ("simulate(u0 bool)", lambda: sim(u0=U > 0), TypeError, "u0.*real"),
    ("simulate(v0 shape)", lambda: sim(v0=jnp.zeros((15, 16))), ValueError, "v0.*shape"),
    ("simulate(v0 nan)", lambda: sim(v0=U.at[0, 0].set(jnp.nan)), ValueError, "v0.*finite"),
    ("simulate(dt=0)", lambda: sim(dt=0.0), ValueError, "dt.*> 0"),
    ("simulate(dt=-1)", lambda: sim(dt=-1.0), ValueError, "dt"),
    ("simulate(dt=nan)", lambda: sim(dt=np.nan), ValueError, "dt"),
    ("simulate(dt=inf)", lambda: sim(dt=np.inf), ValueError, "dt"),
    ("simulate(dt=str)", lambda: sim(dt="0.1"), TypeError, "dt"),
    ("simulate(dt=None)", lambda: sim(dt=None), TypeError, "dt"),
    ("simulate(dt=array)", lambda: sim(dt=jnp.array([1e-3, 2e-3])), TypeError, "dt.*scalar"),
    ("model.energy(u shape)", lambda: MODEL.energy(jnp.zeros((16, 17))), ValueError, "u.*shape"),
    ("model.force(u shape)", lambda: MODEL.force(jnp.zeros((17, 16))), ValueError, "u.*shape"),
    ("simulate(dt > stable)", lambda: sim(dt=10 * float(MODEL.stable_time_step())), ValueError, "dt.*stable_time_step"),
    ("simulate(steps=0)", lambda: sim(steps=0), ValueError, "steps.*>= 1"),
    ("simulate(steps=1.5)", lambda: sim(steps=1.5), TypeError, "steps"),
    ("simulate(steps=True)", lambda: sim(steps=True), TypeError, "steps"),
    ("simulate(steps=str)", lambda: sim(steps="4"), TypeError, "steps"),
    ("simulate(save_every=0)", lambda: sim(save_every=0), ValueError, "save_every"),
    ("simulate(save_every=3)", lambda: sim(save_every=3), ValueError, "save_every must divide steps"),
    ("simulate(body_force shape)", lambda: sim(body_force=jnp.zeros((4, 4))), ValueError, "body_force.*shape"),
    ("simulate(body_force nan)", lambda: sim(body_force=U.at[1, 1].set(jnp.nan)), ValueError, "body_force.*finite"),
    ("simulate(body_force str)", lambda: sim(body_force="gravity"), ValueError, "body_force"),
    (
        "simulate(collar on periodic)",
        lambda: sim(boundary_displacement=lambda t, x: 0 * x[..., 0]),
        ValueError,
        "boundary_displacement.*dirichlet",
    ),
    (
        "simulate(collar not callable)",
        lambda: sim(model=DIRICHLET, boundary_displacement=jnp.zeros(3)),
        TypeError,
        "boundary_displacement",
    ),
    ("simulate(allow_unstable=str)", lambda: sim(allow_unstable="yes"), TypeError, "allow_unstable"),
    ("simulate(throw=None)", lambda: sim(throw=None), TypeError, "throw"),
    ("simulate(max_displacement=0)", lambda: sim(max_displacement=0.0), ValueError, "max_displacement"),
    ("simulate(max_displacement=nan)", lambda: sim(max_displacement=np.nan), ValueError, "max_displacement"),
    ("simulate(max_displacement=str)", lambda: sim(max_displacement="1"), TypeError, "max_displacement"),
    ("simulate(max_energy_residual=-1)", lambda: sim(max_energy_residual=-1.0), ValueError, "max_energy_residual"),
    ("simulate(max_energy_residual=nan)", lambda: sim(max_energy_residual=np.nan), ValueError, "max_energy_residual"),
    ("simulate(max_energy_residual=-inf)", lambda: sim(max_energy_residual=-np.inf), ValueError, "max_energy_residual"),
    ("simulate(max_energy_residual=str)", lambda: sim(max_energy_residual="1"), TypeError, "max_energy_residual"),
    # -- the integrator's one validator, on every path
    ("simulate(u0 float16)", lambda: sim(u0=U.astype(jnp.float16)), TypeError, "u0.*float16.*supported dtypes: float32, float64"),
    (
        "simulate(v0 bfloat16)",
        lambda: sim(v0=U.astype(jnp.bfloat16)),
        TypeError,
        "v0.*bfloat16.*supported dtypes: float32, float64",
    ),
    (
        "simulate(dt underflows float32)",
        lambda: sim(u0=U.astype(jnp.float32), v0=U.astype(jnp.float32), dt=1e-46),
        ValueError,
        "dt.*float32",
    ),
    (
        "simulate(u0 list of wrong shape)",
        lambda: sim(u0=[[0.0] * 15] * 16),
        ValueError,
        r"u0 must have shape \(16, 16\), got \(16, 15\)$",
    ),
    ("simulate(u0 ragged list)", lambda: sim(u0=[[0.0] * 16] * 15 + [[0.0]]), TypeError, "u0 must be a real array"),
    (
        "simulate(body_force callable shape)",
        lambda: sim(body_force=lambda t, x: jnp.zeros((3, 3))),
        ValueError,
        r"body_force must return an array of shape \(16, 16\)",
    ),
    (
        "simulate(body_force callable fails)",
        lambda: sim(body_force=lambda t: t),
        TypeError,
        "body_force must be a callable b\\(t, x\\)",
    ),
    (
        "simulate(collar callable shape)",
        lambda: sim(model=DIRICHLET, boundary_displacement=lambda t, x: x),
        ValueError,
        "boundary_displacement must return an array of shape",
    ),
    (
        "simulate(collar callable scalar)",
        lambda: sim(model=DIRICHLET, boundary_displacement=lambda t, x: t),
        ValueError,
        "boundary_displacement must return an array of shape .*got shape \\(\\)",
    ),
    (
        "simulate(history0 without irreversible)",
        lambda: sim(history0=jnp.zeros((len(MODEL.offsets), 16, 16))),
        ValueError,
        "history0.*irreversible=True",
    ),
    ("simulate(history0 shape)", lambda: sim(irreversible=True, history0=jnp.zeros((2, 16, 16))), ValueError, "history0.*shape"),
    (
        "simulate(history0 negative)",
        lambda: sim(irreversible=True, history0=-jnp.ones((len(MODEL.offsets), 16, 16))),
        ValueError,
        "history0.*>= 0",
    ),
    ("simulate_chunks(chunks=-1)", lambda: chunks(chunks=-1), ValueError, "chunks must be an integer >= 1"),
    ("simulate_chunks(chunks=0)", lambda: chunks(chunks=0), ValueError, "chunks must be an integer >= 1"),
    ("simulate_chunks(chunks=1.5)", lambda: chunks(chunks=1.5), TypeError, "chunks"),
    ("simulate_chunks(steps_per_chunk=0)", lambda: chunks(steps_per_chunk=0), ValueError, "steps_per_chunk"),
    (
        "simulate_chunks(start_chunk > chunks)",
        lambda: chunks(start_chunk=5),
        ValueError,
        r"start_chunk must lie in \[0, chunks\]",
    ),
    ("simulate_chunks(dt array)", lambda: chunks(dt=jnp.array([1e-3, 2e-3])), TypeError, "dt must be a scalar"),
    ("simulate_chunks(dt=nan)", lambda: chunks(dt=np.nan), ValueError, "dt must be finite and > 0, got nan"),
    (
        "simulate_chunks(dt > stable)",
        lambda: chunks(dt=10 * float(MODEL.stable_time_step())),
        ValueError,
        "simulate_chunks: dt.*stable_time_step",
    ),
    ("simulate_chunks(work_so_far nan)", lambda: chunks(work_so_far=(np.nan, 0.0)), ValueError, "work_so_far"),
    (
        "simulate_decomposed(body_force)",
        lambda: pdx.batch.simulate_decomposed(MODEL, U, U, dt=1e-3, steps=2, body_force=U),
        ValueError,
        "simulate_decomposed does not support body_force",
    ),
    (
        "simulate_decomposed(irreversible)",
        lambda: pdx.batch.simulate_decomposed(MODEL, U, U, dt=1e-3, steps=2, irreversible=True),
        ValueError,
        "simulate_decomposed does not support irreversible",
    ),
    (
        "simulate_decomposed(steps=0)",
        lambda: pdx.batch.simulate_decomposed(MODEL, U, U, dt=1e-3, steps=0),
        ValueError,
        "steps.*>= 1",
    ),
    (
        "simulate_decomposed(dt float32 underflow)",
        lambda: pdx.batch.simulate_decomposed(MODEL, U.astype(jnp.float32), U.astype(jnp.float32), dt=1e-46, steps=2),
        ValueError,
        "dt.*float32",
    ),
    (
        "local_reference(boundary_displacement)",
        lambda: pdx.limit.local_reference(LOCAL, U, U, dt=1e-3, steps=2, boundary_displacement=lambda t, x: t),
        ValueError,
        "local_reference does not support boundary_displacement",
    ),
    (
        "local_reference(u0 float16)",
        lambda: pdx.limit.local_reference(LOCAL, U.astype(jnp.float16), U, dt=1e-3, steps=2),
        TypeError,
        "supported dtypes",
    ),
    (
        "local_reference(dt > stable)",
        lambda: pdx.limit.local_reference(LOCAL, U, U, dt=1.0, steps=2),
        ValueError,
        "local_reference: dt.*local.stable_time_step",
    ),
    ("sweep(steps=0)", lambda: pdx.batch.sweep([MODEL], U, U, dt=1e-3, steps=0), ValueError, "steps.*>= 1"),
    (
        "sweep(unknown option)",
        lambda: pdx.batch.sweep([MODEL], U, U, dt=1e-3, steps=2, bodyforce=U),
        TypeError,
        "unknown options.*bodyforce",
    ),
    (
        "sweep(body_force shape)",
        lambda: pdx.batch.sweep([MODEL], U, U, dt=1e-3, steps=2, body_force=jnp.zeros((3, 3))),
        ValueError,
        "body_force.*shape",
    ),
    (
        "sweep(u0 bfloat16)",
        lambda: pdx.batch.sweep([MODEL], U.astype(jnp.bfloat16), U, dt=1e-3, steps=2),
        TypeError,
        "supported dtypes",
    ),
    # -- pre-cracks
    ("crack_opening(grid=None)", lambda: pdx.fracture.crack_opening(None, CRACK, 1.0), TypeError, "grid"),
    ("crack_opening(grid=model)", lambda: pdx.fracture.crack_opening(MODEL, CRACK, 1.0), TypeError, "grid"),
    ("crack_opening(one point)", lambda: pdx.fracture.crack_opening(GRID, [[0.5, 0.5]], 1.0), ValueError, "points"),
    ("crack_opening(points (2, 3))", lambda: pdx.fracture.crack_opening(GRID, np.zeros((2, 3)), 1.0), ValueError, "points"),
    (
        "crack_opening(points nan)",
        lambda: pdx.fracture.crack_opening(GRID, [[0.2, np.nan], [0.7, 0.5]], 1.0),
        ValueError,
        "points.*finite",
    ),
    (
        "crack_opening(repeated point)",
        lambda: pdx.fracture.crack_opening(GRID, [[0.2, 0.5], [0.2, 0.5]], 1.0),
        ValueError,
        "points",
    ),
    (
        "crack_opening(outside)",
        lambda: pdx.fracture.crack_opening(GRID, [[2.0, 2.0], [3.0, 3.0]], 1.0),
        ValueError,
        "points.*inside",
    ),
    ("crack_opening(jump=nan)", lambda: pdx.fracture.crack_opening(GRID, CRACK, np.nan), ValueError, "jump.*finite"),
    ("crack_opening(jump=inf)", lambda: pdx.fracture.crack_opening(GRID, CRACK, np.inf), ValueError, "jump"),
    ("crack_opening(jump=str)", lambda: pdx.fracture.crack_opening(GRID, CRACK, "1"), TypeError, "jump"),
    ("crack_opening(jump=None)", lambda: pdx.fracture.crack_opening(GRID, CRACK, None), TypeError, "jump"),
    # -- calibrate: derived quantities (density = G / c_s^2, the closed-form start) checked before any work
    (
        "calibrate(wave_speed=1e-300)",
        lambda: _calibrate(wave_speed=1e-300),
        ValueError,
        r"wave_speed = 1e-300.*density.*must lie in",
    ),
    (
        "calibrate(wave_speed=1e300)",
        lambda: _calibrate(wave_speed=1e300),
        ValueError,
        r"wave_speed = 1e\+300.*density.*must lie in",
    ),
    (
        "calibrate(density c_s^2 overflows)",
        lambda: _calibrate(shear_modulus=None, wave_speed=1e200, density=1e200),
        ValueError,
        r"wave_speed.*G = density wave_speed\^2 = inf",
    ),
    ("calibrate(fp0 overflows)", lambda: _calibrate(shear_modulus=1e308, wave_speed=1e150), ValueError, r"fp0 = inf"),
]


def _calibrate(**kw):
    """``pdx.calibrate`` of PMMA-like targets (G = 1.7 GPa, c_s = 1300 m/s, G_c = 300 J/m^2, 1 mm), ``kw`` replaced."""
    targets = dict(shear_modulus=1.7e9, wave_speed=1300.0, energy_release_rate=300.0, horizon=1e-3) | kw
    return pdx.calibrate(**{k: v for k, v in targets.items() if v is not None})


def test_the_audit_is_large_enough():
    assert len(BAD) >= 60
    assert len({row[0] for row in BAD}) == len(BAD), "row ids must be unique"


@pytest.mark.parametrize("call, error, message", [row[1:] for row in BAD], ids=[row[0] for row in BAD])
def test_bad_input_is_refused_naming_the_argument(call, error, message):
    with pytest.raises(error, match=message):
        call()


# -- no NaN for finite valid input -----------------------------------------------------------------

F32_MAX, F64_MAX = float(np.finfo(np.float32).max), float(np.finfo(np.float64).max)
S32 = jnp.asarray([0.0, 1e-45, 1e-30, 1e-8, 1.0, 1e8, 1e30, F32_MAX], jnp.float32)
S64 = jnp.asarray([0.0, 5e-324, 1e-300, 1e-8, 1.0, 1e8, 1e300, F64_MAX])
SCALES = [(1.0, 0.05), (1.6e5, 1e-3), (1.6e11, 1e6), (1.6e11, 1e-3), (1.6e5, 1e6)]  # (fp0, finf): MPa..TPa, mJ/m^2..MJ/m^2
CRIT = float(MAT.critical_stretch(1.0 / 16))
RNG = np.random.default_rng(0)


def _potential_values(cls, fp0, finf, dtype, s):
    pot = cls(fp0=np.asarray(fp0, dtype), finf=np.asarray(finf, dtype))
    return pot(s), pot.d1(s), pot.d2(s), pot.rbar


def _field(scale, dtype):
    return jnp.asarray(scale * RNG.standard_normal((16, 16)), dtype)


def _models():
    mask = np.ones((16, 16), bool)
    mask[5:9, 5:9] = False
    return [MODEL, DIRICHLET, pdx.Model(MAT, pdx.Grid((16, 16), 1 / 16, boundary="free", mask=mask))]


VALID = (
    [
        (
            f"{cls.__name__}(fp0={a:g}, finf={b:g}) {np.dtype(dt).name}",
            lambda c=cls, a=a, b=b, dt=dt, s=s: _potential_values(c, a, b, dt, s),
        )
        for cls in (pdx.Exponential, pdx.Arctan, pdx.Rational)
        for a, b in SCALES
        for dt, s in ((np.float32, S32), (np.float64, S64))
    ]
    + [
        (
            f"{J!r}(q), moments",
            lambda J=J: (J(jnp.asarray([-1e30, -1.0, 0.0, 0.5, 1.0, 2.0, 1e30])), [J.moment(p) for p in (-0.5, 0, 2, 50)]),
        )
        for J in (pdx.Constant(), pdx.Linear(), pdx.Polynomial([1.0, 0.0, -1.0]))
    ]
    + [
        ("material constants", lambda: (MAT.shear_modulus, MAT.wave_speed, MAT.energy_release_rate)),
        ("mat.dispersion(0 .. 1e30)", lambda: MAT.dispersion(jnp.asarray([0.0, 1e-30, 1.0, 1e3, 1e30]))),
        ("mat.critical_stretch(0 .. 1e30)", lambda: MAT.critical_stretch(jnp.asarray([0.0, 1e-30, 1.0, 1e30]))),
        ("grid.coordinates", lambda: GRID.coordinates(pad=3)),
        (
            "crack_opening(1e-8 .. 1e8 crit)",
            lambda: [pdx.fracture.crack_opening(GRID, CRACK, j * CRIT) for j in (1e-8, 1.0, 1e8)],
        ),
    ]
    + [
        (
            f"model[{i}] constants",
            lambda m=m: (
                m.stable_time_step(),
                m.shear_modulus,
                m.energy_release_rate,
                m.angular_frequency(jnp.ones((3, 2)) * 40.0),
            ),
        )
        for i, m in enumerate(_models())
    ]
    + [
        (
            f"model[{i}] energy, force at {scale:g} crit {np.dtype(dt).name}",
            lambda m=m, a=scale * CRIT, dt=dt: (m.energy(_field(a, dt)), m.force(_field(a, dt))),
        )
        for i, m in enumerate(_models())
        for scale in (0.0, 1e-8, 1.0, 1e6, 1e15)
        for dt in (np.float32, np.float64)
    ]
    + [
        (
            "model energy, force across a 1e8 crit pre-crack",
            lambda: (
                MODEL.energy(pdx.fracture.crack_opening(GRID, CRACK, 1e8 * CRIT)),
                MODEL.force(pdx.fracture.crack_opening(GRID, CRACK, 1e8 * CRIT)),
            ),
        ),
        (
            "simulate with 1e6 crit velocities, float32",
            lambda: pdx.simulate(
                MODEL, _field(CRIT, np.float32), _field(1e6 * CRIT, np.float32), dt=0.5 * float(MODEL.stable_time_step()), steps=4
            ),
        ),
    ]
)


@pytest.mark.parametrize("call", [row[1] for row in VALID], ids=[row[0] for row in VALID])
def test_no_nan_for_finite_valid_input(call):
    leaves = [np.asarray(leaf) for leaf in jax.tree.leaves(call())]
    assert leaves and all(np.all(np.isfinite(leaf)) for leaf in leaves)


# -- counts given as NumPy integers reach the compiled loop as Python ints -------------------------


def test_numpy_integer_counts_run_like_python_ints():
    """``steps=np.int64(4)`` etc. on simulate, simulate_chunks and sweep: the same saves as Python ints."""
    u0 = 0.01 * jnp.sin(2 * np.pi * GRID.coordinates()[..., 0])
    dt = 0.5 * float(MODEL.stable_time_step())
    a = pdx.simulate(MODEL, u0, U, dt=dt, steps=np.int64(4), save_every=np.int32(2))
    b = pdx.simulate(MODEL, u0, U, dt=dt, steps=4, save_every=2)
    np.testing.assert_array_equal(a.u, b.u)
    parts = list(
        pdx.integrate.simulate_chunks(
            MODEL, u0, U, dt=dt, chunks=np.int64(2), steps_per_chunk=np.int64(2), start_chunk=np.int8(0)
        )
    )
    np.testing.assert_array_equal(parts[-1].t[-1], b.t[-1])
    swept = pdx.batch.sweep([MODEL], u0, U, dt=dt, steps=np.int64(4), save_every=np.uint8(2))
    assert swept.saved.shape == (1, 3, 16, 16)


@pytest.mark.parametrize(
    "entry",
    [
        lambda **kw: pdx.batch.simulate_decomposed(MODEL, U, U, dt=1e-3, steps=2, devices=1, **kw),
        lambda **kw: pdx.limit.local_reference(LOCAL, U, U, dt=1e-3, steps=2, **kw),
    ],
    ids=["simulate_decomposed", "local_reference"],
)
def test_the_default_adjoint_as_an_object_is_accepted_and_others_refused(entry):
    """``adjoint=AutodiffAdjoint()`` is the default spelled as an object: the same run; another adjoint is refused by name."""
    np.testing.assert_array_equal(entry(adjoint=pdx.integrate.AutodiffAdjoint()).saved, entry().saved)
    with pytest.raises(ValueError, match="does not support adjoint"):
        entry(adjoint=pdx.integrate.SymmetricAdjoint())
