"""Files: results (HDF5 + an XDMF sidecar for ParaView), checkpoints, scene files, figures. The only module touching files.

One HDF5 file per run, ``DIR/results.h5``, written by :class:`ResultsWriter` (``peridax._store``: its
module doc gives the layout and the commit scheme, O(chunk) per commit and safe against SIGKILL).
Readers trust only the committed saves: ``saves_completed`` of the valid slot, the initial state
included, as ``saves_planned`` counts it. A file that links or maps storage outside itself (external
links, soft links, external or virtual datasets) is refused: a results file is self-contained.
"""

from __future__ import annotations

import difflib
import os
import platform
import sys
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from ..integrate._simulate import Solution
from ..scene._errors import SceneError
from ._errors import ResultsError
from ._files import FIGURES, RESULTS, XDMF
from ._store import (
    FORMAT,
    FORMAT_VERSION,
    Checkpoint,
    ResultsWriter,
    checkpoint_from,
    committed,
    read_value,
    scene_hash,
)

__all__ = ["FIGURES", "FORMAT", "FORMAT_VERSION", "RESULTS", "XDMF", "Checkpoint", "ResultsError", "ResultsWriter", "scene_hash"]


# -- scenes -----------------------------------------------------------------------------------------


def embedded_scenes() -> list[str]:
    """Names of the scenes shipped in ``peridax/scenes/*.toml``."""
    return sorted(p.name[:-5] for p in resources.files("peridax").joinpath("scenes").iterdir() if p.name.endswith(".toml"))


def embedded_scene_text(name: str) -> str:
    return resources.files("peridax").joinpath("scenes", f"{name}.toml").read_text(encoding="utf-8")


def read_scene_file(path: str) -> str:
    """Text of a scene file; a missing or unreadable one is a :class:`SceneError` that lists the embedded names.

    A missing file named like an embedded scene (``difflib.get_close_matches``) gets a did-you-mean.
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        names = embedded_scenes()
        close = difflib.get_close_matches(str(path), names, n=1) if isinstance(e, FileNotFoundError) else []
        hint = f"; did you mean {close[0]!r}?" if close else ""
        why = f"is neither an embedded scene ({', '.join(names)}) nor a readable TOML file: {e}{hint}"
        raise SceneError(path, [("(file)", why)]) from None


def versions() -> dict[str, str]:
    from .. import __version__

    return {
        "peridax": __version__,
        "jax": jax.__version__,
        "numpy": np.__version__,
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "device": str(jax.devices()[0]),
    }


# -- reading ----------------------------------------------------------------------------------------


def _open(path: str | os.PathLike) -> h5py.File:
    """Open a results file for reading; every failure, damaged metadata included, is a :class:`ResultsError` naming it."""
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS
    if not path.exists():
        raise ResultsError(f"{path}: no such results file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ResultsError(f"{path}: cannot be opened as HDF5; the file is truncated or corrupted ({_reason(e)})") from None
    try:
        problem = _problem(f)
    except (KeyError, OSError, ValueError, TypeError, RuntimeError) as e:
        problem = f"damaged results file: its metadata cannot be read ({_reason(e)})"
    if problem:
        f.close()
        raise ResultsError(f"{path}: {problem}")
    return f


def _problem(f: h5py.File) -> str:
    """What makes an opened file unusable as a peridax results file ('' when nothing)."""
    if f.attrs.get("format") != FORMAT:
        return f"not a peridax results file (no format={FORMAT!r} attribute)"
    if int(f.attrs["format_version"]) != FORMAT_VERSION:
        return f"results format version {int(f.attrs['format_version'])}, this peridax reads version {FORMAT_VERSION}"
    return _outside_links(f)


def _outside_links(g: h5py.Group) -> str:
    """The first link or dataset of ``g`` that reaches outside the file (external/soft link, external/virtual storage)."""
    for name in g:
        link = g.get(name, getlink=True)
        where = f"{g.name.rstrip('/')}/{name}"
        if not isinstance(link, h5py.HardLink):
            return f"{where} is a {type(link).__name__}: results files hold only their own objects"
        obj = g[name]
        if isinstance(obj, h5py.Group):
            found = _outside_links(obj)
            if found:
                return found
        elif obj.external or obj.is_virtual:
            return f"{where} stores its data outside the file ({'external' if obj.external else 'virtual'} dataset): refused"
    return ""


def _reason(e: Exception) -> str:
    text = str(e)
    return text.split("(")[-1].rstrip(")") if "(" in text else text


def _read(path, what: str, fn):
    """``fn(file)`` on an opened results file; h5py's low-level errors become one clear :class:`ResultsError`."""
    with _open(path) as f:
        try:
            return fn(f)
        except (KeyError, OSError, ValueError, TypeError, RuntimeError) as e:
            raise ResultsError(f"{f.filename}: damaged results file: cannot read {what} ({_reason(e)})") from None


def completed_saves(path) -> int:
    """Saves committed in a results file, the initial state included."""
    return _read(path, "the save count", lambda f: committed(f)[0])


# what a chunked run writes of every Solution (time series, then per-run scalars); the rest is optional
_SERIES = ("t", "u", "v", "kinetic", "potential", "work", "load_work", "collar_work")
_ALWAYS_WRITTEN = (*_SERIES, "dt", "first_bad_step")


def load(path: str | os.PathLike) -> Solution:
    """The :class:`peridax.Solution` of the committed saves of a results file (or its folder), as ``simulate`` returns it."""

    def read(f):
        n, slot = committed(f)
        if n == 0:
            raise ResultsError(
                f"{f.filename}: holds no completed save yet (the run stopped before its first chunk); `peridax resume` starts it"
            )
        out = {}
        for name in _ALWAYS_WRITTEN:  # a missing one is a damaged file (KeyError: reported by _read)
            f["solution"][name] if name in _SERIES else slot["solution"][name]
        for field in fields(Solution):  # optional fields (irreversible runs' history) may be absent
            if field.name in f["solution"]:
                out[field.name] = jnp.asarray(f["solution"][field.name][:n])
            elif field.name in slot["solution"]:
                out[field.name] = jnp.asarray(read_value(slot["solution"][field.name]))
        return Solution(**out)

    return _read(path, "/solution", read)


@dataclass
class RunInfo:
    """What a results file says about its run (``saves_planned`` and ``saves_completed`` count the initial state)."""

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
    crack: dict[str, np.ndarray]  # the crack set per save (empty for a file without a crack group)


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def read_info(path: str | os.PathLike, *, with_fields: bool = True) -> RunInfo:
    """Scene text, status, constants, grid, and (optionally) the derived fields and diagnostics of a results file."""

    def read(f):
        n = committed(f)[0]
        material = {k: ds[()] for k, ds in f["material"].items()}
        return RunInfo(
            path=Path(f.filename),
            scene_text=_text(f["scene"][()]),
            status=str(f.attrs["status"]),
            saves_planned=int(f.attrs["saves_planned"]),
            saves_completed=n,
            attrs=dict(f.attrs),
            material={k: _text(v) if isinstance(v, (bytes, str)) else v for k, v in material.items()},
            fields={k: f["fields"][k][:n] for k in f.get("fields", {})} if with_fields else {},
            diagnostics={k: f["diagnostics"][k][:n] for k in f.get("diagnostics", {})},
            grid={k: f["grid"][k][()] for k in ("x", "y", "mask")} | dict(f["grid"].attrs),
            crack={k: f["crack"][k][:n] for k in f.get("crack", {})},
        )

    return _read(path, "the run's metadata", read)


def read_crack(path: str | os.PathLike) -> dict:
    """The ``crack`` group of a results file over its committed saves: ``{name: array}`` plus ``units`` ``{name: unit}``.

    Empty (no ``units`` either) for a file written without it.
    """

    def read(f):
        n, g = committed(f)[0], f.get("crack")
        if g is None:
            return {}
        return {k: g[k][:n] for k in g} | {"units": {k: _text(g[k].attrs["units"]) for k in g}}

    return _read(path, "/crack", read)


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """The checkpoint of the last committed chunk."""

    def read(f):
        slot = committed(f)[1]
        if slot is None:
            raise ResultsError(f"{f.filename}: holds no checkpoint yet (the run stopped before its first chunk)")
        return checkpoint_from(slot["checkpoint"])

    return _read(path, "/checkpoint", read)


# -- XDMF and figures -------------------------------------------------------------------------------


def write_xdmf(h5path: str | os.PathLike) -> Path:
    """Write ``results.xdmf`` beside ``results.h5``: a temporal collection ParaView opens directly."""
    h5path = Path(h5path)

    def describe(f):
        names = [f"solution/{k}" for k in ("u", "v")] + [f"fields/{k}" for k in f.get("fields", {})]
        return (
            f["solution/t"][: committed(f)[0]],
            f["grid/xy"].shape,
            f["grid"].attrs["shape"],
            {n: (f[n].shape, f[n].dtype.itemsize) for n in names},
        )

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
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk leaves no temporary file behind
        raise


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure to ``path`` (PNG), atomically."""
    tmp = path.with_name(path.stem + ".tmp.png")
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return path
