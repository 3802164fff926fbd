"""The XDMF sidecar of a results folder: ``results.xdmf`` and its data file ``results.xdmf.h5``, a view of ``results.h5``.

ParaView opens ``results.xdmf`` directly and ``meshio.xdmf.TimeSeriesReader`` reads it. Its domain
holds two temporal collections, one grid per committed save:

* ``crack tips`` (first; only for a file with a ``crack`` group): per save with at least one tip, a
  ``Polyvertex`` grid of the crack set's ``tip_count`` tips (m, ``/crack/tips[i, :tip_count]``)
  carrying the save's crack-set scalars ``length``, ``speed``, ``off_crack_length`` (m, m/s),
  ``process_zone_area`` (m^2), ``process_zone_size`` (m) and ``tip_count`` as ``Center="Grid"``
  attributes. Tips and scalars are inline XML numbers (``repr`` of the stored values: they read back
  exactly). A save without a tip has no grid in this collection.
* ``peridax`` (last: the collection meshio reads): the plate as ``(nx - 1)(ny - 1)``
  quadrilaterals over the ``nx ny`` nodes in C order (node ``(i, j)`` is point ``i ny + j``), with
  the node attributes ``u``, ``v`` (m, m/s) and the derived fields (``damage``, ...) of the save.

``results.xdmf.h5`` holds no field data of its own: ``/points`` and every ``/<field>/<save>``
(shape ``(nx ny,)``) are HDF5 virtual datasets mapping ``results.h5``'s ``/grid/xy`` and the row
``/solution/<field>[save]`` or ``/fields/<field>[save]``, the source named relative to the sidecar
(the folder can move); ``/quads`` is the connectivity (int64, 32 bytes a cell). The views cost about
1 kB each (24.5 kB for the 20 x 20 test run's 5 saves of u, v, damage, 11.6 kB of it the quads). A row of ``results.h5`` (shape ``(nx, ny)``) is not read whole by meshio, which reads each
HDF5 item of an XDMF file in full: hence one dataset per save.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from ._files import RESULTS, XDMF, XDMF_DATA

CRACK_SCALARS = ("length", "speed", "off_crack_length", "process_zone_area", "process_zone_size", "tip_count")


def describe(f: h5py.File, saves: int) -> dict:
    """What the sidecar needs of an opened results file with ``saves`` committed saves."""
    series = [f"solution/{k}" for k in ("u", "v")] + [f"fields/{k}" for k in f.get("fields", {})]
    crack = f.get("crack")
    return {
        "t": f["solution/t"][:saves],
        "shape": tuple(int(n) for n in f["grid"].attrs["shape"]),
        "xy": (f["grid/xy"].shape, f["grid/xy"].dtype),
        "series": {name: (f[name].shape, f[name].dtype) for name in series},
        "crack": {} if crack is None else {k: crack[k][:saves] for k in ("tips", *CRACK_SCALARS)},
    }


def quadrilaterals(nx: int, ny: int) -> np.ndarray:
    """The ``((nx - 1)(ny - 1), 4)`` cells of the node grid, nodes numbered ``i ny + j``, counter-clockwise in (x, y)."""
    corner = (np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]).ravel()
    return np.stack([corner, corner + ny, corner + ny + 1, corner + 1], axis=1).astype(np.int64)


def write(h5path: Path, info: dict) -> Path:
    """Write ``results.xdmf.h5`` then ``results.xdmf`` beside ``h5path`` (each by temporary file and swap)."""
    from . import write_text

    nx, ny = info["shape"]
    data = h5path.with_name(XDMF_DATA)
    tmp = data.with_name(data.name + ".tmp")
    try:
        with h5py.File(tmp, "w") as g:
            _views(g, info)
        os.replace(tmp, data)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    text = (
        '<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n  <Domain>'
        f"{_tips_collection(info['t'], info['crack'])}{_plate_collection(info, nx, ny)}\n  </Domain>\n</Xdmf>\n"
    )
    out = h5path.with_name(XDMF)
    write_text(out, text)
    return out


def _views(g: h5py.File, info: dict) -> None:
    """The sidecar's datasets: virtual views of ``results.h5`` plus the connectivity."""
    nx, ny = info["shape"]
    g.create_dataset("quads", data=quadrilaterals(nx, ny))
    shape, dtype = info["xy"]
    points = h5py.VirtualLayout(shape=shape, dtype=dtype)
    points[:] = h5py.VirtualSource(RESULTS, "grid/xy", shape=shape, dtype=dtype)
    g.create_virtual_dataset("points", points)
    for name, (shape, dtype) in info["series"].items():
        source = h5py.VirtualSource(RESULTS, name, shape=shape, dtype=dtype)
        for i in range(len(info["t"])):
            row = h5py.VirtualLayout(shape=(nx * ny,), dtype=dtype)
            row[:] = source[i]
            g.create_virtual_dataset(f"{name.split('/')[-1]}/{i}", row)


def _number_type(dtype: np.dtype) -> str:
    return f'NumberType="{"Int" if dtype.kind in "iu" else "Float"}" Precision="{dtype.itemsize}"'


def _inline(values: np.ndarray) -> str:
    return " ".join(repr(v) for v in np.asarray(values).ravel().tolist())


def _tips_collection(times: np.ndarray, crack: dict) -> str:
    if not crack:
        return ""
    grids = []
    for i, t in enumerate(times):
        count = int(crack["tip_count"][i])
        if count == 0:
            continue
        tips = crack["tips"][i, :count]
        scalars = "".join(
            f'\n        <Attribute Name="{name}" AttributeType="Scalar" Center="Grid">'
            f'\n          <DataItem Dimensions="1" {_number_type(crack[name].dtype)} Format="XML">{_inline(crack[name][i])}</DataItem>'
            "\n        </Attribute>"
            for name in CRACK_SCALARS
        )
        grids.append(
            f'\n      <Grid Name="tips{i}" GridType="Uniform">\n        <Time Value="{float(t)!r}"/>'
            f'\n        <Topology TopologyType="Polyvertex" NumberOfElements="{count}" NodesPerElement="1">'
            f'\n          <DataItem Dimensions="{count}" NumberType="Int" Precision="8" Format="XML">{_inline(np.arange(count))}</DataItem>'
            f'\n        </Topology>\n        <Geometry GeometryType="XY">'
            f'\n          <DataItem Dimensions="{count} 2" {_number_type(tips.dtype)} Format="XML">{_inline(tips)}</DataItem>'
            f"\n        </Geometry>{scalars}\n      </Grid>"
        )
    return f'\n    <Grid Name="crack tips" GridType="Collection" CollectionType="Temporal">{"".join(grids)}\n    </Grid>'


def _plate_collection(info: dict, nx: int, ny: int) -> str:
    src, cells = XDMF_DATA, (nx - 1) * (ny - 1)
    (points, dims), xy_dtype = info["xy"]
    grids = []
    for i, t in enumerate(info["t"]):
        attributes = "".join(
            f'\n        <Attribute Name="{name.split("/")[-1]}" AttributeType="Scalar" Center="Node">'
            f'\n          <DataItem Dimensions="{nx * ny}" {_number_type(dtype)} Format="HDF">{src}:/{name.split("/")[-1]}/{i}</DataItem>'
            "\n        </Attribute>"
            for name, (_, dtype) in info["series"].items()
        )
        grids.append(
            f'\n      <Grid Name="save{i}" GridType="Uniform">\n        <Time Value="{float(t)!r}"/>'
            f'\n        <Topology TopologyType="Quadrilateral" NumberOfElements="{cells}">'
            f'\n          <DataItem Dimensions="{cells} 4" NumberType="Int" Precision="8" Format="HDF">{src}:/quads</DataItem>'
            f'\n        </Topology>\n        <Geometry GeometryType="XY">'
            f'\n          <DataItem Dimensions="{points} {dims}" {_number_type(xy_dtype)} Format="HDF">{src}:/points</DataItem>'
            f"\n        </Geometry>{attributes}\n      </Grid>"
        )
    return f'\n    <Grid Name="peridax" GridType="Collection" CollectionType="Temporal">{"".join(grids)}\n    </Grid>'
