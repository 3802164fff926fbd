"""Large grids: the force's rate at 4096^2 against 512^2 in one run, peak memory against the state, and the roofline.

Each grid runs in a child process (its peak resident memory, ``resource.getrusage``, is
that grid's alone): ``Model.force`` compiled once (XLA's ``memory_analysis``), timed in
turns with a 512^2 force of the same child, and one ``simulate`` of a few steps (its
XLA buffers and peak resident memory, against the state ``u, v`` and the force).

Roofline (``--roofline``): a stream copy ``y = x + 1`` of a field of the grid's size,
timed in the same child, gives the memory bandwidth ``B`` (bytes read + written / s);
the force moves at least ``(P + N) b`` bytes per evaluation (the padded field read once,
the force written once; ``P`` padded nodes, ``N`` nodes, ``b`` bytes per value), so its
roofline rate is ``B / ((P + N) b)`` evaluations per second, and the loop over groups of
``GROUP`` offsets (the default of ``pdx.integrate.offsets_per_pass``, set here explicitly) moves
``G (P + 2 N) b`` (``G`` groups: each reads the padded field and reads and writes the sum). The
script reports the measured rate against both. The memory run's estimate is
``pdx.batch.sweep_memory`` of a batch of one (``sweep_memory_bytes``; files before it hold the
internal single-run estimate, ``simulate_estimate_bytes``).

    python -m benchmarks large_grid                         # 4096^2 float32, m = 3
    python -m benchmarks large_grid --grids 4096 8192 --roofline --out DIR/roofline.json   # on a GPU
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

from benchmarks import harness
from benchmarks.harness import markdown_table, read_json, write_json

REFERENCE_N = 512
GROUP = {"float32": 32, "float64": 16}  # offsets per fused pass: the library's defaults (docs/speed.md)


def child(n: int, m: int, dtype: str, steps: int, roofline: bool, reference_n: int = REFERENCE_N) -> dict:
    """One grid in this process: the force at ``n`` and at ``reference_n`` in turns, a short run, the stream copy."""
    import jax
    import jax.numpy as jnp

    import peridax as pdx
    from benchmarks.harness import compiled, interleaved, peak_rss_bytes
    from benchmarks.throughput import field, periodic_model

    out = {"n": n, "m": m, "dtype": dtype, "backend": jax.default_backend(), "device": str(jax.devices()[0])}
    out["reference_n"] = reference_n
    calls = {}
    for size in dict.fromkeys((n, reference_n)):
        model = periodic_model(size, m)
        u = jnp.asarray(field(size, np.dtype(dtype)))
        with pdx.integrate.offsets_per_pass(GROUP[dtype]):
            exe, compile_s, xla = compiled(lambda mo, v: mo.force(v), model, u)
        calls[size] = lambda exe=exe, model=model, u=u: exe(model, u).block_until_ready()
        b, k, p = u.dtype.itemsize, len(model.offsets), model.pad
        out[f"force_{size}"] = {"K": k, "pad": p, "compile_s": compile_s, "xla_bytes": xla, "bonds": k * size * size}
        out[f"force_{size}"]["bytes_min"] = ((size + 2 * p) ** 2 + size * size) * b
        out[f"force_{size}"]["bytes_groups"] = -(-k // GROUP[dtype]) * ((size + 2 * p) ** 2 + 2 * size * size) * b
    if roofline:
        x = jnp.zeros((n, n), np.dtype(dtype))
        copy = jax.jit(lambda a: a + 1)
        copy(x).block_until_ready()
        calls["stream"] = lambda: copy(x).block_until_ready()
    times = interleaved(calls, seconds=3.0)
    for size in dict.fromkeys((n, reference_n)):
        f = out[f"force_{size}"]
        f.update(times[size], bond_updates_per_s=f["bonds"] / times[size]["wall_s"])
        f["cpu_bond_updates_per_core_s"] = f["bonds"] / times[size]["cpu_s"]
    if roofline:
        bandwidth = 2 * n * n * np.dtype(dtype).itemsize / times["stream"]["wall_s"]
        f = out[f"force_{n}"]
        out["roofline"] = {
            "stream_bytes_per_s": bandwidth,
            "force_bytes_per_s_min": f["bytes_min"] / f["wall_s"],
            "fraction_of_roofline_min": f["bytes_min"] / f["wall_s"] / bandwidth,
            "fraction_of_roofline_groups": f["bytes_groups"] / f["wall_s"] / bandwidth,
        }
    out.update(_run_memory(pdx, periodic_model(n, m), n, dtype, steps))
    out["peak_rss_bytes"] = peak_rss_bytes()
    return out


def _run_memory(pdx, model, n: int, dtype: str, steps: int) -> dict:
    """One ``simulate`` of ``steps`` steps (one save at the end): XLA's buffers, the estimate, the state's size."""
    import jax
    import jax.numpy as jnp

    from benchmarks.harness import compiled

    u = jnp.asarray(np.zeros((n, n), dtype))
    dt = 0.5 * float(model.stable_time_step())

    def run(mo, a, b):
        return pdx.simulate(mo, a, b, dt=dt, steps=steps, save_every=steps, throw=False)

    exe, compile_s, xla = compiled(run, model, u, u)
    jax.block_until_ready(exe(model, u, u))
    b = u.dtype.itemsize
    return {
        "state_bytes": 3 * n * n * b,  # u, v and the force
        "simulate_xla_bytes": xla,
        "sweep_memory_bytes": pdx.batch.sweep_memory(model, 1, steps=steps, save_every=steps, save="uv", dtype=u.dtype).total,
        "simulate_compile_s": compile_s,
    }


def main(argv=None) -> dict:
    p = harness.parser(__doc__, "large_grid.json", markdown=True, quick="a 32^2 grid against 64^2, 2 steps")
    p.add_argument("--grids", type=int, nargs="*", default=[4096])
    p.add_argument("--ratio", type=int, default=3, help="m = horizon / spacing")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--steps", type=int, default=4, help="steps of the memory run")
    p.add_argument("--roofline", action="store_true", help="also time a stream copy and report the roofline")
    p.add_argument("--timeout", type=float, default=600, help="seconds per grid (its child is stopped after)")
    p.add_argument(
        "--reference", type=int, default=REFERENCE_N, help=f"the grid each one is timed against (default {REFERENCE_N})"
    )
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.quick:
        args.grids, args.reference, args.steps = [32], 64, 2
    if args.child:
        result = child(args.child, args.ratio, args.dtype, args.steps, args.roofline, args.reference)
        print("RESULT" + json.dumps(result), flush=True)
        return result
    if args.markdown:
        print(markdown(read_json(args.out)))
        return {}
    rows = [_in_child(n, args) for n in args.grids]
    out = write_json(args.out, {"rows": rows})
    print(markdown(out))
    return out


def _in_child(n: int, args) -> dict:
    command = [
        sys.executable,
        "-m",
        "benchmarks",
        "large_grid",
        "--child",
        str(n),
        "--ratio",
        str(args.ratio),
        "--dtype",
        args.dtype,
    ]
    command += ["--reference", str(args.reference)]
    command += ["--steps", str(args.steps)] + (["--roofline"] if args.roofline else [])
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=args.timeout, cwd=harness.ROOT)
    except subprocess.TimeoutExpired:
        return {"n": n, "skipped": f"stopped after {args.timeout} s"}
    lines = [s for s in proc.stdout.splitlines() if s.startswith("RESULT")]
    if proc.returncode or not lines:
        return {"n": n, "skipped": f"child failed (rc {proc.returncode}): {proc.stderr[-2000:]}"}
    return json.loads(lines[-1][len("RESULT") :])


def markdown(out: dict) -> str:
    """The rate at each grid over 512^2 (same child, in turns), memory against the state, the roofline."""
    rows = []
    for r in out["rows"]:
        if "skipped" in r:
            rows.append([f"{r['n']}²", r["skipped"]] + [""] * 7)
            continue
        reference_n = r.get("reference_n", REFERENCE_N)
        big, ref = r[f"force_{r['n']}"], r[f"force_{reference_n}"]
        estimate = r.get("sweep_memory_bytes", r.get("simulate_estimate_bytes"))
        roof = r.get("roofline", {})
        rows.append(
            [
                f"{r['n']}² {r['dtype']} m = {r['m']}",
                f"{big['bond_updates_per_s'] / 1e9:.2f}",
                f"{ref['bond_updates_per_s'] / 1e9:.2f}",
                f"{big['bond_updates_per_s'] / ref['bond_updates_per_s']:.2f}"
                f" (CPU time: {big['cpu_bond_updates_per_core_s'] / ref['cpu_bond_updates_per_core_s']:.2f})",
                f"{r['state_bytes'] / 2**20:.0f}",
                f"{(r['simulate_xla_bytes'] or 0) / 2**20:.0f} (estimate {estimate / 2**20:.0f})",
                f"{r['peak_rss_bytes'] / 2**20:.0f}",
                f"{roof['stream_bytes_per_s'] / 1e9:.1f}" if roof else "-",
                f"{roof['fraction_of_roofline_min']:.2f} / {roof['fraction_of_roofline_groups']:.2f}" if roof else "-",
            ]
        )
    header = [
        "grid",
        "force G bond-updates/s",
        "reference grid (512²) same run",
        "ratio (wall; per core-second)",
        "state u, v, force MiB",
        "simulate XLA MiB",
        "peak RSS MiB",
        "stream GB/s",
        "roofline fraction (min / groups)",
    ]
    return markdown_table(header, rows)


if __name__ == "__main__":
    main()
