"""Bond throughput of peridax against reference kernels of the same physics, all in one run.

Every kernel computes the periodic-grid force of the exponential potential over the
model's stencil (the same offsets and weights as ``peridax.Model.force``; formula and
kernels in :mod:`reference`); a row's kernels take turns (``harness.interleaved``). Numba
and NumPy, tenths of a second to seconds per call, run at 512², m = 3 only, in turns of
their own with peridax's force. A bond-update is one (node, offset) pair per evaluation,
each pair counted from both ends as the full stencil does. References: NumPy with a
neighbour list, NumPy with array slices, Numba and C/OpenMP (``gcc -O3 -march=native
-ffast-math -fopenmp``; numba and gcc are benchmark-only, a missing one is reported and
skipped), and the same C with ``-mprefer-vector-width=512`` (``c_openmp_512``): peridax
compiles with ``peridax.compiler_options()``, which asks XLA for 512-bit vectors on CPU,
as its own entry points do. The compute ceiling is the same C compiler's rate on an
L1-resident exp-multiply-add loop (the kernel's arithmetic with no memory traffic), at
both widths. Two versions of peridax side by side: ``python -m benchmarks compare``.

    python -m benchmarks throughput            # full sweep (5 grids), ~12 min on 2 (shared) cores
    python -m benchmarks throughput --quick    # 32^2, m = 3, the force and the C builds: seconds
    python -m benchmarks throughput --grids 512 4096 --ratios 3   # the 4096^2 row and its rate over 512^2
    python -m benchmarks throughput --force-only --groups 16 32   # the force at other group sizes beside it
    python -m benchmarks throughput --peridax-only --grids 256 512 1024 --ratios 3 6 --out benchmarks/results/force.json

``--peridax-only`` times peridax's force and whole step alone (no reference, no 256-bit build): the
rows of ``results/force.json`` (formerly ``benchmarks/force.py``).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness
from benchmarks.harness import compiled, interleaved, peak_rss_bytes, rates, read_json, write_json
from benchmarks.reference import GCC_FLAGS, REFERENCES, WIDE_FLAGS, Unavailable, compute_ceiling, field, stencil_of

# peridax's force as XLA compiles it by default, timed beside it: what the wider vectors buy
NARROW_OPTIONS = {"xla_cpu_prefer_vector_width": 256}
# references of tenths of a second to seconds per call at 512², m = 3: timed in turns of their own with
# peridax's force (in the row's turns they would leave the fast kernels three calls each)
SLOW_REFERENCES = ("numpy_list", "numpy_slices", "numba")
FP0, FINF = 1.0, 0.05


# -- the scene ----------------------------------------------------------------


def periodic_model(n: int, m: float, influence=None, potential=None) -> pdx.Model:
    """The benchmark's model: unit square, ``n x n`` periodic grid, ``eps = m h``, exponential potential."""
    h = 1.0 / n
    material = pdx.Material(potential or pdx.Exponential(FP0, FINF), influence or pdx.Constant(), horizon=m * h)
    return pdx.Model(material, pdx.Grid((n, n), h, "periodic"))


class XlaExp(pdx.Exponential):
    """The exponential potential as peridax had it before its own ``exp``: XLA's ``exp``, scalars not folded."""

    def d1(self, s):
        return self.fp0 * jnp.exp(-self._z(s))

    def scaled_d1(self, eta2, inv_r, coef):
        return coef * self.d1(eta2 * inv_r)


class PolyExpUnfolded(pdx.Exponential):
    """peridax's polynomial ``exp`` with the per-offset scalars multiplied per bond (as in :class:`XlaExp`)."""

    def scaled_d1(self, eta2, inv_r, coef):
        return coef * self.d1(eta2 * inv_r)


# --variants: the same force with each kernel variant measured on the way to the current one
VARIANTS = {"force_xla_exp": XlaExp, "force_poly_exp_unfolded": PolyExpUnfolded}


# -- timing -------------------------------------------------------------------


def program(executable) -> dict:
    """What XLA made of a compiled call: loop fusions, while loops and a digest of its optimized HLO.

    The digest is of the text without metadata, stack frames and instruction names, so two
    versions of peridax that compile to the same program (same ops, shapes, fusions) have the same one.
    """
    text = executable.as_text()
    body = [line for line in text.splitlines() if "file_name_id" not in line and not re.match(r"^\d+ ", line)]
    normal = "\n".join(re.sub(r"%[\w.-]+", "%", re.sub(r", metadata=\{[^}]*\}", "", line)) for line in body)
    normal = re.sub(r"\.\d+", "", normal)
    return {
        "fusions": len(re.findall(r"= \S+ fusion\(", text)),
        "while_loops": len(re.findall(r" while\(", text)),
        "hlo_digest": hashlib.sha256(normal.encode()).hexdigest()[:16],
    }


def prepare_force(model: pdx.Model, u: np.ndarray, name: str = "force", options: dict | None = None):
    """``model.force`` under jit (``options``: XLA's, default ``peridax.compiler_options()``): the call to
    time, and the result (bond-updates/s, compile time, XLA memory) of its times."""
    bonds = len(model.offsets) * u.size
    uj = jnp.asarray(u)
    executable, compile_s, memory = compiled(lambda mo, v: mo.force(v), model, uj, options=options)
    shape = program(executable)
    return (
        {name: lambda: executable(model, uj).block_until_ready()},
        lambda t: {**rates(bonds, t[name]), "compile_s": compile_s, "xla_bytes": memory, "program": shape, **t[name]},
    )


def prepare_grouped(model: pdx.Model, u: np.ndarray, group: int):
    """The force compiled with at most ``group`` offsets per fused pass (``pdx.integrate.offsets_per_pass``), as ``force_group_<group>``."""
    with pdx.integrate.offsets_per_pass(group):  # a compile option: prepare_force compiles inside the block
        return prepare_force(model, u, f"force_group_{group}")


def prepare_step(model: pdx.Model, u: np.ndarray, steps: int | None = None):
    """A whole ``simulate`` step (velocity Verlet and its bookkeeping): bond-updates/s.

    The marginal cost of a step: calls of ``S`` and ``2 S`` steps (one save each) are timed
    and the difference divided by ``S``, so the per-call work (initial force, the two
    energy evaluations of the saves) is not charged to the steps. ``S = steps``, default
    ``1e8`` bond-updates' worth, clipped to ``[2, 50]``.
    """
    bonds = len(model.offsets) * u.size
    if steps is not None and steps < 2:
        raise ValueError(f"steps must be >= 2 (a one-step scan compiles differently: not a marginal step), got {steps}")
    steps = steps or int(np.clip(1e8 // bonds, 2, 50))
    u0, v0 = jnp.asarray(u), jnp.zeros(u.shape, u.dtype)
    dt = 0.5 * float(model.stable_time_step())
    calls, compile_s, memory, shape = {}, 0.0, None, {}
    for n_steps in (steps, 2 * steps):

        def run(mo, a, b, n_steps=n_steps):
            return pdx.simulate(mo, a, b, dt=dt, steps=n_steps, save_every=n_steps, allow_unstable=True, throw=False).u

        executable, seconds_c, memory = compiled(run, model, u0, v0)
        compile_s, shape = max(compile_s, seconds_c), program(executable)
        calls[f"step_{n_steps}"] = lambda executable=executable: executable(model, u0, v0).block_until_ready()

    def result(t):
        per = {k: max(t[f"step_{2 * steps}"][k] - t[f"step_{steps}"][k], 1e-12) / steps for k in ("wall_s", "cpu_s")}
        return {
            **rates(bonds, per),
            "compile_s": compile_s,
            "xla_bytes": memory,
            "steps_per_call": [steps, 2 * steps],
            "program": shape,
            **per,
        }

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
    return {name: lambda: force(u)}, lambda t: {**rates(bonds, t[name]), "prepare_s": prepare, **t[name]}


def turns_of(row: dict, name: str) -> dict:
    """The timings ``name`` took turns in: the slow references' own (older files: the row's), else the row's."""
    return row.get("beside_slow_references", row) if name in SLOW_REFERENCES else row


def measure(prepared: dict, seconds: float = 1.5) -> dict:
    """``{key: (calls, result)}`` timed together (:func:`interleaved`): ``{key: result}``."""
    calls = {name: call for group, _ in prepared.values() for name, call in group.items()}
    times = interleaved(calls, seconds)
    return {key: result(times) for key, (_, result) in prepared.items()}


def main(argv=None) -> dict:
    parser = harness.parser(
        __doc__, "throughput.json", markdown=True, quick="32^2, m = 3, the force and the C builds, 0.2 s of turns"
    )
    parser.add_argument("--grids", type=int, nargs="*", default=[128, 256, 512, 1024, 2048])
    parser.add_argument("--ratios", type=int, nargs="*", default=[2, 3, 4, 6, 12])
    parser.add_argument(
        "--seconds",
        type=float,
        default=1.5,
        help="wall time each row's calls take turns for (default 1.5; at least 3 for the slow references' turns)",
    )
    parser.add_argument(
        "--groups", type=int, nargs="*", default=[], help="also time the force with at most this many offsets per fused pass"
    )
    parser.add_argument("--variants", action="store_true", help="also time the force's kernel variants (VARIANTS)")
    parser.add_argument(
        "--force-only",
        action="store_true",
        help="time peridax's force and the two C builds only (no step, no 256-bit build, no slow references)",
    )
    parser.add_argument(
        "--peridax-only", action="store_true", help="time peridax's force and step only (no reference, no 256-bit build)"
    )
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(read_json(args.out)))
        return {}
    if args.quick:
        args.grids, args.ratios, args.seconds, args.force_only = [32], [3], 0.2, True
    # OpenMP threads that spin at barriers lose whole time slices on a shared, loaded machine
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    with harness.precision(True):
        return sweep(args)


def sweep(args) -> dict:
    """Every row of ``args.grids`` x ``args.ratios`` x (float32, float64): its kernels in turns; printed and written."""
    grids, ratios = args.grids, args.ratios
    references = () if args.peridax_only else tuple(REFERENCES)
    rows, dtypes = [], (np.float32, np.float64)
    ceiling = {}
    for dtype in dtypes if references else ():  # the ceiling at the vector width peridax compiles for, and at gcc's default
        for tag, flags in (("", WIDE_FLAGS), (" 256-bit", GCC_FLAGS)):
            try:
                ceiling[np.dtype(dtype).name + tag] = compute_ceiling(dtype, flags)
            except Unavailable as why:
                ceiling[np.dtype(dtype).name + tag] = {"skipped": str(why)}
    for n in grids:
        for m in ratios:
            model = periodic_model(n, m)
            slow_refs = (
                n == 512 and m == 3 and not (args.force_only or args.peridax_only)
            )  # the slow references at one size only (minutes)
            for dtype in dtypes:
                u = field(n, dtype)
                row = {"n": n, "m": m, "K": len(model.offsets), "dtype": np.dtype(dtype).name}
                prepared = {"force": prepare_force(model, u)}
                if not args.force_only:
                    prepared["step"] = prepare_step(model, u)
                for group in args.groups:
                    prepared[f"force_group_{group}"] = prepare_grouped(model, u, group)
                for name, family in VARIANTS.items() if args.variants else ():
                    prepared[name] = prepare_force(periodic_model(n, m, potential=family(FP0, FINF)), u, name)
                if jax.default_backend() == "cpu" and not (args.force_only or args.peridax_only):
                    prepared["force_256"] = prepare_force(model, u, "force_256", NARROW_OPTIONS)
                for name in references:
                    if name not in SLOW_REFERENCES:
                        prepared[name] = prepare_reference(name, model, u)
                row.update(measure(prepared, seconds=args.seconds))
                if slow_refs:
                    slow = {"force": prepared["force"], **{name: prepare_reference(name, model, u) for name in SLOW_REFERENCES}}
                    row["beside_slow_references"] = measure(slow, seconds=max(3.0, args.seconds))
                rows.append(row)
                _print_row(row)
    out = {
        "gcc_flags": GCC_FLAGS,
        "wide_gcc_flags": WIDE_FLAGS,
        "compiler_options": pdx.compiler_options(),
        "ceiling": ceiling,
        "rows": rows,
        "peak_rss_bytes": peak_rss_bytes(),
    }
    out = write_json(args.out, {**out, "summary": summary(out)})
    print(json.dumps(out["summary"], indent=1))
    return out


def _rate(entry) -> str:
    return f"{entry['bond_updates_per_s'] / 1e9:6.2f}" if entry and "bond_updates_per_s" in entry else "     -"


def _print_row(row: dict) -> None:
    if not hasattr(_print_row, "header"):
        _print_row.header = True
        print(
            f"{'n':>5} {'m':>3} {'K':>4} {'dtype':>8} | G bond-updates/s: {'force':>6} {'f256':>6} {'step':>6} {'C':>6} {'C512':>6} {'numba':>6} {'np.sl':>6} {'np.nl':>6} | compile force/step s | XLA MB"
        )
    f, s = row["force"], row.get("step", {"compile_s": float("nan")})
    print(
        f"{row['n']:5d} {row['m']:3d} {row['K']:4d} {row['dtype']:>8} |                   {_rate(f)} {_rate(row.get('force_256'))} {_rate(s)} {_rate(row.get('c_openmp'))} {_rate(row.get('c_openmp_512'))}"
        f" {_rate(row.get('numba'))} {_rate(row.get('numpy_slices'))} {_rate(row.get('numpy_list'))} | {f['compile_s']:6.2f} {s['compile_s']:6.2f}"
        f"        | {(f['xla_bytes'] or 0) / 2**20:6.1f}",
        flush=True,
    )


def markdown(out: dict) -> str:
    """docs/speed.md's tables from a results file: every row (CPU time per core), then all references at 512^2, m = 3."""
    g = lambda e, rate="cpu_bond_updates_per_core_s": e[rate] / 1e9 if e and rate in e else float("nan")  # noqa: E731
    lines = [
        "| n² | m | K | dtype | force G/core-s | force 256-bit G/core-s | step / force | C G/core-s | force / C | C 512-bit G/core-s"
        " | force / C 512-bit | compile force s | compile step s | XLA MB (force) |",
        "|" + "---|" * 14,
    ]
    for r in out["rows"]:
        f, c, w = r["force"], r.get("c_openmp"), r.get("c_openmp_512")
        lines.append(
            f"| {r['n']}² | {r['m']} | {r['K']} | {r['dtype']} | {g(f):.2f} | {g(r.get('force_256')):.2f} | {g(r.get('step')) / g(f):.2f}"
            f" | {g(c):.2f} | {g(f) / g(c):.2f} | {g(w):.2f} | {g(f) / g(w):.2f} | {f['compile_s']:.1f} | {r.get('step', {}).get('compile_s', float('nan')):.1f}"
            f" | {(f['xla_bytes'] or 0) / 2**20:.1f} |"
        )
    heads = {
        "c_openmp": "C/OpenMP",
        "c_openmp_512": "C/OpenMP 512-bit",
        "numba": "Numba parallel",
        "numpy_slices": "NumPy slices",
        "numpy_list": "NumPy neighbour list",
    }
    for rate, title in (("cpu_bond_updates_per_core_s", "per core-second"), ("bond_updates_per_s", "per second of wall time")):
        lines += [
            "",
            f"512², m = 3, bond-updates {title} (G), and peridax's force over each (over Numba and NumPy: the force timed in their turns):",
            "",
            "| dtype | peridax force | " + " | ".join(heads.values()) + " |",
            "|" + "---|" * (len(heads) + 2),
        ]
        for r in out["rows"]:
            if r["n"] == 512 and r["m"] == 3:
                f = g(r["force"], rate)
                cells = []
                for n in heads:
                    ref, force = g(turns_of(r, n).get(n), rate), g(turns_of(r, n)["force"], rate)
                    cells.append(f"{ref:.3f} (×{force / ref:.2f})")
                lines.append(f"| {r['dtype']} | {f:.2f} | " + " | ".join(cells) + " |")
    variants = [r for r in out["rows"] if all(name in r for name in VARIANTS)]
    if variants:
        lines += [
            "",
            "The force's kernel variants, G bond-updates per core-second (and the current force over each):",
            "",
            "| n² | m | dtype | XLA exp (before) | polynomial exp, scalars per bond | polynomial exp, scalars folded (now)"
            " | C/OpenMP | C/OpenMP 512-bit | now / C 512-bit |",
            "|" + "---|" * 9,
        ]
        for r in variants:
            f = g(r["force"])
            cells = [f"{g(r[n]):.2f} (×{f / g(r[n]):.2f})" for n in VARIANTS]
            lines.append(
                f"| {r['n']}² | {r['m']} | {r['dtype']} | " + " | ".join(cells) + f" | {f:.2f} | {g(r.get('c_openmp')):.2f}"
                f" | {g(r.get('c_openmp_512')):.2f} | {f / g(r.get('c_openmp_512')):.2f} |"
            )
    return "\n".join(lines)


def summary(out: dict) -> dict:
    """The ratios to peridax's force, from the rows of this run: by wall time, and by CPU time per core
    (``cpu``: what each kernel does with the core-seconds it gets, robust to other load on a shared machine)."""
    res = {}
    for row in out["rows"]:
        key = f"{row['dtype']} n={row['n']} m={row['m']}"
        for rate, tag in (("bond_updates_per_s", "wall"), ("cpu_bond_updates_per_core_s", "cpu")):
            force = row["force"][rate]
            entry = {"force_G": force / 1e9}
            if "step" in row:
                entry["step_over_force"] = row["step"][rate] / force
            if "force_256" in row:
                entry["force_over_force_256"] = force / row["force_256"][rate]
            for name in (*REFERENCES, *VARIANTS, *(k for k in row if k.startswith("force_group_"))):
                turns = turns_of(row, name)
                ref = turns.get(name)
                if ref and rate in ref:
                    entry[f"force_over_{name}"] = turns["force"][rate] / ref[rate]
            ceil = out["ceiling"].get(row["dtype"], {})
            if rate in ceil:
                entry["fraction_of_ceiling"] = force / ceil[rate]
            res[f"{key} ({tag})"] = entry
    for dtype in ("float32", "float64"):
        for n in {r["n"] for r in out["rows"]}:
            by_m = {r["m"]: r["force"] for r in out["rows"] if r["dtype"] == dtype and r["n"] == n}
            if 3 in by_m and 12 in by_m:
                res[f"{dtype} n={n} m12_over_m3 (wall)"] = by_m[12]["bond_updates_per_s"] / by_m[3]["bond_updates_per_s"]
                res[f"{dtype} n={n} m12_over_m3 (cpu)"] = (
                    by_m[12]["cpu_bond_updates_per_core_s"] / by_m[3]["cpu_bond_updates_per_core_s"]
                )
                res[f"{dtype} n={n} m12_compile_s"] = by_m[12]["compile_s"]
    res.update(_over_512(out["rows"]))
    return res


def _over_512(rows: list) -> dict:
    """The force's rate at each grid over its rate at 512^2 (same dtype and m, same run): the large-grid rows."""
    res = {}
    ref = {(r["dtype"], r["m"]): r["force"] for r in rows if r["n"] == 512}
    for r in rows:
        base = ref.get((r["dtype"], r["m"]))
        if base is not None and r["n"] > 512:
            for rate, tag in (("bond_updates_per_s", "wall"), ("cpu_bond_updates_per_core_s", "cpu")):
                res[f"{r['dtype']} n={r['n']} m={r['m']} force_over_n512 ({tag})"] = r["force"][rate] / base[rate]
    return res


if __name__ == "__main__":
    main()
