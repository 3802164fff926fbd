"""Files: results (HDF5 + an XDMF sidecar for ParaView), checkpoints, scene files, figures. The only module touching files.

One HDF5 file per run, ``DIR/results.h5``::

    /            attrs: format, format_version, status, saves_planned, saves_completed, versions, scene name
    /scene       the complete scene as TOML text (defaults and overrides included)
    /material    attrs: the continuum and discrete constants, stable step, dt
    /grid        x (nx,), y (ny,), xy (nx ny, 2) node positions in m; mask (nx, ny); attrs shape, spacing, boundary
    /solution/*  every field of :class:`peridax.Solution`: time series (n, ...) appended one save per chunk
    /fields/*    derived fields (damage) over time, (n, nx, ny)
    /diagnostics/*  scalar series (crack length), (n,)
    /checkpoint  u, v, key (random state), history/ (bonds: the per-bond history of irreversible runs);
                 attrs chunk, step, time, load_work, collar_work

Time series are chunked (one save per HDF5 chunk), shuffled and gzip-compressed.

**No loss after SIGKILL: write to a temporary file and swap.** Each chunk is
committed by copying ``results.h5`` to ``results.h5.tmp``, appending the
chunk's saves and the new checkpoint there, fsync, and ``os.replace`` over
``results.h5`` (atomic on POSIX). Whenever the process dies, ``results.h5`` is
the file as of the last committed chunk: it opens and holds exactly the
completed chunks, with the checkpoint that continues from the last of them.
A failed write (disk full) leaves it untouched too. The XDMF sidecar is
replaced the same way after each commit.
"""

from __future__ import annotations

import errno
import os
import platform
import shutil
import sys
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from ._integrate import Solution
from ._schema import SceneError

FORMAT, FORMAT_VERSION = "peridax-results", 1
RESULTS, XDMF = "results.h5", "results.xdmf"
_COMPRESSION = dict(compression="gzip", compression_opts=4, shuffle=True)


class ResultsError(RuntimeError):
    """A results file or folder that cannot be used; the message names the file and what is wrong."""


# -- scenes -----------------------------------------------------------------------------------------


def embedded_scenes() -> list[str]:
    """Names of the scenes shipped in ``peridax/scenes/*.toml``."""
    return sorted(p.name[:-5] for p in resources.files("peridax").joinpath("scenes").iterdir() if p.name.endswith(".toml"))


def embedded_scene_text(name: str) -> str:
    return resources.files("peridax").joinpath("scenes", f"{name}.toml").read_text(encoding="utf-8")


def read_scene_file(path: str) -> str:
    """Text of a scene file; a missing or unreadable one is a :class:`SceneError` that lists the embedded names."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        known = ", ".join(embedded_scenes())
        raise SceneError(path, [("(file)", f"is neither an embedded scene ({known}) nor a readable TOML file: {e}")]) from None


# -- writing ----------------------------------------------------------------------------------------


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
    history: np.ndarray | None = None  # per-bond history (K, nx, ny) of irreversible runs


class ResultsWriter:
    """Appends a run to ``DIR/results.h5`` chunk by chunk, each commit atomic (see the module doc)."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.path = self.directory / RESULTS

    @classmethod
    def create(cls, directory: str | os.PathLike, *, scene_text: str, name: str, info: dict, grid: dict, saves: int, overwrite: bool = False) -> "ResultsWriter":
        """Start a new results file (no saves yet); refuse a folder that holds another run unless ``overwrite``."""
        w = cls(Path(directory))
        _prepare(w.directory, overwrite)
        tmp = w.path.with_name(RESULTS + ".tmp")
        try:
            with h5py.File(tmp, "w", libver="latest") as f:
                f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, status="running", scene_name=name, saves_planned=saves, saves_completed=0)
                f.attrs.update({f"version_{k}": v for k, v in versions().items()})
                f.create_dataset("scene", data=scene_text)
                f.create_group("material").attrs.update(info)
                g = f.create_group("grid")
                g.attrs.update(shape=grid["shape"], spacing=grid["spacing"], boundary=grid["boundary"])
                for key in ("x", "y", "xy", "mask"):
                    g.create_dataset(key, data=grid[key])
            w._swap(tmp)
        except OSError as e:
            raise ResultsError(_write_failure(w.path, e, 0)) from None
        return w

    @classmethod
    def reopen(cls, directory: str | os.PathLike) -> "ResultsWriter":
        """The writer of an interrupted run (after :func:`read_checkpoint` said it can continue)."""
        w = cls(Path(directory))
        w.path.with_name(RESULTS + ".tmp").unlink(missing_ok=True)  # a commit that a kill cut short
        return w

    def append(self, part: Solution, *, fields: dict[str, Any], diagnostics: dict[str, Any], checkpoint: Checkpoint, status: str = "running") -> None:
        """Commit one chunk: its saves of every Solution field, derived fields, diagnostics, and the checkpoint."""
        series = {f"solution/{k}": v for k, v in _solution_series(part).items()}
        series.update({f"fields/{k}": v for k, v in fields.items()})
        series.update({f"diagnostics/{k}": v for k, v in diagnostics.items()})
        n_new = int(np.shape(part.t)[0])
        tmp = self.path.with_name(RESULTS + ".tmp")

        def write(f: h5py.File) -> None:
            for name, value in series.items():
                _append(f, name, np.asarray(value))
            for name, value in _solution_scalars(part).items():
                if f"solution/{name}" in f:
                    del f[f"solution/{name}"]
                f.create_dataset(f"solution/{name}", data=np.asarray(value))
            _write_checkpoint(f, checkpoint)
            f.attrs["saves_completed"] = int(f.attrs["saves_completed"]) + n_new
            f.attrs["status"] = status

        done = completed_saves(self.path)
        try:
            shutil.copyfile(self.path, tmp)
            with h5py.File(tmp, "a") as f:
                write(f)
            self._swap(tmp)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise ResultsError(_write_failure(self.path, e, done)) from None
        write_xdmf(self.path)

    def set_status(self, status: str, **attrs: Any) -> None:
        """Mark the run ``complete`` / ``failed`` (with a summary) by one more atomic commit."""
        tmp = self.path.with_name(RESULTS + ".tmp")
        try:
            shutil.copyfile(self.path, tmp)
            with h5py.File(tmp, "a") as f:
                f.attrs["status"] = status
                f.attrs.update({f"summary_{k}": v for k, v in attrs.items()})
            self._swap(tmp)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise ResultsError(_write_failure(self.path, e, completed_saves(self.path))) from None

    def _swap(self, tmp: Path) -> None:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.path)
        dfd = os.open(self.directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def _prepare(directory: Path, overwrite: bool) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".peridax-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ResultsError(f"cannot write to the output folder {directory}: {e.strerror or e}") from None
    existing = directory / RESULTS
    if existing.exists():
        if not overwrite:
            raise ResultsError(
                f"{directory} already holds a run ({existing}); pass --overwrite to replace it, "
                f"`peridax resume {directory}` to continue it, or choose another --out"
            )
        for name in (RESULTS, RESULTS + ".tmp", XDMF):
            (directory / name).unlink(missing_ok=True)
        for png in directory.glob("*.png"):
            png.unlink()


def _write_failure(path: Path, e: OSError, done: int) -> str:
    what = "the disk is full" if getattr(e, "errno", None) == errno.ENOSPC else (e.strerror or str(e))
    return (
        f"could not write to {path}: {what}. The file keeps the {done} saves completed before; "
        f"free space or fix the folder, then `peridax resume {path.parent}`"
    )


def _append(f: h5py.File, name: str, value: np.ndarray) -> None:
    if name not in f:
        f.create_dataset(name, data=value, maxshape=(None,) + value.shape[1:], chunks=(1,) + value.shape[1:], **(_COMPRESSION if value.ndim > 1 else {}))
        return
    ds = f[name]
    n = ds.shape[0]
    ds.resize(n + value.shape[0], axis=0)
    ds[n:] = value


_NOT_TIME_SERIES = ("dt", "first_bad_step", "bad_check", "bad_value", "history")


def _solution_series(sol: Solution) -> dict[str, Any]:
    """The Solution's fields with a leading time axis (optional fields a run did not set are left out)."""
    return {f.name: getattr(sol, f.name) for f in fields(Solution) if f.name not in _NOT_TIME_SERIES and getattr(sol, f.name) is not None}


def _solution_scalars(sol: Solution) -> dict[str, Any]:
    return {name: getattr(sol, name) for name in _NOT_TIME_SERIES if getattr(sol, name) is not None}


def _write_checkpoint(f: h5py.File, c: Checkpoint) -> None:
    if "checkpoint" in f:
        del f["checkpoint"]
    g = f.create_group("checkpoint")
    g.create_dataset("u", data=np.asarray(c.u))
    g.create_dataset("v", data=np.asarray(c.v))
    g.create_dataset("key", data=np.asarray(c.key))
    h = g.create_group("history")
    if c.history is None:
        h.attrs["note"] = "reversible bonds: no history variables"
    else:
        h.create_dataset("bonds", data=np.asarray(c.history))
    g.attrs.update(chunk=c.chunk, step=c.step, time=c.time, load_work=c.load_work, collar_work=c.collar_work)


def versions() -> dict[str, str]:
    from . import __version__

    return {
        "peridax": __version__, "jax": jax.__version__, "numpy": np.__version__, "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version, "python": sys.version.split()[0], "platform": platform.platform(),
        "device": str(jax.devices()[0]),
    }


# -- reading ----------------------------------------------------------------------------------------


def _open(path: str | os.PathLike) -> h5py.File:
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS
    if not path.exists():
        raise ResultsError(f"{path}: no such results file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ResultsError(f"{path}: cannot be opened as HDF5; the file is truncated or corrupted ({_reason(e)})") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise ResultsError(f"{path}: not a peridax results file (no format={FORMAT!r} attribute)")
    return f


def _reason(e: Exception) -> str:
    text = str(e)
    return text.split("(")[-1].rstrip(")") if "(" in text else text


def _read(path, what: str, fn):
    """``fn(file)`` on an opened results file; h5py's low-level errors become one clear :class:`ResultsError`."""
    with _open(path) as f:
        try:
            return fn(f)
        except (KeyError, OSError, ValueError, TypeError) as e:
            raise ResultsError(f"{f.filename}: damaged results file: cannot read {what} ({_reason(e)})") from None


def completed_saves(path) -> int:
    return _read(path, "the save count", lambda f: int(f.attrs["saves_completed"]))


def load(path: str | os.PathLike) -> Solution:
    """The :class:`peridax.Solution` of the saves in a results file (or its folder), as ``simulate`` returns it."""

    def read(f):
        if int(f.attrs["saves_completed"]) == 0:
            raise ResultsError(f"{f.filename}: holds no completed save yet (the run stopped before its first chunk); `peridax resume` starts it")
        g = f["solution"]
        out = {}
        for field in fields(Solution):
            if field.name in g:  # optional fields (irreversible runs' history) may be absent
                out[field.name] = jnp.asarray(g[field.name][()])
        n = int(f.attrs["saves_completed"])
        if out["t"].shape[0] != n:
            raise ValueError(f"it holds {out['t'].shape[0]} saves but records {n} completed")
        return Solution(**out)

    return _read(path, "/solution", read)


@dataclass
class RunInfo:
    """What a results file says about its run."""

    path: Path
    scene_text: str
    status: str
    saves_planned: int
    saves_completed: int
    attrs: dict
    material: dict
    fields: dict[str, np.ndarray]
    diagnostics: dict[str, np.ndarray]
    grid: dict


def read_info(path: str | os.PathLike, *, with_fields: bool = True) -> RunInfo:
    """Scene text, status, constants, grid, and (optionally) the derived fields and diagnostics of a results file."""

    def read(f):
        return RunInfo(
            path=Path(f.filename),
            scene_text=f["scene"][()].decode() if isinstance(f["scene"][()], bytes) else str(f["scene"][()]),
            status=str(f.attrs["status"]),
            saves_planned=int(f.attrs["saves_planned"]),
            saves_completed=int(f.attrs["saves_completed"]),
            attrs=dict(f.attrs),
            material=dict(f["material"].attrs),
            fields={k: f["fields"][k][()] for k in f.get("fields", {})} if with_fields else {},
            diagnostics={k: f["diagnostics"][k][()] for k in f.get("diagnostics", {})},
            grid={k: f["grid"][k][()] for k in ("x", "y", "mask")} | dict(f["grid"].attrs),
        )

    return _read(path, "the run's metadata", read)


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """The checkpoint of the last completed chunk."""

    def read(f):
        g = f["checkpoint"]
        a = g.attrs
        history = g["history/bonds"][()] if "history/bonds" in g else None
        return Checkpoint(g["u"][()], g["v"][()], int(a["chunk"]), int(a["step"]), float(a["time"]), a["load_work"], a["collar_work"], g["key"][()], history)

    return _read(path, "/checkpoint", read)


# -- XDMF and figures -------------------------------------------------------------------------------


def write_xdmf(h5path: str | os.PathLike) -> Path:
    """Write ``results.xdmf`` beside ``results.h5``: a temporal collection ParaView opens directly."""
    h5path = Path(h5path)

    def describe(f):
        names = [f"solution/{k}" for k in ("u", "v")] + [f"fields/{k}" for k in f.get("fields", {})]
        return f["solution/t"][()], f["grid/xy"].shape, f["grid"].attrs["shape"], {n: (f[n].shape, f[n].dtype.itemsize) for n in names}

    times, xy_shape, (nx, ny), datasets = _read(h5path, "the datasets for XDMF", describe)
    src = h5path.name
    steps = []
    for i, t in enumerate(times):
        attrs = "".join(
            f'\n        <Attribute Name="{name.split("/")[-1]}" AttributeType="Scalar" Center="Node">'
            f'\n          <DataItem ItemType="HyperSlab" Dimensions="{nx} {ny}" Type="HyperSlab">'
            f'\n            <DataItem Dimensions="3 3" Format="XML">{i} 0 0 1 1 1 1 {nx} {ny}</DataItem>'
            f'\n            <DataItem Dimensions="{" ".join(map(str, shape))}" NumberType="Float" Precision="{size}" Format="HDF">{src}:/{name}</DataItem>'
            f"\n          </DataItem>\n        </Attribute>"
            for name, (shape, size) in datasets.items()
        )
        steps.append(
            f'\n      <Grid Name="save{i}" GridType="Uniform">\n        <Time Value="{float(t)!r}"/>'
            f'\n        <Topology TopologyType="2DSMesh" Dimensions="{nx} {ny}"/>'
            f'\n        <Geometry GeometryType="XY">\n          <DataItem Dimensions="{xy_shape[0]} {xy_shape[1]}" NumberType="Float" Precision="8" Format="HDF">{src}:/grid/xy</DataItem>'
            f"\n        </Geometry>{attrs}\n      </Grid>"
        )
    text = (
        '<?xml version="1.0" ?>\n<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">\n  <Domain>'
        f'\n    <Grid Name="peridax" GridType="Collection" CollectionType="Temporal">{"".join(steps)}\n    </Grid>\n  </Domain>\n</Xdmf>\n'
    )
    out = h5path.with_name(XDMF)
    write_text(out, text)
    return out


def write_text(path: str | os.PathLike, text: str, *, overwrite: bool = True) -> None:
    """Write ``text`` to ``path`` atomically (temporary file and swap); refuse an existing file unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise ResultsError(f"{path}: exists; pass --overwrite to replace it")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure to ``path`` (PNG), atomically."""
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    return path
