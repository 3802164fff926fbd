r"""The crack set of a field, its length, tips and process zone (docs/physics.md §3, §5).

Host-side diagnostics (numpy on concrete arrays, not traceable), built on the public
model API (``model.offsets``, ``model.grid``, :func:`peridax.fracture.critical_bonds`).

* A **face** is the unit segment between two neighbouring nodes ``p`` and ``p + e``
  (``e = (1, 0)`` or ``(0, 1)``), drawn on the dual grid through the cells' corners. It
  belongs to the **crack set** ``S`` when the jump across it alone is past the critical
  stretch of the longest bond of the stencil, ``|u_{p+e} - u_p| > opening sqrt(r_max) rbar``
  (default ``opening = 1``), or when the model's notch cuts it. Such a jump breaks every
  bond that crosses the face: the finite-eps jump set. In a smooth field a face needs
  ``|grad u| > m opening rbar / sqrt(eps)``, ``m`` times the strain that breaks the longest
  bonds, so a process zone or a damage spot is not crack. Only **ridge** faces count: a
  face whose jump is the largest of the parallel faces within ``eps`` along its normal
  (:func:`_ridge`), so two jumps closer than ``eps`` are one crack. From the ends of ``S``
  it grows along ridge faces whose nearest-neighbour bond is broken. Pieces of ``S``
  shorter than ``min_length`` (default ``2 eps``) are dropped as spots.
* A bond **crosses** ``S`` when the cells its segment passes through (from node to node)
  are separated by a face of ``S``. The **crack length** is the Cauchy-Crofton count of
  the broken bonds that cross ``S``, ``L = sum_o c_o N_o^cross`` with the weights of
  :func:`peridax.crack_length`; the broken bonds that do not cross ``S`` give
  ``off_crack_length``, so ``crack_length = length + off_crack_length`` exactly.
* **Tips** are the corners where ``S`` ends inside the body (degree 1 in the dual graph,
  the four cells around the corner in ``D``, or in its periodic copy); a crack's mouth on
  the boundary is not a tip. Branches give several tips.
* The **process zone** is the set of nodes with a broken bond that does not cross ``S``
  within ``process_radius`` (default ``2 eps``) of a tip; its size is the largest distance
  of its nodes from their tip. The other such nodes are damage **spots**.

Dirichlet models: ``collar=None`` means the collar is at rest. It is accepted only while no
bond from ``D`` into the collar is past critical with the collar at 0; otherwise the call
is refused (the rule of :func:`peridax.fracture.critical_bonds`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from .. import _checks
from ..model import Model
from ._crackclean import _cleaned, _corner_graph
from ._diagnostics import _crofton_weights, bond_critical_stretch, host_critical_bonds

_SHIFT = np.array([0.3183e-3, 0.7071e-3])  # off-lattice shift: no bond passes through a corner


@dataclasses.dataclass(frozen=True)
class CrackSet:
    """The crack set of one field and its measures (m, m^2); see the module doc.

    ``faces`` is ``(2, px, py)`` bool on the padded grid (the model's collar frame):
    ``faces[a, P]`` is the face between padded nodes ``P`` and ``P + e_a``. ``crossing`` is
    ``(K, nx, ny)``: broken bonds crossing the crack set. ``tips`` is ``(n, 2)`` (m);
    ``process_zone_size`` ``(n,)`` (m), one per tip; ``process_zone``, ``spots`` ``(nx, ny)``
    node masks.
    """

    faces: np.ndarray
    crossing: np.ndarray
    length: float
    off_crack_length: float
    tips: np.ndarray
    process_zone: np.ndarray
    process_zone_area: float
    process_zone_size: np.ndarray
    spots: np.ndarray
    spots_area: float
    spacing: float
    pad: int

    def segments(self) -> np.ndarray:
        """Faces of the crack set as ``(M, 2, 2)`` segment endpoints (m), for plotting."""
        out = []
        for a in (0, 1):
            P = np.argwhere(self.faces[a])
            start = P + np.array([1, 0]) if a == 0 else P + np.array([0, 1])
            end = start + (np.array([0, 1]) if a == 0 else np.array([1, 0]))
            out.append(np.stack([start, end], axis=1))
        return (np.concatenate(out) - self.pad) * self.spacing


def crack_set(
    model: Model,
    u,
    *,
    collar=None,
    history=None,
    opening: float = 1.0,
    min_length: float | None = None,
    process_radius: float | None = None,
    previous: CrackSet | None = None,
) -> CrackSet:
    """The crack set of ``u`` (m) on ``model``, with its length, tips and process zone (module doc).

    Args:
        u: displacement ``(nx, ny)`` (m), finite.
        collar: dirichlet collar displacement ``(px, py)`` = ``model.padded_shape`` (m).
        history: bond history ``(K, nx, ny)`` of an irreversible run.
        opening: face threshold over ``sqrt(r_max) rbar``, ``>= sqrt(h / r_max)`` (the
            nearest-neighbour bond's own critical stretch) and finite.
        min_length: pieces of the crack set shorter than this (m) are spots, in
            ``[0, diagonal of the box]``; default ``2 eps``.
        process_radius: process zone radius around a tip (m), ``> 0``; default ``2 eps``.
        previous: the crack set of the same irreversible run at an earlier save: its faces stay
            in the set (every bond across them is broken for good), so the crack never shrinks.
    """
    U, body, exists = _prepare(model, u, collar)
    eps, h = float(model.material.horizon), model.grid.spacing
    opening, min_length, radius = _options(model, opening, min_length, process_radius, eps, h)
    broken = host_critical_bonds(model, u, collar=collar, history=history)
    cut = host_critical_bonds(model, np.zeros(model.grid.shape), **_rest(model))  # the notch's bonds
    crit = opening * float(np.max(np.asarray(bond_critical_stretch(model))))
    interior = _interior_corners(model, body)
    island = max(1, int((eps / h) ** 2))  # node count of a fragment: below an eps square
    jump = _jumps(U, exists)
    ridge = _ridge(jump, int(eps / h + 1e-9))
    faces = _faces(model, jump, ridge, crit, cut)
    fixed = np.zeros_like(faces) if previous is None else _previous_faces(previous, faces.shape)
    clean = lambda f: _cleaned(model, f, U, exists, interior, island, min_length, radius, fixed)
    faces = clean(faces | fixed)
    weak = _faces(model, jump, ridge, float(np.min(np.asarray(bond_critical_stretch(model)))), cut)
    faces = clean(_extend(faces, weak, interior))
    if previous is not None:  # what cleaning took off an earlier crack is put back: it stays crack
        faces, broken = faces | previous.faces, broken | previous.crossing
    crossing = broken & (_crosses(model, faces) | cut)
    c = _crofton_weights(model.offsets, h)
    length = float(c @ crossing.sum(axis=(1, 2)))
    off = broken & ~crossing
    tips = _tips(model, faces, interior)
    pz, spots, size = _process_zone(model, np.asarray(off.any(axis=0)), tips, radius)
    return CrackSet(
        faces=faces,
        crossing=crossing,
        length=length,
        off_crack_length=float(c @ off.sum(axis=(1, 2))),
        tips=tips,
        process_zone=pz,
        process_zone_area=float(pz.sum()) * h * h,
        process_zone_size=size,
        spots=spots,
        spots_area=float(spots.sum()) * h * h,
        spacing=h,
        pad=model.pad,
    )


def _previous_faces(previous, shape: tuple) -> np.ndarray:
    if not isinstance(previous, CrackSet) or previous.faces.shape != shape:
        raise ValueError(f"previous must be a CrackSet of this model (faces of shape {shape}), got {type(previous).__name__}")
    return previous.faces


def crack_tips(model: Model, u, **options) -> np.ndarray:
    """Tips ``(n, 2)`` (m) of the crack set of ``u`` (keywords as :func:`crack_set`)."""
    return crack_set(model, u, **options).tips


def _prepare(model: Model, u, collar):
    """Padded displacement ``U``, the padded body mask (``D`` and its periodic copies), and the nodes bonds reach."""
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    _checks.field("u", u, model.grid.shape)
    p, mask, boundary = model.pad, model.grid.mask, model.grid.boundary
    if collar is not None:
        if boundary != "dirichlet":
            raise ValueError(f"collar is only for a dirichlet model; this one is {boundary!r}")
        _checks.field("collar", collar, model.padded_shape)
    u = np.asarray(u, dtype=np.float64)
    mode: Literal["wrap", "constant"] = "wrap" if boundary == "periodic" else "constant"
    body = np.pad(mask, p, mode=mode)
    U = np.pad(u, p, mode=mode)
    if boundary == "dirichlet":
        g = np.zeros(model.padded_shape) if collar is None else np.asarray(collar, dtype=np.float64)
        U = np.where(body, U, g)
        return U, body, np.ones_like(body)
    return U, body, body


def _options(model, opening, min_length, radius, eps, h):
    lowest = math.sqrt(h / float(np.max(model.bond_length)))
    _checks.finite("opening", opening, minimum=lowest)
    diagonal = math.hypot(*model.grid.extent)
    min_length = 2.0 * eps if min_length is None else min_length
    _checks.finite("min_length", min_length, minimum=0.0)
    if float(min_length) > diagonal:
        raise ValueError(f"min_length must be in [0, {diagonal:g}] m (the box's diagonal), got {min_length!r}")
    radius = 2.0 * eps if radius is None else radius
    _checks.positive("process_radius", radius)
    return float(opening), float(min_length), float(radius)


def _extend(faces: np.ndarray, weak: np.ndarray, interior: np.ndarray) -> np.ndarray:
    """Grow the crack set from its tips along ``weak`` faces (nearest-neighbour bond broken) until none touches a tip."""
    for _ in range(int(weak.sum())):
        _, s, e, n = _corner_graph(faces)
        tip = (np.bincount(np.concatenate([s, e]), minlength=n) == 1) & interior.reshape(-1)
        (a, P, Q), ws, we, _ = _corner_graph(weak & ~faces)
        grow = tip[ws] | tip[we]
        if not grow.any():
            break
        faces = faces.copy()
        faces[a[grow], P[grow], Q[grow]] = True
    return faces


def _jumps(U: np.ndarray, exists: np.ndarray) -> np.ndarray:
    """``(2, px, py)``: ``|U_{P + e_a} - U_P|`` across each face with both nodes reached by bonds, else 0."""
    jump = np.zeros((2,) + U.shape)
    jump[0, :-1] = np.abs(U[1:] - U[:-1]) * (exists[1:] & exists[:-1])
    jump[1, :, :-1] = np.abs(U[:, 1:] - U[:, :-1]) * (exists[:, 1:] & exists[:, :-1])
    return jump


def _ridge(jump: np.ndarray, reach: int) -> np.ndarray:
    """``(2, px, py)``: faces whose jump is the largest of the parallel faces within ``reach`` faces along their normal.

    Along the normal ``e_a`` of face ``a``, the face at ``P`` beats those at ``P + k e_a``
    (``0 < k <= reach``, strictly) and ``P - k e_a`` (or ties with them): one face per
    ``reach``-long run of the normal, so a band of parallel faces (a wide process zone, a
    burst of damage beside the crack) gives the one that carries the jump.
    """
    ridge = jump > 0
    for a in (0, 1):
        J = jump[a]
        for k in range(1, reach + 1):
            ahead, behind = np.zeros_like(J), np.zeros_like(J)
            if a == 0:
                ahead[:-k], behind[k:] = J[k:], J[:-k]
            else:
                ahead[:, :-k], behind[:, k:] = J[:, k:], J[:, :-k]
            ridge[a] &= (J > ahead) & (J >= behind)
    return ridge


def _faces(model: Model, jump: np.ndarray, ridge: np.ndarray, crit: float, cut: np.ndarray) -> np.ndarray:
    """``(2, px, py)`` ridge faces whose jump exceeds ``crit``, and the faces the notch cuts."""
    faces = (jump > crit) & ridge
    p, (nx, ny) = model.pad, model.grid.shape
    for e in ((1, 0), (0, 1), (-1, 0), (0, -1)):  # the face between i and i + e, indexed at its lower node
        k = int(np.flatnonzero((model.offsets == e).all(axis=1))[0])
        a, lo = (0, p + min(e[0], 0)) if e[1] == 0 else (1, p + min(e[1], 0))
        x0, y0 = (lo, p) if a == 0 else (p, lo)
        faces[a, x0 : x0 + nx, y0 : y0 + ny] |= cut[k]
    return faces


def _rest(model: Model) -> dict:
    return {"collar": np.zeros(model.padded_shape)} if model.grid.boundary == "dirichlet" else {}


def _interior_corners(model: Model, body: np.ndarray) -> np.ndarray:
    """``(px + 1, py + 1)``: corners with four body cells around them, each counted once on a torus."""
    px, py = body.shape
    cells = np.zeros((px + 2, py + 2), dtype=bool)
    cells[1:-1, 1:-1] = body
    around = cells[:-1, :-1] & cells[1:, :-1] & cells[:-1, 1:] & cells[1:, 1:]
    p, (nx, ny) = model.pad, model.grid.shape
    periodic = model.grid.boundary == "periodic"
    own = np.zeros_like(around)
    own[p : p + nx + (not periodic), p : p + ny + (not periodic)] = True
    return around & own


def _path(o) -> list[tuple[int, tuple[int, int]]]:
    """Faces ``(axis, cell)`` crossed by the segment from node 0 to node ``o`` (cells of unit size, shifted off corners)."""
    o = np.asarray(o, dtype=float)
    events = []
    for axis in (0, 1):
        if o[axis] == 0:
            continue
        step = int(np.sign(o[axis]))
        for k in range(int(abs(o[axis]))):
            edge = 0.5 + k if step > 0 else -0.5 - k
            events.append(((edge - _SHIFT[axis]) / o[axis], axis, step))
    cell, out = np.zeros(2, dtype=int), []
    for _, axis, step in sorted(events):
        lower = cell.copy()
        if step < 0:
            lower[axis] -= 1
        out.append((axis, (int(lower[0]), int(lower[1]))))
        cell[axis] += step
    return out


def _crosses(model: Model, faces: np.ndarray) -> np.ndarray:
    """``(K, nx, ny)``: the bond ``(i, o)`` passes through a face of the crack set."""
    p, (nx, ny) = model.pad, model.grid.shape
    out = np.zeros((len(model.offsets), nx, ny), dtype=bool)
    for k, o in enumerate(model.offsets):
        for axis, (qx, qy) in _path(o):
            out[k] |= faces[axis, p + qx : p + qx + nx, p + qy : p + qy + ny]
    return out


def _tips(model: Model, faces: np.ndarray, interior: np.ndarray) -> np.ndarray:
    """Corners (m) where the crack set ends inside the body (degree 1, four body cells around)."""
    if not faces.any():
        return np.zeros((0, 2))
    _, s, e, n = _corner_graph(faces)
    degree = np.bincount(np.concatenate([s, e]), minlength=n).reshape(interior.shape)
    return (np.argwhere((degree == 1) & interior) - model.pad).astype(float) * model.grid.spacing


def _process_zone(model: Model, off: np.ndarray, tips: np.ndarray, radius: float):
    """Nodes with off-crack broken bonds within ``radius`` of a tip, the others (spots), and each tip's zone size."""
    x = np.asarray(model.grid.coordinates()).reshape(-1, 2)
    if len(tips) == 0:
        return np.zeros_like(off), off.copy(), np.zeros(0)
    d = np.linalg.norm(x[:, None, :] - tips[None, :, :], axis=-1)  # (N, n)
    nearest = np.argmin(d, axis=1)
    close = (d[np.arange(len(x)), nearest] <= radius).reshape(off.shape)
    pz = off & close
    dist = np.where(pz.reshape(-1), d[np.arange(len(x)), nearest], 0.0)
    size = np.array([dist[nearest == k].max(initial=0.0) for k in range(len(tips))])
    return pz, off & ~close, size
