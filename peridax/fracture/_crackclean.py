"""Cleaning of the crack set's faces: fragments joined, spots and spurs pruned (see :mod:`peridax.fracture._crackset`).

Faces are ``(2, px, py)`` bool on the padded grid; corners are the ``(px + 1, py + 1)``
lattice of the dual grid (``(px, py)``, wrapped, on a torus).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..model import Model


def _corner_graph(faces: np.ndarray, torus: bool = False):
    """Corner indices of each face's two ends on the ``(px + 1, py + 1)`` corner lattice (``(px, py)``, wrapped, on a torus)."""
    cx, cy = np.asarray(faces.shape[1:]) + (not torus)
    a, P, Q = np.nonzero(faces)
    start = np.stack([P + (a == 0), Q + (a == 1)], axis=1)
    end = start + np.stack([(a == 1), (a == 0)], axis=1)
    flat = lambda c: (c[:, 0] % cx) * cy + c[:, 1] % cy
    return (a, P, Q), flat(start), flat(end), int(cx * cy)


def _cleaned(model, faces, U, exists, interior, island: int, min_length: float, spur: float, fixed) -> np.ndarray:
    """Join fragments, prune spots and spurs (``fixed`` faces are no spur) until nothing changes (each pass can expose more)."""
    for _ in range(int(faces.sum()) + 1):
        out = _pruned(model, _join_islands(faces, U, exists, island), interior, min_length, spur, fixed)
        if np.array_equal(out, faces):
            break
        faces = out
    return faces


def _join_islands(faces: np.ndarray, U: np.ndarray, exists: np.ndarray, largest: int) -> np.ndarray:
    """Join each fragment (at most ``largest`` nodes cut off by ``faces``) to the side it moves with.

    Two paths of faces around a few detached nodes are one crack: of the fragment's faces towards
    the body (not towards another fragment), those to neighbours whose ``u`` is within half the
    fragment's largest jump of its closest neighbour's are dropped, so the crack passes on the
    other side of it.
    """
    px, py = U.shape
    node = np.arange(px * py).reshape(px, py)
    links = [(~faces[0, :-1] & exists[1:] & exists[:-1], node[:-1], node[1:])]
    links.append((~faces[1, :, :-1] & exists[:, 1:] & exists[:, :-1], node[:, :-1], node[:, 1:]))
    i, j = (np.concatenate([a[m] for m, a, _ in links]), np.concatenate([b[m] for m, _, b in links]))
    _, label = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(px * py,) * 2), directed=False)
    small = (np.bincount(label)[label] <= largest) & exists.reshape(-1)
    if not small.any():
        return faces
    a, P, Q = np.nonzero(faces)
    lo = P * py + Q
    hi = np.where(a == 0, lo + py, lo + 1)
    u = U.reshape(-1)
    out = faces.copy()
    for c in np.unique(label[small]):
        inside = label[lo] == c
        outer = np.where(inside, hi, lo)
        side = (inside != (label[hi] == c)) & ~small[outer]  # faces towards the body, not another fragment
        if not side.any():
            continue
        jump = np.abs(u[outer[side]] - u[np.where(inside, lo, hi)[side]])
        near = np.abs(u[outer[side]] - u[outer[side][np.argmin(jump)]]) < 0.5 * jump.max()
        out[a[side][near], P[side][near], Q[side][near]] = False
    return out


def _pruned(model: Model, faces: np.ndarray, interior: np.ndarray, min_length: float, spur: float, fixed) -> np.ndarray:
    """:func:`_prune` on the padded grid, or on the torus (then copied into the padding) for a periodic model."""
    if model.grid.boundary != "periodic":
        return _prune(model, faces, interior, min_length, spur, fixed)
    p, (nx, ny) = model.pad, model.grid.shape
    inner = (slice(None), slice(p, p + nx), slice(p, p + ny))
    torus = _prune(model, faces[inner], interior[inner[1:]], min_length, spur, fixed[inner], torus=True)
    return np.pad(torus, ((0, 0), (p, p), (p, p)), mode="wrap")


def _prune(
    model: Model, faces: np.ndarray, interior: np.ndarray, min_length: float, spur: float, fixed, torus: bool = False
) -> np.ndarray:
    """Drop the pieces of the crack set with fewer than ``min_length / h`` faces in ``D``, then its spurs.

    A spur is a chain of at most ``spur / h`` faces from a tip to a branch point: a branch
    no longer than the process zone's radius (:func:`_spurs`; a chain with a ``fixed`` face is none).
    """
    if not faces.any() or min_length <= 0:
        return faces
    (a, P, Q), s, e, n = _corner_graph(faces, torus)
    graph = coo_matrix((np.ones(len(s)), (s, e)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    p, (nx, ny) = (0, faces.shape[1:]) if torus else (model.pad, model.grid.shape)
    inside = (P >= p) & (P < p + nx) & (Q >= p) & (Q < p + ny)
    count = np.bincount(label[s], weights=inside, minlength=n)
    keep = count[label[s]] * model.grid.spacing >= min_length
    keep &= ~_spurs(s, e, interior.reshape(-1), int(spur / model.grid.spacing), fixed[a, P, Q])
    out = np.zeros_like(faces)
    out[a[keep], P[keep], Q[keep]] = True
    return out


def _spurs(s: np.ndarray, e: np.ndarray, interior: np.ndarray, longest: int, fixed: np.ndarray) -> np.ndarray:
    """Faces on chains of at most ``longest`` faces from an interior end corner to a corner of degree >= 3.

    Where only one other path reaches that corner (the crack arrives there and splits into
    short chains only, e.g. at its tip), the longest of those chains is the crack's end and stays.
    """
    around: dict[int, list[tuple[int, int]]] = {}
    for f, (c0, c1) in enumerate(zip(s.tolist(), e.tolist())):
        around.setdefault(c0, []).append((c1, f))
        around.setdefault(c1, []).append((c0, f))
    chains: dict[int, list[list[int]]] = {}
    for start, links in around.items():
        if len(links) != 1 or not interior[start]:
            continue
        chain: list[int] = []
        corner, face = links[0]
        while len(chain) <= longest:
            chain.append(face)
            if len(around[corner]) != 2:
                break
            corner, face = next(link for link in around[corner] if link[1] != face)
        if len(around[corner]) >= 3 and len(chain) <= longest and not fixed[chain].any():
            chains.setdefault(corner, []).append(chain)
    spur = np.zeros(len(s), dtype=bool)
    for corner, found in chains.items():
        if len(around[corner]) - len(found) <= 1:  # the crack ends here in short chains: the longest is its end
            found = sorted(found, key=len)[:-1]
        for chain in found:
            spur[chain] = True
    return spur
