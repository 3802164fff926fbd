"""Bond-updates per second of ``Model.force`` and of a whole ``simulate`` step.

Periodic unit square, exponential potential, constant J, partial-area quadrature;
float32 and float64; grids 256^2, 512^2, 1024^2; m = 3 and 6. A bond-update is one
(node, offset) pair per evaluation, each pair counted from both ends. Reports the
best wall time after compilation, the CPU time per core (robust to other load on a
shared machine), the compile time and XLA's memory estimate (arguments + outputs +
temporaries) of each compiled function, and the process's peak resident memory.

    python benchmarks/force.py      # ~3 min on 2 idle cores; writes benchmarks/results/force.json
"""

from __future__ import annotations

import numpy as np
from harness import parser as harness_parser
from harness import peak_rss_bytes, write_json
from throughput import field, measure, periodic_model, prepare_force, prepare_step


def main(argv=None) -> dict:
    parser = harness_parser(__doc__, "force.json")
    parser.add_argument("--grids", type=int, nargs="*", default=[256, 512, 1024])
    parser.add_argument("--ratios", type=int, nargs="*", default=[3, 6])
    args = parser.parse_args(argv)
    rows = []
    print(
        f"{'n':>5} {'m':>2} {'K':>4} {'dtype':>8} | force G/s wall  cpu/core | step G/s wall  cpu/core | compile force step s | XLA MB force step"
    )
    for n in args.grids:
        for m in args.ratios:
            model = periodic_model(n, m)
            for dtype in (np.float32, np.float64):
                u = field(n, dtype)
                timed = measure({"force": prepare_force(model, u), "step": prepare_step(model, u)})
                f, s = timed["force"], timed["step"]
                rows.append({"n": n, "m": m, "K": len(model.offsets), "dtype": np.dtype(dtype).name, "force": f, "step": s})
                mb = [(x["xla_bytes"] or 0) / 2**20 for x in (f, s)]
                print(
                    f"{n:5d} {m:2d} {len(model.offsets):4d} {np.dtype(dtype).name:>8} | {f['bond_updates_per_s'] / 1e9:13.2f} {f['cpu_bond_updates_per_core_s'] / 1e9:9.2f}"
                    f" | {s['bond_updates_per_s'] / 1e9:12.2f} {s['cpu_bond_updates_per_core_s'] / 1e9:9.2f} | {f['compile_s']:12.2f} {s['compile_s']:5.2f}"
                    f" | {mb[0]:8.1f} {mb[1]:5.1f}",
                    flush=True,
                )
    out = write_json(args.out, {"rows": rows, "peak_rss_bytes": peak_rss_bytes()})
    print(f"peak resident memory {out['peak_rss_bytes'] / 2**20:.0f} MB; wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
