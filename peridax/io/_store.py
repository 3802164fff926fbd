"""The results writer: one HDF5 file per run, a commit per chunk that costs O(the chunk), safe against SIGKILL.

Layout (``format_version`` 2)::

    /            attrs: format, format_version, status, scene_name, scene_sha256, saves_planned, version_*,
                 summary_* (when the run ends)
    /scene       the scene as TOML text;  /material/<constant>, /grid/<x, y, xy, mask>
    /solution/*  /fields/*  /diagnostics/*   time series, full size (saves_planned, ...) from the first commit
    /crack/*     the crack set per save (t, tips, tip_count, length, speed, ...; peridax.fracture.crack_history),
                 written with the chunk like the other series; ``speed`` of the last saves is final at the end
    /slots/0, /slots/1   saves_completed, checkpoint/<field>, solution/<scalar field>
    /commits     chunks committed: the valid slot is slots/<(commits - 1) % 2>

``saves_planned`` and ``saves_completed`` both count the initial state. Every dataset has ``units``
and ``description`` attributes (:mod:`peridax._units`).

**Commit.** The first chunk builds the full-size, contiguous, pre-allocated datasets by copy and swap
(a temporary file, fsync, ``os.replace``): from then on the HDF5 structure never changes. A later
chunk writes its rows after the committed ones and its checkpoint into the inactive slot with plain
``pwrite`` calls, fsyncs, then writes ``commits + 1`` (one aligned 8-byte ``pwrite``) and fsyncs
again. Readers trust ``commits`` only: a kill at any moment leaves the last committed chunk, its
checkpoint and everything before it intact; rows after it are ignored. Ending the run (status and
summary) is one more copy and swap. Space is reserved when a file is built (``posix_fallocate``), so a
full disk or a file-size limit is met there, with a clear error, not inside HDF5.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._units import units
from ..fracture import CRACK_DESCRIPTIONS, CRACK_UNITS
from ..integrate import Solution
from ._errors import ResultsError
from ._files import RESULTS, XDMF, check_room, make_folder, prepare, reserve_and_swap, write_failure
from ._lock import FolderLock, acquire

FORMAT, FORMAT_VERSION = "peridax-results", 2
_NOT_TIME_SERIES = ("dt", "first_bad_step", "bad_check", "bad_value", "history")
_NOT_STORED = ("observed", "kept")  # reduced saves and the save request: a chunked run keeps the full state
_MARGIN = 64 * 1024  # HDF5 metadata beyond the raw data, plus room for the status commit


@dataclass
class Checkpoint:
    """State at the end of the last completed chunk: what ``resume`` continues from."""

    u: np.ndarray
    v: np.ndarray
    chunk: int  # chunks completed
    step: int
    time: float
    load_work: float
    collar_work: float
    key: np.ndarray
    history: np.ndarray | None = None  # (K, nx, ny) per-bond history of irreversible runs

    @classmethod
    def after_chunk(cls, part: Solution, chunk: int, steps_per_save: int, key) -> Checkpoint:
        """The checkpoint committed with ``chunk`` completed chunks of one save each: ``part``'s last save and the run's counters."""
        # a chunked run saves the full state and its work terms
        assert part.u is not None and part.v is not None and part.load_work is not None and part.collar_work is not None
        return cls(
            u=np.asarray(part.u[-1]),
            v=np.asarray(part.v[-1]),
            chunk=chunk,
            step=chunk * steps_per_save,
            time=float(part.t[-1]),
            load_work=float(part.load_work[-1]),
            collar_work=float(part.collar_work[-1]),
            key=np.asarray(key),
            history=None if part.history is None else np.asarray(part.history),
        )


def checkpoint_arrays(c: Checkpoint) -> dict[str, np.ndarray]:
    """The checkpoint as named arrays (the one place that maps it to storage; optional fields left out when None)."""
    return {f.name: np.asarray(getattr(c, f.name)) for f in fields(Checkpoint) if getattr(c, f.name) is not None}


def checkpoint_from(g) -> Checkpoint:
    """The inverse of :func:`checkpoint_arrays`, from a slot's ``checkpoint`` group."""
    values = {k: read_value(g[k]) for k in g}
    return Checkpoint(**{k: (v.item() if np.ndim(v) == 0 else v) for k, v in values.items()})


def solution_series(sol: Solution) -> dict[str, Any]:
    """The Solution's fields with a leading time axis (optional fields a run did not set are left out)."""
    skip = _NOT_TIME_SERIES + _NOT_STORED
    return {f.name: getattr(sol, f.name) for f in fields(Solution) if f.name not in skip and getattr(sol, f.name) is not None}


def solution_scalars(sol: Solution) -> dict[str, Any]:
    return {name: getattr(sol, name) for name in _NOT_TIME_SERIES if getattr(sol, name) is not None}


def committed(f: h5py.File) -> tuple[int, h5py.Group | None]:
    """``(saves_completed, valid slot)`` of an open results file; ``(0, None)`` before the first commit."""
    commits = int(read_value(f["commits"]))
    if commits == 0:
        return 0, None
    slot = f[f"slots/{(commits - 1) % 2}"]
    return int(read_value(slot["saves_completed"])), slot


def describe_dataset(ds: h5py.Dataset) -> None:
    """Attach ``units`` and ``description`` (from :mod:`peridax._units`) to a dataset."""
    leaf = ds.name.rsplit("/", 1)[-1]
    if ds.name.startswith("/crack/"):
        ds.attrs.update(units=CRACK_UNITS[leaf], description=CRACK_DESCRIPTIONS[leaf])
        return
    unit, text = units("potential_energy" if ds.name.endswith("solution/potential") else leaf)
    ds.attrs.update(units=unit, description=text)


class ResultsWriter:
    """Appends a run to ``DIR/results.h5`` chunk by chunk (see the module doc); holds the folder's lock."""

    def __init__(self, directory: Path, lock: FolderLock):
        self.directory, self.lock = Path(directory), lock
        self.path = self.directory / RESULTS
        self.commits = self.saves = self.planned = 0
        self._layout: dict[str, tuple[int, np.dtype, tuple]] = {}
        self._fd = -1

    @classmethod
    def create(
        cls,
        directory: str | os.PathLike,
        *,
        scene_text: str,
        name: str,
        info: dict,
        grid: dict,
        saves: int,
        overwrite: bool = False,
    ) -> ResultsWriter:
        """Start a new results file for ``saves`` saves after the initial state; refuse a folder holding another run unless ``overwrite``."""
        directory = Path(directory)
        make_folder(directory)
        w = cls(directory, acquire(directory))
        try:
            prepare(directory, overwrite)
            size = sum(np.asarray(grid[k]).nbytes for k in ("x", "y", "xy", "mask")) + len(scene_text.encode()) + _MARGIN
            w._rewrite(lambda f: _skeleton(f, scene_text, name, info, grid, saves + 1), size, fresh=True)
        except BaseException:
            w.close(xdmf=False)
            raise
        return w

    @classmethod
    def reopen(cls, directory: str | os.PathLike) -> ResultsWriter:
        """The writer of an interrupted run: locks the folder and drops a temporary file a kill left."""
        directory = Path(directory)
        if not (directory / RESULTS).is_file():
            raise ResultsError(f"{directory / RESULTS}: no such results file")
        w = cls(directory, acquire(directory))
        try:
            (directory / (RESULTS + ".tmp")).unlink(missing_ok=True)
            w._attach()
        except BaseException:
            w.close(xdmf=False)
            raise
        return w

    def append(
        self,
        part: Solution,
        *,
        fields: dict[str, Any],
        diagnostics: dict[str, Any],
        checkpoint: Checkpoint,
        crack: dict[str, Any] | None = None,
    ) -> None:
        """Commit one chunk: its saves of every Solution field, derived fields, diagnostics, crack rows, and the checkpoint."""
        series = {f"solution/{k}": np.asarray(v) for k, v in solution_series(part).items()}
        series.update({f"fields/{k}": np.asarray(v) for k, v in fields.items()})
        series.update({f"diagnostics/{k}": np.asarray(v) for k, v in diagnostics.items()})
        series.update({f"crack/{k}": np.asarray(v) for k, v in (crack or {}).items()})
        n_new = int(np.shape(part.t)[0])
        if self.saves + n_new > self.planned:
            raise ValueError(f"part: {n_new} saves after {self.saves} exceed the {self.planned} planned")
        slot = {"saves_completed": np.asarray(self.saves + n_new, np.int64)}
        slot.update({f"checkpoint/{k}": v for k, v in checkpoint_arrays(checkpoint).items()})
        slot.update({f"solution/{k}": np.asarray(v) for k, v in solution_scalars(part).items()})
        if self.commits == 0:
            size = (
                os.path.getsize(self.path)
                + _MARGIN
                + sum(self.planned * v[0].nbytes for v in series.values())
                + 2 * sum(v.nbytes for v in slot.values())
            )
            self._rewrite(lambda f: _first_commit(f, series, slot, self.planned), size)
            self._xdmf()
        else:
            self._commit_in_place(series, slot)

    def add_missing(self, series: dict[str, np.ndarray]) -> list[str]:
        """Add the datasets of ``series`` the file lacks (written by an older peridax), rows of the committed saves.

        One copy-and-swap commit; returns the names added (none: nothing is written).
        """
        missing = {k: np.asarray(v) for k, v in series.items() if k not in self._layout}
        for name, data in missing.items():
            if data.shape[:1] != (self.saves,):
                raise ValueError(f"series[{name!r}]: {data.shape[:1]} rows, the file commits {self.saves} saves")
        if missing:
            size = os.path.getsize(self.path) + _MARGIN + sum(self.planned * v[0].nbytes for v in missing.values())
            self._rewrite(lambda f: _create_series(f, missing, self.planned), size)
        return sorted(missing)

    def set_status(self, status: str, *, rows: dict[str, np.ndarray] | None = None, **summary: Any) -> None:
        """Mark the run ``complete`` / ``failed`` (with a summary) by one copy-and-swap commit; rewrite the XDMF sidecar.

        ``rows`` (dataset name -> values of the committed saves, e.g. ``crack/speed``) are final
        values written in the same commit.
        """
        size = os.path.getsize(self.path) + _MARGIN // 4

        def write(f):
            for name, value in (rows or {}).items():
                f[name][: len(value)] = value
            f.attrs.update({"status": status, **{f"summary_{k}": v for k, v in summary.items()}})

        self._rewrite(write, size)
        self._xdmf()

    def close(self, *, xdmf: bool = True) -> None:
        """Release the file and the folder's lock (the XDMF sidecar is brought up to the committed saves first)."""
        try:
            if xdmf and self.commits:
                self._xdmf()
        finally:
            if self._fd >= 0:
                os.close(self._fd)
                self._fd = -1
            self.lock.release()

    # -- internals --------------------------------------------------------------------------------

    def _commit_in_place(self, series: dict[str, np.ndarray], slot: dict[str, np.ndarray]) -> None:
        inactive = self.commits % 2
        try:
            for name, value in series.items():
                self._pwrite(name, value, row=self.saves)
            for name, value in slot.items():
                self._pwrite(f"slots/{inactive}/{name}", value)
            os.fsync(self._fd)
            self._pwrite("commits", np.asarray(self.commits + 1, np.int64))
            os.fsync(self._fd)
        except OSError as e:
            raise ResultsError(write_failure(self.path, e, self.saves)) from None
        self.commits, self.saves = self.commits + 1, int(slot["saves_completed"])

    def _pwrite(self, name: str, value: np.ndarray, row: int | None = None) -> None:
        if name not in self._layout:
            raise ValueError(f"{name}: not in the results file's layout (every chunk must carry the fields of the first)")
        offset, dtype, shape = self._layout[name]
        inner = shape[1:] if row is not None else shape
        if value.dtype != dtype or value.shape[row is not None :] != inner:
            raise ValueError(
                f"{name}: a chunk of dtype {value.dtype} and shape {value.shape} does not fit the stored {dtype} {shape}"
            )
        data = np.ascontiguousarray(value).tobytes()
        at = offset + (row or 0) * int(np.prod(inner, dtype=np.int64)) * dtype.itemsize
        while data:
            n = os.pwrite(self._fd, data, at)
            data, at = data[n:], at + n

    def _rewrite(self, write: Callable[[h5py.File], None], size: int, *, fresh: bool = False) -> None:
        """Copy and swap: ``write`` into a copy of the file (or a fresh one), reserve its space, fsync, replace."""
        tmp = self.path.with_name(RESULTS + ".tmp")
        try:
            check_room(self.path, size)
            if not fresh:
                shutil.copyfile(self.path, tmp)
            with h5py.File(tmp, "w" if fresh else "r+", libver="latest") as f:
                write(f)
            reserve_and_swap(tmp, self.path)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise ResultsError(write_failure(self.path, e, self.saves)) from None
        except BaseException:  # Ctrl-C: results.h5 is untouched, and no temporary file is left
            tmp.unlink(missing_ok=True)
            raise
        self._attach()

    def _attach(self) -> None:
        """Read the committed state and the byte offsets of every dataset; open the file for ``pwrite``."""
        from . import _read

        def layout(f):
            if int(f.attrs.get("format_version", 0)) != FORMAT_VERSION:
                raise ResultsError(
                    f"{f.filename}: format version {f.attrs.get('format_version')} (this peridax writes {FORMAT_VERSION}); rerun it"
                )
            out = {}
            f.visititems(
                lambda name, obj: (
                    out.__setitem__(name, (obj.id.get_offset(), obj.dtype, _shape(obj))) if _in_place(name, obj) else None
                )
            )
            return int(read_value(f["commits"])), committed(f)[0], int(f.attrs["saves_planned"]), out

        self.commits, self.saves, self.planned, self._layout = _read(self.path, "the commit state", layout)
        if self._fd >= 0:
            os.close(self._fd)
        self._fd = os.open(self.path, os.O_RDWR)

    def _xdmf(self) -> None:
        from . import write_xdmf

        try:
            write_xdmf(self.path)
        except OSError as e:
            raise ResultsError(write_failure(self.path.with_name(XDMF), e, self.saves)) from None


def _in_place(name: str, obj) -> bool:
    return isinstance(obj, h5py.Dataset) and (
        name == "commits" or name.split("/")[0] in ("solution", "fields", "diagnostics", "crack", "slots")
    )


def _dataset(f: h5py.File, name: str, shape: tuple, dtype) -> h5py.Dataset:
    """A contiguous dataset whose storage is allocated now (so its byte offset is fixed) and never filled.

    HDF5 allocates a scalar dataset late whatever is asked, so a scalar is stored as shape (1,) with
    the attribute ``scalar = 1`` (:func:`read_value` reads it back as a scalar).
    """
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
    ds = f.create_dataset(name, shape=shape or (1,), dtype=dtype, dcpl=dcpl)
    if not shape:
        ds.attrs["scalar"] = 1
    describe_dataset(ds)
    return ds


def read_value(ds: h5py.Dataset) -> Any:
    """A dataset's content (a scalar for one written by :func:`_dataset` from a scalar)."""
    return ds[0] if ds.attrs.get("scalar") else ds[()]


def _shape(ds: h5py.Dataset) -> tuple:
    return () if ds.attrs.get("scalar") else ds.shape


def _skeleton(f: h5py.File, scene_text: str, name: str, info: dict, grid: dict, planned: int) -> None:
    from . import versions

    f.attrs.update(
        format=FORMAT,
        format_version=FORMAT_VERSION,
        status="running",
        scene_name=name,
        saves_planned=planned,
        scene_sha256=scene_hash(scene_text),
    )
    f.attrs.update({f"version_{k}": v for k, v in versions().items()})
    describe_dataset(f.create_dataset("scene", data=scene_text))
    for key, value in info.items():
        describe_dataset(f.create_dataset(f"material/{key}", data=value))
    g = f.create_group("grid")
    g.attrs.update(shape=grid["shape"], spacing=grid["spacing"], boundary=grid["boundary"])
    for key in ("x", "y", "xy", "mask"):
        describe_dataset(g.create_dataset(key, data=grid[key]))
    _dataset(f, "commits", (), np.int64)[...] = 0


def _create_series(f: h5py.File, series: dict, planned: int) -> None:
    """Datasets of ``planned`` rows for ``series`` (name -> first rows), the first rows written."""
    for name, data in series.items():
        _dataset(f, name, (planned,) + data.shape[1:], data.dtype)[: data.shape[0]] = data


def _first_commit(f: h5py.File, series: dict, slot: dict, planned: int) -> None:
    _create_series(f, series, planned)
    for s in (0, 1):
        for name, data in slot.items():
            ds = _dataset(f, f"slots/{s}/{name}", data.shape, data.dtype)
            if s == 0:
                ds[...] = data
    f["commits"][...] = 1


def scene_hash(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
