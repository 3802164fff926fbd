"""A full disk at 10 sizes from 100 KB to 2 MB: every run must end cleanly.

Each size is a fresh tmpfs of that size (``mount -t tmpfs``, needs root; ``--ulimit`` uses a
file-size limit instead) holding the run folder of ``peridax run standing_wave --set
grid.shape=[24,24] --set outputs.saves=60 --set outputs.figures=false`` (a results file of about
0.9 MB, so the small sizes fail at the first commit and the large ones at the end-of-run copy or
not at all). Checks: exit status 0, or 1 with the documented message; never a signal (segfault);
no temporary file left; the results file opens and its committed saves load.

    python benchmarks/disk_full.py [--ulimit]

Writes benchmarks/results/disk_full.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from peridax import io as io  # noqa: E402

SIZES_KB = [100, 200, 300, 400, 600, 800, 1000, 1200, 1600, 2000]
RUN = ["run", "standing_wave", "--set", "grid.shape=[24,24]", "--set", "outputs.saves=60", "--set", "outputs.figures=false"]


def one(size_kb: int, work: Path, env: dict, ulimit: bool) -> dict:
    mount = work / f"disk{size_kb}"
    mount.mkdir()
    limit = size_kb * 1024
    if not ulimit:
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mount)], check=True)
    try:
        out = mount / "run"
        p = subprocess.run(
            [sys.executable, "-m", "peridax", *RUN, "--out", str(out)],
            env=env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
            preexec_fn=(lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))) if ulimit else None,
        )
        left = sorted(q.name for q in out.glob("*.tmp*")) if out.exists() else []
        try:
            saves, status = io.completed_saves(out), io.read_info(out, with_fields=False).status
            readable = saves == 0 or io.load(out).t.shape[0] == saves
        except io.ResultsError as e:
            saves, status, readable = None, None, f"unreadable: {e}"
        message = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
        return {
            "size_kB": size_kb,
            "exit_status": p.returncode,
            "documented_message": p.returncode == 0 or "could not write to" in message,
            "message": message[:300],
            "leftover_temporary_files": left,
            "saves_kept": saves,
            "status": status,
            "saves_readable": readable,
            "file_bytes": (out / io.RESULTS).stat().st_size if (out / io.RESULTS).exists() else 0,
        }
    finally:
        if not ulimit:
            subprocess.run(["umount", str(mount)], check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ulimit", action="store_true", help="a file-size limit (ulimit -f) instead of a tmpfs")
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    with tempfile.TemporaryDirectory() as tmp:
        env["JAX_COMPILATION_CACHE_DIR"], env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(Path(tmp) / "cache"), "0"
        rows = []
        for size in SIZES_KB:
            rows.append(one(size, Path(tmp), env, args.ulimit))
            print(rows[-1], flush=True)
    mode = "ulimit -f" if args.ulimit else "tmpfs"
    path = ROOT / "benchmarks" / "results" / "disk_full.json"
    result = json.loads(path.read_text()) if path.exists() else {}
    result[mode] = {
        "rows": rows,
        "all_clean": all(
            r["exit_status"] in (0, 1)
            and r["documented_message"]
            and not r["leftover_temporary_files"]
            and r["saves_readable"] is True
            for r in rows
        ),
    }
    result["command"] = "python benchmarks/disk_full.py [--ulimit]"
    result["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform(), "note": "2 CPU cores shared with other jobs"}
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
