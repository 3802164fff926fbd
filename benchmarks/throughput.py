"""Bond throughput of peridax against reference kernels of the same physics, all in one run.

Every kernel computes the periodic-grid force of the exponential potential,

    F_i = sum_o c_o exp(-a_o eta_io^2) eta_io,   eta_io = u_{i+o} - u_i,
    c_o = 4 w_o fp0 / (|o| h),   a_o = fp0 / (finf |o| h),

over the model's stencil (the same offsets and weights as ``peridax.Model.force``).
A bond-update is one (node, offset) pair per evaluation, each pair counted from
both ends as the full stencil does. References: NumPy with a neighbour list
(``np.bincount``), NumPy with array slices, Numba (``parallel=True, fastmath=True``)
and C with OpenMP compiled here with ``gcc -O3 -march=native -ffast-math -fopenmp``
(numba and gcc are benchmark-only; a missing one is reported and skipped), and the
same C with ``-mprefer-vector-width=512`` (``c_openmp_512``): peridax compiles with
``peridax.compiler_options()``, which asks XLA for 512-bit vectors on CPU, as its own
entry points do. The compute ceiling is the same C compiler's rate on an L1-resident
exp-multiply-add loop (the kernel's arithmetic with no memory traffic), at both widths.

    python benchmarks/throughput.py            # full sweep (5 grids), ~12 min on 2 (shared) cores
    python benchmarks/throughput.py --quick    # 512^2, m = 3 and 12 only
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import json
import os
import pathlib
import platform
import resource
import shutil
import subprocess
import tempfile
import time

# OpenMP threads that spin at barriers lose whole time slices on a shared, loaded machine
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

import peridax as pdx  # noqa: E402

RESULTS = pathlib.Path(__file__).parent / "results"
GCC_FLAGS = ["-O3", "-march=native", "-ffast-math", "-fopenmp"]
# the same with the vector width peridax compiles for (peridax.compiler_options(): 512 bits on CPU)
WIDE_FLAGS = [*GCC_FLAGS, "-mprefer-vector-width=512"]
# peridax's force as XLA compiles it by default, timed beside it: what the wider vectors buy
NARROW_OPTIONS = {"xla_cpu_prefer_vector_width": 256}
FP0, FINF = 1.0, 0.05


class Unavailable(RuntimeError):
    """A reference kernel whose tool (numba, gcc) is missing; the message says why."""


# -- the scene ----------------------------------------------------------------


def periodic_model(n: int, m: float, influence=None) -> pdx.Model:
    """The benchmark's model: unit square, ``n x n`` periodic grid, ``eps = m h``, exponential potential."""
    h = 1.0 / n
    material = pdx.Material(pdx.Exponential(FP0, FINF), influence or pdx.Constant(), horizon=m * h)
    return pdx.Model(material, pdx.Grid((n, n), h, "periodic"))


def field(n: int, dtype, seed: int = 0) -> np.ndarray:
    """Smooth-plus-rough displacement with stretches on both branches of the potential."""
    rng = np.random.default_rng(seed)
    x = (np.arange(n) + 0.5) / n
    smooth = 0.05 * np.sin(2 * np.pi * x)[:, None] * np.cos(4 * np.pi * x)[None, :]
    return (smooth + 2e-3 * rng.standard_normal((n, n))).astype(dtype)


def stencil_of(model: pdx.Model) -> dict:
    """Offsets ``(K, 2)`` and the per-bond constants ``c_o``, ``a_o`` of the reference kernels (float64)."""
    pot, r = model.material.potential, model.bond_length
    weights = np.asarray(model.weights, np.float64)
    return {
        "offsets": np.asarray(model.offsets, np.int64),
        "c": 4.0 * weights * float(pot.fp0) / r,
        "a": float(pot.fp0) / (float(pot.finf) * r),
    }


# -- reference kernels: factory(stencil, shape, dtype) -> force(u) --------------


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
        for command in ([gcc, *flags, "-fPIC", "-c", str(source), "-o", str(objects)],
                        [gcc, "-shared", "-fopenmp", str(objects), "-o", str(library), "-lm"]):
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
        kernel(U.ctypes.data_as(ptr), *longs, ox.ctypes.data_as(ptr), oy.ctypes.data_as(ptr), c.ctypes.data_as(ptr), a.ctypes.data_as(ptr), F.ctypes.data_as(ptr))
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


# -- timing -------------------------------------------------------------------


def interleaved(calls: dict, seconds: float = 1.5, min_rounds: int = 3, warm_up: bool = True) -> dict:
    """Best wall time and process CPU time of each call (after one warm-up each, unless the caller did it).

    The calls take turns, round after round, so that a burst of load on the shared
    machine falls on all of them alike and the ratios of one run stay meaningful.
    """
    for call in calls.values() if warm_up else ():
        call()
    best = {k: {"wall_s": np.inf, "cpu_s": np.inf, "calls": 0} for k in calls}
    rounds, start = 0, time.perf_counter()
    while rounds < min_rounds or time.perf_counter() - start < seconds:
        for k, call in calls.items():
            t0, c0 = time.perf_counter(), time.process_time()
            call()
            b = best[k]
            b["wall_s"], b["cpu_s"], b["calls"] = min(b["wall_s"], time.perf_counter() - t0), min(b["cpu_s"], time.process_time() - c0), b["calls"] + 1
        rounds += 1
    return best


def _compiled(fn, *args, options: dict | None = None):
    """Compile ``fn`` for ``args`` with XLA ``options`` (default ``peridax.compiler_options()``); return
    the executable, compile seconds and XLA's memory estimate (bytes)."""
    t0 = time.perf_counter()
    options = pdx.compiler_options() if options is None else options
    compiled = jax.jit(fn, compiler_options=options).lower(*args).compile()
    seconds = time.perf_counter() - t0
    memory = None
    try:
        mem = compiled.memory_analysis()
        memory = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    except Exception:  # memory analysis is backend-dependent
        pass
    return compiled, seconds, memory


def _rates(bonds: int, t: dict) -> dict:
    return {"bond_updates_per_s": bonds / t["wall_s"], "cpu_bond_updates_per_core_s": bonds / t["cpu_s"]}


def prepare_force(model: pdx.Model, u: np.ndarray, name: str = "force", options: dict | None = None):
    """``model.force`` under jit (``options``: XLA's, default ``peridax.compiler_options()``): the call to
    time, and the result (bond-updates/s, compile time, XLA memory) of its times."""
    bonds = len(model.offsets) * u.size
    uj = jnp.asarray(u)
    compiled, compile_s, memory = _compiled(lambda mo, v: mo.force(v), model, uj, options=options)
    return ({name: lambda: compiled(model, uj).block_until_ready()},
            lambda t: {**_rates(bonds, t[name]), "compile_s": compile_s, "xla_bytes": memory, **t[name]})


def prepare_step(model: pdx.Model, u: np.ndarray):
    """A whole ``simulate`` step (velocity Verlet and its bookkeeping): bond-updates/s.

    The marginal cost of a step: calls of ``S`` and ``2 S`` steps (one save each) are timed
    and the difference divided by ``S``, so the per-call work (initial force, the two
    energy evaluations of the saves) is not charged to the steps.
    """
    bonds = len(model.offsets) * u.size
    steps = int(np.clip(1e8 // bonds, 2, 50))  # a one-step scan compiles differently: not a marginal step
    u0, v0 = jnp.asarray(u), jnp.zeros(u.shape, u.dtype)
    dt = 0.5 * float(model.stable_time_step())
    calls, compile_s, memory = {}, 0.0, None
    for n_steps in (steps, 2 * steps):
        def run(mo, a, b, n_steps=n_steps):
            return pdx.simulate(mo, a, b, dt=dt, steps=n_steps, save_every=n_steps, allow_unstable=True, throw=False).u

        compiled, seconds_c, memory = _compiled(run, model, u0, v0)
        compile_s = max(compile_s, seconds_c)
        calls[f"step_{n_steps}"] = lambda compiled=compiled: compiled(model, u0, v0).block_until_ready()

    def result(t):
        per = {k: max(t[f"step_{2 * steps}"][k] - t[f"step_{steps}"][k], 1e-12) / steps for k in ("wall_s", "cpu_s")}
        return {**_rates(bonds, per), "compile_s": compile_s, "xla_bytes": memory, "steps_per_call": [steps, 2 * steps], **per}

    return calls, result


def prepare_reference(name: str, model: pdx.Model, u: np.ndarray):
    """Reference kernel ``name``: its call and result, or no call and the reason it is skipped."""
    st = stencil_of(model)
    try:
        t0 = time.perf_counter()
        force = REFERENCES[name](st, u.shape, u.dtype)
        prepare = time.perf_counter() - t0
    except Unavailable as why:
        skipped = {"skipped": str(why)}
        return {}, lambda t: skipped
    bonds = len(st["offsets"]) * u.size
    return {name: lambda: force(u)}, lambda t: {**_rates(bonds, t[name]), "prepare_s": prepare, **t[name]}


def measure(prepared: dict, seconds: float = 1.5) -> dict:
    """``{key: (calls, result)}`` timed together (:func:`interleaved`): ``{key: result}``."""
    calls = {name: call for group, _ in prepared.values() for name, call in group.items()}
    times = interleaved(calls, seconds)
    return {key: result(times) for key, (_, result) in prepared.items()}


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "jax": jax.__version__, "backend": jax.default_backend(), "load_average_1min": os.getloadavg()[0]}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="512^2, m = 3 and 12 only")
    parser.add_argument("--grids", type=int, nargs="*", default=[128, 256, 512, 1024, 2048])
    parser.add_argument("--ratios", type=int, nargs="*", default=[2, 3, 4, 6, 12])
    parser.add_argument("--out", default=str(RESULTS / "throughput.json"))
    parser.add_argument("--markdown", action="store_true", help="print the tables of the --out file as markdown (docs/speed.md) and exit")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(pathlib.Path(args.out).read_text())))
        return {}
    grids, ratios = ([512], [3, 12]) if args.quick else (args.grids, args.ratios)
    rows, dtypes = [], (np.float32, np.float64)
    ceiling = {}
    for dtype in dtypes:  # the ceiling at the vector width peridax compiles for, and at gcc's default
        for tag, flags in (("", WIDE_FLAGS), (" 256-bit", GCC_FLAGS)):
            try:
                ceiling[np.dtype(dtype).name + tag] = compute_ceiling(dtype, flags)
            except Unavailable as why:
                ceiling[np.dtype(dtype).name + tag] = {"skipped": str(why)}
    for n in grids:
        for m in ratios:
            model = periodic_model(n, m)
            slow_refs = n == 512 and m == 3  # the slow references only where the targets compare them
            for dtype in dtypes:
                u = field(n, dtype)
                row = {"n": n, "m": m, "K": len(model.offsets), "dtype": np.dtype(dtype).name}
                prepared = {"force": prepare_force(model, u), "step": prepare_step(model, u)}
                if jax.default_backend() == "cpu":
                    prepared["force_256"] = prepare_force(model, u, "force_256", NARROW_OPTIONS)
                for name in REFERENCES:
                    if name.startswith("c_openmp") or slow_refs:
                        prepared[name] = prepare_reference(name, model, u)
                row.update(measure(prepared, seconds=3.0 if slow_refs else 1.5))
                rows.append(row)
                _print_row(row)
    out = {"machine": machine(), "gcc_flags": GCC_FLAGS, "wide_gcc_flags": WIDE_FLAGS, "compiler_options": pdx.compiler_options(), "ceiling": ceiling, "rows": rows,
           "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
    out["summary"] = summary(out)
    pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(args.out).write_text(json.dumps(out, indent=1))
    print(json.dumps(out["summary"], indent=1))
    return out


def _rate(entry) -> str:
    return f"{entry['bond_updates_per_s'] / 1e9:6.2f}" if entry and "bond_updates_per_s" in entry else "     -"


def _print_row(row: dict) -> None:
    if not hasattr(_print_row, "header"):
        _print_row.header = True
        print(f"{'n':>5} {'m':>3} {'K':>4} {'dtype':>8} | G bond-updates/s: {'force':>6} {'f256':>6} {'step':>6} {'C':>6} {'C512':>6} {'numba':>6} {'np.sl':>6} {'np.nl':>6} | compile force/step s | XLA MB")
    f, s = row["force"], row["step"]
    print(
        f"{row['n']:5d} {row['m']:3d} {row['K']:4d} {row['dtype']:>8} |                   {_rate(f)} {_rate(row.get('force_256'))} {_rate(s)} {_rate(row.get('c_openmp'))} {_rate(row.get('c_openmp_512'))}"
        f" {_rate(row.get('numba'))} {_rate(row.get('numpy_slices'))} {_rate(row.get('numpy_list'))} | {f['compile_s']:6.2f} {s['compile_s']:6.2f}"
        f"        | {(f['xla_bytes'] or 0) / 2**20:6.1f}",
        flush=True,
    )


def markdown(out: dict) -> str:
    """docs/speed.md's tables from a results file: every row (CPU time per core), then all references at 512^2, m = 3."""
    g = lambda e, rate="cpu_bond_updates_per_core_s": e[rate] / 1e9 if e and rate in e else float("nan")  # noqa: E731
    lines = ["| n² | m | K | dtype | force G/core-s | force 256-bit G/core-s | step / force | C G/core-s | force / C | C 512-bit G/core-s"
             " | force / C 512-bit | compile force s | compile step s | XLA MB (force) |", "|" + "---|" * 14]
    for r in out["rows"]:
        f, c, w = r["force"], r.get("c_openmp"), r.get("c_openmp_512")
        lines.append(f"| {r['n']}² | {r['m']} | {r['K']} | {r['dtype']} | {g(f):.2f} | {g(r.get('force_256')):.2f} | {g(r['step']) / g(f):.2f}"
                     f" | {g(c):.2f} | {g(f) / g(c):.2f} | {g(w):.2f} | {g(f) / g(w):.2f} | {f['compile_s']:.1f} | {r['step']['compile_s']:.1f}"
                     f" | {(f['xla_bytes'] or 0) / 2**20:.1f} |")
    heads = {"c_openmp": "C/OpenMP", "c_openmp_512": "C/OpenMP 512-bit", "numba": "Numba parallel", "numpy_slices": "NumPy slices",
             "numpy_list": "NumPy neighbour list"}
    for rate, title in (("cpu_bond_updates_per_core_s", "per core-second"), ("bond_updates_per_s", "per second of wall time")):
        lines += ["", f"512², m = 3, bond-updates {title} (G), and peridax's force over each:", "",
                  "| dtype | peridax force | " + " | ".join(heads.values()) + " |", "|" + "---|" * (len(heads) + 2)]
        for r in out["rows"]:
            if r["n"] == 512 and r["m"] == 3:
                f = g(r["force"], rate)
                cells = [f"{g(r.get(n), rate):.3f} (×{f / g(r.get(n), rate):.2f})" for n in heads]
                lines.append(f"| {r['dtype']} | {f:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary(out: dict) -> dict:
    """The target ratios, from the rows of this run: by wall time, and by CPU time per core
    (``cpu``: what each kernel does with the core-seconds it gets, robust to other load on a shared machine)."""
    res = {}
    for row in out["rows"]:
        key = f"{row['dtype']} n={row['n']} m={row['m']}"
        force = row["force"]["bond_updates_per_s"]
        for rate, tag in (("bond_updates_per_s", "wall"), ("cpu_bond_updates_per_core_s", "cpu")):
            force = row["force"][rate]
            entry = {"force_G": force / 1e9, "step_over_force": row["step"][rate] / force}
            if "force_256" in row:
                entry["force_over_force_256"] = force / row["force_256"][rate]
            for name in REFERENCES:
                ref = row.get(name)
                if ref and rate in ref:
                    entry[f"force_over_{name}"] = force / ref[rate]
            ceil = out["ceiling"].get(row["dtype"], {})
            if rate in ceil:
                entry["fraction_of_ceiling"] = force / ceil[rate]
            res[f"{key} ({tag})"] = entry
    for dtype in ("float32", "float64"):
        for n in {r["n"] for r in out["rows"]}:
            by_m = {r["m"]: r["force"] for r in out["rows"] if r["dtype"] == dtype and r["n"] == n}
            if 3 in by_m and 12 in by_m:
                res[f"{dtype} n={n} m12_over_m3 (wall)"] = by_m[12]["bond_updates_per_s"] / by_m[3]["bond_updates_per_s"]
                res[f"{dtype} n={n} m12_over_m3 (cpu)"] = by_m[12]["cpu_bond_updates_per_core_s"] / by_m[3]["cpu_bond_updates_per_core_s"]
                res[f"{dtype} n={n} m12_compile_s"] = by_m[12]["compile_s"]
    return res


if __name__ == "__main__":
    main()
