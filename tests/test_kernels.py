"""The force and energy kernels: every layout against a plain reference, and the benchmark's reference kernels against peridax.

``Model`` evaluates its stencil sums (through its bond layer) in a loop over balanced groups of at most ``_GROUP``
offsets, the last padded with zero-weight offsets; every grouping must give the same sums. The reference
here walks the padded grid with a node kind (body ``D``, collar ``C``, void) and sums
over offsets with plain numpy, following docs/physics.md §5 and the collar convention of §1.
"""

import json
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.model import _bonds

N, H = 24, 1.0 / 24
BENCHMARKS = pathlib.Path(__file__).resolve().parent.parent / "benchmarks"
REFERENCE_NAMES = ["numpy_list", "numpy_slices", "numba", "c_openmp", "c_openmp_512"]
# the child process: benchmarks/reference.py's kernels on the stencil and fields written by the test
_CHILD = """
import json, sys, types
import numpy as np
sys.path.insert(0, sys.argv[1])
import reference
data = np.load(sys.argv[2])
model = types.SimpleNamespace(offsets=data["offsets"], weights=data["weights"], bond_length=data["bond_length"],
                              material=types.SimpleNamespace(potential=types.SimpleNamespace(fp0=data["fp0"], finf=data["finf"])))
forces, skipped = {}, {}
for dtype in ("float32", "float64"):
    forces["u_" + dtype] = reference.field(int(data["n"]), dtype)
for name in json.loads(sys.argv[4]):
    for dtype in ("float32", "float64"):
        u = forces["u_" + dtype]
        try:
            forces[name + "_" + dtype] = reference.REFERENCES[name](reference.stencil_of(model), u.shape, u.dtype)(u)
        except reference.Unavailable as why:
            skipped[name] = str(why)
np.savez(sys.argv[3], **forces)
print(json.dumps(skipped))
"""


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """The benchmark's 32^2 periodic model (m = 3, exponential potential), its fields and every reference kernel's
    force on them, computed (fields included) in a child process: the benchmark's compilers, threads and settings stay out of this one."""
    n = 32
    mat = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Constant(), horizon=3.0 / n)
    model = pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, "periodic"))
    folder = tmp_path_factory.mktemp("references")
    np.savez(
        folder / "in.npz",
        offsets=np.asarray(model.offsets),
        weights=np.asarray(model.weights, np.float64),
        bond_length=np.asarray(model.bond_length, np.float64),
        fp0=1.0,
        finf=0.05,
        n=n,
    )
    run = subprocess.run(
        [
            sys.executable,
            "-c",
            _CHILD,
            str(BENCHMARKS),
            str(folder / "in.npz"),
            str(folder / "out.npz"),
            json.dumps(REFERENCE_NAMES),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    return model, dict(np.load(folder / "out.npz")), json.loads(run.stdout.strip().splitlines()[-1])


def _disk() -> np.ndarray:
    x = (np.arange(N) + 0.5) * H
    X, Y = np.meshgrid(x, x, indexing="ij")
    return (X - 0.45) ** 2 + (Y - 0.5) ** 2 < 0.35**2


def _model_of(boundary, masked, m=3.0, potential=None):
    mat = pdx.Material(potential or pdx.Arctan(fp0=1.3, finf=0.04), pdx.Linear(), horizon=m * H, density=1.0)
    return pdx.Model(mat, pdx.Grid((N, N), H, boundary, mask=_disk() if masked else None))


def _kinds(model) -> np.ndarray:
    """Padded node kinds: 1 body, 2 collar, 0 void."""
    p, grid = model.pad, model.grid
    body = np.pad(grid.mask, p, mode="wrap" if grid.boundary == "periodic" else "constant")
    if grid.boundary == "dirichlet":
        return np.where(body, 1, 2)
    return np.where(body, 1, 0)


def _reference(model, u, collar):
    """Energy and force by plain numpy sums over offsets (float64)."""
    p, (nx, ny) = model.pad, model.grid.shape
    pot = model.material.potential
    kinds = _kinds(model)
    if model.grid.boundary == "periodic":
        U = np.pad(u, p, mode="wrap")
    else:
        U = np.zeros(model.padded_shape) if collar is None else np.array(collar, dtype=float)
        U[p : p + nx, p : p + ny] = np.where(kinds[p : p + nx, p : p + ny] == 1, u, U[p : p + nx, p : p + ny])
    centre, here = U[p : p + nx, p : p + ny], kinds[p : p + nx, p : p + ny] == 1
    energy, force = 0.0, np.zeros((nx, ny))
    for (ox, oy), w, r in zip(model.offsets, np.asarray(model.weights), model.bond_length):
        there = kinds[p + ox : p + ox + nx, p + oy : p + oy + ny]
        eta = U[p + ox : p + ox + nx, p + oy : p + oy + ny] - centre
        s = eta * eta / r
        count = np.where(here, np.select([there == 1, there == 2], [1.0, 2.0], 0.0), 0.0)
        energy += H * H * np.sum(count * w * np.asarray(pot(s)))
        force += np.where(here & (there > 0), 4.0 * w * np.asarray(pot.d1(s)) * eta / r, 0.0)
    return energy, force


def _data(model, seed=0):
    rng = np.random.default_rng(seed)
    u = 0.3 * rng.standard_normal(model.grid.shape) * np.sqrt(H)  # stretches on both branches
    collar = 0.3 * rng.standard_normal(model.padded_shape) * np.sqrt(H) if model.grid.boundary == "dirichlet" else None
    return u, collar


@pytest.fixture(params=["default_groups", "padded_groups"])
def layout(request, monkeypatch):
    """The default grouping (44 offsets: 3 groups of 15, one padding offset), or 9 groups of 5 (4 padding)."""
    if request.param == "padded_groups":
        monkeypatch.setattr(_bonds, "_GROUP", 5)
    return request.param


@pytest.mark.parametrize("masked", [False, True], ids=["box", "disk"])
@pytest.mark.parametrize("boundary", ["periodic", "dirichlet", "free"])
def test_kernels_match_reference(boundary, masked, layout):
    model = _model_of(boundary, masked)
    u, collar = _data(model)
    e_ref, f_ref = _reference(model, u, collar)
    # a fresh function, so that it is traced under this layout
    both = jax.jit(lambda mo, v, g: (jax.value_and_grad(mo.energy)(v, g), mo.force(v, g)))
    (energy, grad), f = both(model, u, collar)
    f, scale = np.asarray(f), np.max(np.abs(f_ref))
    assert scale > 0 and abs(float(energy) / e_ref - 1) < 1e-12
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(f, -np.asarray(grad) / H**2, rtol=0, atol=1e-12 * scale)
    assert np.all(f[~model.grid.mask] == 0)


@pytest.mark.slow
def test_layouts_agree_in_parameter_gradients(monkeypatch):
    """d(energy + |force|^2)/d(fp0, finf, area) does not depend on the grouping of the offsets."""
    model = _model_of("free", True, potential=pdx.Exponential(fp0=1.0, finf=0.05))
    u, _ = _data(model, seed=3)

    def grads():
        g = jax.jit(jax.grad(lambda mo: mo.energy(u) + jnp.sum(mo.force(u) ** 2)))(model)
        return np.array([g.material.potential.fp0, g.material.potential.finf, *np.asarray(g.area)])

    whole = grads()
    monkeypatch.setattr(_bonds, "_GROUP", 7)
    grouped = grads()
    assert np.all(np.isfinite(whole)) and np.max(np.abs(whole)) > 0
    np.testing.assert_allclose(grouped, whole, rtol=1e-11, atol=1e-13 * np.max(np.abs(whole)))


def test_large_stencil():
    """m = 9 (292 offsets, 19 groups of the default size): the force matches the reference."""
    model = _model_of("periodic", False, m=9.0)
    assert len(model.offsets) > 10 * _bonds._GROUP
    u, _ = _data(model, seed=5)
    _, f_ref = _reference(model, u, None)
    f = np.asarray(jax.jit(lambda mo, v: mo.force(v))(model, u))
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.max(np.abs(f_ref)))


def test_offsets_per_pass_is_a_compile_option_with_the_same_force():
    """Traced inside ``offsets_per_pass(5)`` (44 offsets: 9 groups of 5), the force is the reference's; outside, the default."""
    model = _model_of("periodic", False)
    u, _ = _data(model, seed=7)
    _, f_ref = _reference(model, u, None)
    with pdx.integrate.offsets_per_pass(5):
        assert _bonds.group_size(np.float64) == _bonds.group_size(np.float32) == 5
        f = np.asarray(jax.jit(lambda mo, v: mo.force(v)).lower(model, u).compile()(model, u))
    assert (_bonds.group_size(np.float64), _bonds.group_size(np.float32)) == (_bonds._GROUP, _bonds._GROUP_FLOAT32)
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.max(np.abs(f_ref)))
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=r"offsets_per_pass: size must be a positive integer"):
            with pdx.integrate.offsets_per_pass(bad):
                pass


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", REFERENCE_NAMES)
def test_benchmark_references_match_peridax(references, name, dtype):
    """Each reference kernel of benchmarks/reference.py computes peridax's force (same physics, same stencil)."""
    model, forces, skipped = references
    if name in skipped:
        pytest.skip(f"{name}: {skipped[name]}")
    u = forces[f"u_{np.dtype(dtype).name}"]
    force = forces[f"{name}_{np.dtype(dtype).name}"]
    ours = np.asarray(model.force(jnp.asarray(u)), np.float64)
    theirs = np.asarray(force, np.float64)
    assert force.dtype == dtype
    # float32: a few ulps of each term times sqrt(K) terms; float64: round-off (gcc's -ffast-math exp included)
    tol = 2e-5 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(theirs, ours, rtol=0, atol=tol * np.max(np.abs(ours)))


def test_compiler_options_ask_for_wide_vectors_on_cpu_only(monkeypatch):
    """512-bit vectors on CPU; nothing on other backends; a user's XLA_FLAGS vector width wins."""
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert pdx.compiler_options("cpu") == {"xla_cpu_prefer_vector_width": 512}
    assert pdx.compiler_options("gpu") == {}
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_prefer_vector_width=256")
    assert pdx.compiler_options("cpu") == {}


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_wide_vectors_compute_the_same_force(dtype):
    """The vector width changes how lanes are packed, not the arithmetic of a node's sum: the same force
    to a few ulps (the offsets are summed in the same order either way)."""
    model = pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Constant(), horizon=3 / 32), pdx.Grid((32, 32), 1 / 32, "periodic")
    )
    u = jnp.asarray(np.random.default_rng(3).normal(scale=0.02, size=(32, 32)), dtype)
    plain = jax.jit(lambda mo, v: mo.force(v))(model, u)
    wide = jax.jit(lambda mo, v: mo.force(v), compiler_options=pdx.compiler_options("cpu"))(model, u)
    eps = np.finfo(dtype).eps
    np.testing.assert_allclose(np.asarray(wide), np.asarray(plain), rtol=0, atol=8 * eps * float(jnp.max(jnp.abs(plain))))


@pytest.mark.slow
def test_entry_points_run_nested_in_the_callers_jit():
    """``simulate`` compiles with the wide-vector options at top level and without them inside a
    caller's ``jit`` (traced arguments, or constants through a closure) or ``grad``: same result."""
    model = pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Constant(), horizon=2 / 16), pdx.Grid((16, 16), 1 / 16, "periodic")
    )
    u0 = jnp.asarray(np.random.default_rng(4).normal(scale=0.01, size=(16, 16)))
    dt = 0.5 * float(model.stable_time_step())

    def final(u):
        return pdx.simulate(model, u, jnp.zeros_like(u), dt=dt, steps=4, save_every=4, allow_unstable=True).u[-1]

    top = final(u0)
    for other in (jax.jit(final)(u0), jax.jit(lambda: final(u0))()):
        np.testing.assert_allclose(np.asarray(other), np.asarray(top), rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(top))))
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda u: jnp.sum(final(u) ** 2))(u0))))
