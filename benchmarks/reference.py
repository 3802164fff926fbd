"""Reference kernels of peridax's periodic-grid force, outside JAX: NumPy, Numba and C/OpenMP.

Every kernel computes the force of the exponential potential,

    F_i = sum_o c_o exp(-a_o eta_io^2) eta_io,   eta_io = u_{i+o} - u_i,
    c_o = 4 w_o fp0 / (|o| h),   a_o = fp0 / (finf |o| h),

over a model's stencil (the same offsets and weights as ``peridax.Model.force``). A
factory ``REFERENCES[name](stencil, shape, dtype)`` returns ``force(u) -> F`` (NumPy arrays
of ``dtype``). NumPy with a neighbour list (``np.bincount``), NumPy with array slices,
Numba (``parallel=True, fastmath=True``) and C with OpenMP compiled here with
``gcc -O3 -march=native -ffast-math -fopenmp`` (numba and gcc are benchmark-only; a missing
one raises :class:`Unavailable`), and the same C with ``-mprefer-vector-width=512``
(``c_openmp_512``). :func:`compute_ceiling` is the same compiler's rate on an L1-resident
exp-multiply-add loop (the kernel's arithmetic with no memory traffic).

Importing this module sets nothing global (no JAX, no environment variables); set
``OMP_WAIT_POLICY`` before the first C kernel loads OpenMP if it matters to the caller.
"""

from __future__ import annotations

import ctypes
import functools
import pathlib
import shutil
import subprocess
import tempfile
import time

import numpy as np

GCC_FLAGS = ["-O3", "-march=native", "-ffast-math", "-fopenmp"]
# the same with the vector width peridax compiles for (peridax.compiler_options(): 512 bits on CPU)
WIDE_FLAGS = [*GCC_FLAGS, "-mprefer-vector-width=512"]


class Unavailable(RuntimeError):
    """A reference kernel whose tool (numba, gcc) is missing; the message says why."""


def stencil_of(model) -> dict:
    """Offsets ``(K, 2)`` and the per-bond constants ``c_o``, ``a_o`` of the reference kernels (float64)."""
    pot, r = model.material.potential, model.bond_length
    weights = np.asarray(model.weights, np.float64)
    return {
        "offsets": np.asarray(model.offsets, np.int64),
        "c": 4.0 * weights * float(pot.fp0) / r,
        "a": float(pot.fp0) / (float(pot.finf) * r),
    }


def field(n: int, dtype, seed: int = 0) -> np.ndarray:
    """Smooth-plus-rough displacement with stretches on both branches of the potential."""
    rng = np.random.default_rng(seed)
    x = (np.arange(n) + 0.5) / n
    smooth = 0.05 * np.sin(2 * np.pi * x)[:, None] * np.cos(4 * np.pi * x)[None, :]
    return (smooth + 2e-3 * rng.standard_normal((n, n))).astype(dtype)


# -- the kernels: factory(stencil, shape, dtype) -> force(u) ------------------


def numpy_neighbour_list(st: dict, shape, dtype):
    """Gather ``u[j] - u[i]`` over a flat neighbour list, scatter with ``np.bincount``."""
    nx, ny = shape
    i = np.arange(nx * ny)
    ix, iy = np.divmod(i, ny)
    j = np.concatenate([((ix + ox) % nx) * ny + (iy + oy) % ny for ox, oy in st["offsets"]])
    i = np.tile(i, len(st["offsets"]))
    c = np.repeat(st["c"], nx * ny).astype(dtype)
    a = np.repeat(st["a"], nx * ny).astype(dtype)

    def force(u):
        flat = u.ravel()
        eta = flat[j] - flat[i]
        return np.bincount(i, weights=c * np.exp(-a * eta * eta) * eta, minlength=nx * ny).reshape(shape).astype(dtype)

    return force


def numpy_slices(st: dict, shape, dtype):
    """Sum over the stencil of slices of one wrap-padded array."""
    nx, ny = shape
    p = int(np.abs(st["offsets"]).max())
    c, a = st["c"].astype(dtype), st["a"].astype(dtype)

    def force(u):
        U = np.pad(u, p, mode="wrap")
        total = np.zeros(shape, dtype)
        for k, (ox, oy) in enumerate(st["offsets"]):
            eta = U[p + ox : p + ox + nx, p + oy : p + oy + ny] - u
            total += c[k] * np.exp(-a[k] * eta * eta) * eta
        return total

    return force


_NUMBA_KERNEL = None


def _numba_kernel():
    global _NUMBA_KERNEL
    if _NUMBA_KERNEL is None:
        try:
            import numba
        except ImportError as err:
            raise Unavailable(f"numba is not installed (pip install '.[bench]'): {err}") from err

        @numba.njit(parallel=True, fastmath=True, cache=False)
        def kernel(U, p, ox, oy, c, a, F):
            nx, ny = F.shape
            for i in numba.prange(nx):
                for j in range(ny):
                    F[i, j] = 0.0
                for k in range(ox.shape[0]):
                    ck, ak, ii, jo = c[k], a[k], i + p + ox[k], p + oy[k]
                    for j in range(ny):
                        e = U[ii, j + jo] - U[i + p, j + p]
                        F[i, j] += ck * np.exp(-ak * e * e) * e

        _NUMBA_KERNEL = kernel
    return _NUMBA_KERNEL


def numba_parallel(st: dict, shape, dtype):
    """Row-parallel loops over rows, offsets, columns (``numba.njit(parallel=True, fastmath=True)``)."""
    kernel = _numba_kernel()
    p = int(np.abs(st["offsets"]).max())
    ox, oy = (np.ascontiguousarray(st["offsets"][:, d]) for d in (0, 1))
    c, a = st["c"].astype(dtype), st["a"].astype(dtype)

    def force(u):
        F = np.empty(shape, dtype)
        kernel(np.pad(u, p, mode="wrap"), p, ox, oy, c, a, F)
        return F

    force(np.zeros(shape, dtype))  # compile outside the timing
    return force


C_SOURCE = r"""
#include <math.h>
#define KERNEL(NAME, T, EXP)                                                              \
void NAME(const T* U, long P, long nx, long ny, long pad, long K, const long* ox,        \
          const long* oy, const T* c, const T* a, T* F) {                                  \
  _Pragma("omp parallel for schedule(static)")                                             \
  for (long i = 0; i < nx; i++) {                                                          \
    T* Fi = F + i * ny;                                                                    \
    const T* Ui = U + (i + pad) * P + pad;                                                 \
    for (long j = 0; j < ny; j++) Fi[j] = 0;                                               \
    for (long k = 0; k < K; k++) {                                                         \
      const T* Uo = Ui + ox[k] * P + oy[k];                                                \
      const T ck = c[k], ak = a[k];                                                        \
      _Pragma("omp simd")                                                                  \
      for (long j = 0; j < ny; j++) { T e = Uo[j] - Ui[j]; Fi[j] += ck * EXP(-ak * e * e) * e; } \
    }                                                                                      \
  }                                                                                        \
}
KERNEL(force_f32, float, expf)
KERNEL(force_f64, double, exp)
/* The kernel's arithmetic on L1-resident data: bond-updates per call = threads * reps * n. */
#define CEILING(NAME, T, EXP)                                                             \
double NAME(const T* x, long n, long reps) {                                               \
  double total = 0;                                                                        \
  _Pragma("omp parallel reduction(+:total)")                                               \
  {                                                                                        \
    T acc[4096] = {0};                                                                     \
    for (long r = 0; r < reps; r++) {                                                      \
      const T ck = (T)1.0 + (T)1e-7 * r, ak = (T)20.0;                                     \
      _Pragma("omp simd")                                                                  \
      for (long j = 0; j < n; j++) { T e = x[j]; acc[j] += ck * EXP(-ak * e * e) * e; }    \
    }                                                                                      \
    for (long j = 0; j < n; j++) total += acc[j];                                          \
  }                                                                                        \
  return total;                                                                            \
}
CEILING(ceiling_f32, float, expf)
CEILING(ceiling_f64, double, exp)
int threads(void) { int t = 1; _Pragma("omp parallel") { _Pragma("omp single") t = omp_get_num_threads(); } return t; }
"""

_C_LIBRARIES = {}


def c_library(flags=tuple(GCC_FLAGS)):
    """The C kernels compiled with ``flags``, once per process, into a temporary folder."""
    flags = tuple(flags)
    if flags not in _C_LIBRARIES:
        gcc = shutil.which("gcc")
        if gcc is None:
            raise Unavailable("gcc is not on PATH")
        folder = pathlib.Path(tempfile.mkdtemp(prefix="peridax-bench-"))
        source, objects, library = folder / "kernels.c", folder / "kernels.o", folder / "kernels.so"
        source.write_text("#include <omp.h>\n" + C_SOURCE)
        # compile with -ffast-math, but link without it: linking with it adds crtfastmath.o, whose
        # constructor sets flush-to-zero for the whole process once the library is loaded
        for command in (
            [gcc, *flags, "-fPIC", "-c", str(source), "-o", str(objects)],
            [gcc, "-shared", "-fopenmp", str(objects), "-o", str(library), "-lm"],
        ):
            run = subprocess.run(command, capture_output=True, text=True)
            if run.returncode:
                raise Unavailable(f"{' '.join(command[:6])} ... failed: {run.stderr.strip()[:300]}")
        lib = ctypes.CDLL(str(library))
        for name in ("ceiling_f32", "ceiling_f64"):
            getattr(lib, name).restype = ctypes.c_double
        _C_LIBRARIES[flags] = lib
    return _C_LIBRARIES[flags]


def c_openmp(st: dict, shape, dtype, flags=GCC_FLAGS):
    """Rows in parallel (OpenMP), offsets, then a vectorized loop over the row (glibc's vector exp)."""
    lib = c_library(flags)
    kernel = lib.force_f32 if np.dtype(dtype) == np.float32 else lib.force_f64
    nx, ny = shape
    p = int(np.abs(st["offsets"]).max())
    ox, oy = (np.ascontiguousarray(st["offsets"][:, d], np.int64) for d in (0, 1))
    c, a = (np.ascontiguousarray(st[k], dtype) for k in ("c", "a"))
    ptr = ctypes.c_void_p

    def force(u):
        U = np.ascontiguousarray(np.pad(u, p, mode="wrap"))
        F = np.empty(shape, dtype)
        longs = [ctypes.c_long(v) for v in (ny + 2 * p, nx, ny, p, len(ox))]
        kernel(
            U.ctypes.data_as(ptr),
            *longs,
            ox.ctypes.data_as(ptr),
            oy.ctypes.data_as(ptr),
            c.ctypes.data_as(ptr),
            a.ctypes.data_as(ptr),
            F.ctypes.data_as(ptr),
        )
        return F

    return force


REFERENCES = {
    "numpy_list": numpy_neighbour_list,
    "numpy_slices": numpy_slices,
    "numba": numba_parallel,
    "c_openmp": c_openmp,
    "c_openmp_512": functools.partial(c_openmp, flags=WIDE_FLAGS),
}


def compute_ceiling(dtype, flags=GCC_FLAGS, seconds: float = 0.5) -> dict:
    """Bond-updates/s of the kernel's arithmetic on L1-resident data (C compiled with ``flags``, all threads)."""
    lib = c_library(flags)
    fn = lib.ceiling_f32 if np.dtype(dtype) == np.float32 else lib.ceiling_f64
    n = 2048
    x = np.ascontiguousarray(np.linspace(-0.3, 0.3, n), dtype)
    threads = lib.threads()
    reps = 64
    while True:
        t0, c0 = time.perf_counter(), time.process_time()
        fn(x.ctypes.data_as(ctypes.c_void_p), ctypes.c_long(n), ctypes.c_long(reps))
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        if elapsed > seconds:
            break
        reps *= 4
    bonds = threads * reps * n
    return {"bond_updates_per_s": bonds / elapsed, "cpu_bond_updates_per_core_s": bonds / cpu, "threads": threads}


def agreement(n: int, m: int, dtype) -> dict:
    """Every kernel's force against ``peridax.Model.force`` on the benchmark's ``n x n`` periodic model.

    Returns ``{kernel: max |F_ref - F| / max |F|}`` (or the reason a kernel is unavailable), ``F`` being
    peridax's force of :func:`field` in ``dtype``, on the unit square, ``eps = m h``, the exponential
    potential ``fp0 = 1``, ``finf = 0.01`` and constant ``J``.
    """
    import jax

    import peridax as pdx

    model = pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.01), pdx.Constant(), horizon=m / n), pdx.Grid((n, n), 1.0 / n, "periodic")
    )
    u = field(n, dtype)
    exact = np.asarray(jax.jit(pdx.force)(model, u), np.float64)
    scale = float(np.abs(exact).max())
    out: dict = {}
    for name, factory in REFERENCES.items():
        try:
            out[name] = float(np.abs(factory(stencil_of(model), u.shape, u.dtype)(u) - exact).max()) / scale
        except Unavailable as why:
            out[name] = str(why)
    return out


def agreements(grids, ratios) -> list[dict]:
    """:func:`agreement` of every grid, ratio and dtype."""
    rows = []
    for n in grids:
        for m in ratios:
            for dtype in (np.float32, np.float64):
                rows.append({"n": n, "m": m, "dtype": np.dtype(dtype).name, "relative_max_difference": agreement(n, m, dtype)})
    return rows


def main(argv=None) -> dict:
    """``python -m benchmarks reference``: each kernel's agreement with peridax, float32 and float64, printed and written to JSON."""
    from benchmarks import harness

    p = harness.parser(
        "The reference kernels against peridax's force (relative max difference).", "reference.json", quick="16^2, m = 3"
    )
    p.add_argument("--grids", type=int, nargs="*", default=[64, 256])
    p.add_argument("--ratios", type=int, nargs="*", default=[3, 12])
    args = p.parse_args(argv)
    if args.quick:
        args.grids, args.ratios = [16], [3]
    with harness.precision(True):
        rows = agreements(args.grids, args.ratios)
    names = list(REFERENCES)
    table = [
        [
            r["n"],
            r["m"],
            r["dtype"],
            *(f"{v:.1e}" if isinstance(v, float) else "n/a" for v in r["relative_max_difference"].values()),
        ]
        for r in rows
    ]
    print(harness.markdown_table(["n", "m", "dtype", *names], table))
    return harness.write_json(args.out, {"rows": rows})


if __name__ == "__main__":
    main()
