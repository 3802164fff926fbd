"""The file-system side of a results folder: a writable folder, peridax's own files only, room on the disk, an atomic swap."""

from __future__ import annotations

import errno
import os
import resource
from pathlib import Path

from ._errors import ResultsError

RESULTS, XDMF, XDMF_DATA = "results.h5", "results.xdmf", "results.xdmf.h5"  # the last: the XDMF's views (peridax.io._xdmf)
FIGURES = ("fields.png", "crack.png", "energy.png", "residual.png")
WRITTEN = (
    RESULTS,
    RESULTS + ".tmp",
    XDMF,
    XDMF + ".tmp",
    XDMF_DATA,
    XDMF_DATA + ".tmp",
    *FIGURES,
    *(f[:-4] + ".tmp.png" for f in FIGURES),
)


def make_folder(directory: Path) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / f".peridax-write-test-{os.getpid()}"  # per process: two starting runs do not race
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ResultsError(f"cannot write to the output folder {directory}: {e.strerror or e}") from None


def prepare(directory: Path, overwrite: bool) -> None:
    """Refuse a folder holding files a run writes unless ``overwrite``; then delete only those files."""
    existing = [n for n in WRITTEN if (directory / n).exists()]
    if existing and not overwrite:
        if RESULTS in existing:
            raise ResultsError(
                f"{directory} already holds a run ({directory / RESULTS}); pass --overwrite to replace it, "
                f"`peridax resume {directory}` to continue it, or choose another --out"
            )
        raise ResultsError(
            f"{directory} holds files a run would replace ({', '.join(existing)}); pass --overwrite or choose another --out"
        )
    for name in existing:
        (directory / name).unlink()


def check_room(path: Path, size: int) -> None:
    """Raise ENOSPC / EFBIG before HDF5 starts writing a file of about ``size`` bytes that cannot fit."""
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and size > limit:
        raise OSError(errno.EFBIG, f"the file needs about {size} bytes, over the file-size limit of {limit} bytes (ulimit -f)")
    st = os.statvfs(path.parent)
    if size > st.f_bavail * st.f_frsize:
        raise OSError(errno.ENOSPC, f"the file needs about {size} bytes, {st.f_bavail * st.f_frsize} are free")


def reserve_and_swap(tmp: Path, path: Path) -> None:
    fd = os.open(tmp, os.O_RDWR)
    try:
        os.posix_fallocate(fd, 0, os.fstat(fd).st_size)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def write_failure(path: Path, e: OSError, done: int) -> str:
    reasons: dict[int | None, str] = {errno.ENOSPC: "the disk is full", errno.EFBIG: "the file-size limit is reached"}
    what = reasons.get(getattr(e, "errno", None), e.strerror or str(e))
    detail = (
        f" ({e.strerror})"
        if getattr(e, "errno", None) in (errno.ENOSPC, errno.EFBIG) and e.strerror and "needs" in e.strerror
        else ""
    )
    return (
        f"could not write to {path}: {what}{detail}. The file keeps the {done} saves completed before; "
        f"free space or fix the folder, then `peridax resume {path.parent}`"
    )
