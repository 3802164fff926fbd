"""``benchmarks/gpu.sh`` fails loudly, before any benchmark, where no GPU is visible (as on the CPU test machines)."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "gpu.sh"
BASH = shutil.which("bash") or "/bin/bash"


def _run(tmp_path: Path, path: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=path, JAX_PLATFORMS="cpu")
    before = set((ROOT / "benchmarks" / "results").iterdir())
    proc = subprocess.run([BASH, str(SCRIPT)], env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert set((ROOT / "benchmarks" / "results").iterdir()) == before  # no results folder made
    return proc


def test_no_nvidia_smi_fails_before_any_benchmark(tmp_path):
    # a PATH with the shell tools and python, but no nvidia-smi
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("dirname", "grep", "timeout", "tee", "tr", "head", "mkdir"):
        target = shutil.which(tool)
        if target:
            (bin_dir / tool).symlink_to(target)
    proc = _run(tmp_path, str(bin_dir))
    assert proc.returncode == 2
    assert "gpu.sh: no NVIDIA GPU visible (nvidia-smi missing or lists no GPU); nothing was run" in proc.stderr
    assert proc.stdout == ""


def test_a_gpu_listed_but_a_cpu_jax_fails_before_any_benchmark(tmp_path):
    # nvidia-smi lists a GPU, but JAX runs on the CPU: the second check stops it
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "nvidia-smi"
    fake.write_text("#!/bin/sh\necho 'GPU 0: Fake (UUID: GPU-0)'\n")
    fake.chmod(0o755)
    proc = _run(tmp_path, f"{bin_dir}:{os.environ['PATH']}")
    assert proc.returncode == 2
    assert "gpu.sh: JAX's default backend is 'cpu', not 'gpu'" in proc.stderr
    assert "nothing was run" in proc.stderr


@pytest.mark.skipif(shutil.which("nvidia-smi") is not None, reason="a GPU machine")
def test_this_machine_has_no_gpu_and_the_script_says_so(tmp_path):
    proc = _run(tmp_path, os.environ["PATH"])
    assert proc.returncode == 2 and "gpu.sh:" in proc.stderr and "nothing was run" in proc.stderr
