r"""The bond layer: padding, boundary masks, shifted slices, per-bond fields and the fused group sum.

Package-internal interface. A :class:`Bonds` holds a grid's stencil of integer offsets
``o_k`` (``K`` of them, in nodes), the grid padded by ``p = max |o|`` nodes on each side
(padded shape ``(px, py) = (nx + 2p, ny + 2p)``), and the notch's per-bond field. It is
the one place that loops over bonds. Every field is in the caller's units (m for a
displacement); masks are 0/1 (``bool`` on the host, the caller's dtype in a kernel).

* ``Bonds(grid, offsets, cuts=(), name="notch")``: ``offsets`` ``(K, 2)`` ints; ``cuts`` a sequence
  of polylines ``(n, 2)`` (m); bonds crossing one are removed (:func:`peridax.model._segments.cut_bonds`,
  the one crossing rule; ``name`` is the argument its errors name).
  Refuses a grid whose working set exceeds the machine's memory (:func:`peridax.model._memory.check_model_memory`).
* ``intact``: ``None`` (no cut) or a bool ``(K, nx, ny)`` array, a pytree leaf (passed at
  run time, stacked by ``vmap``-ped sweeps), not a compile-time constant.
* ``padded(u, collar)``: ``(nx, ny) -> (px, py)``: periodic wrap, zeros past a free edge, the
  collar's values ``collar`` ``(px, py)`` (zeros when ``None``) on a dirichlet grid's collar ``C``.
* ``shifted(field, o)``: the ``(nx, ny)`` slice of a padded field at ``x + o``; ``centre(field)``: ``o = 0``.
* ``masks(dtype, energy=)``: padded masks a kernel multiplies by, ``()`` where none applies:
  ``1 + [x + o in C]`` (energy only: 2 from ``D``'s end of a ``D``-``C`` pair) and
  ``[x + o in D ∪ C]`` (free edges, voids).
* ``restrict(total)``: ``total`` ``(nx, ny)`` set to 0 off ``D`` (masked grids).
* ``per_offset(dtype)``: ``(1 / |o| h,)`` and the notch's bool field, the arrays ``(K, ...)``
  every energy-like kernel reads per offset after its weights.
* ``sum(fields, bond, per_offset, masks, init)``: ``sum_o bond(*eta_o, *per_offset[o], *masks(x + o))``,
  ``eta_o = U(x + o) - U(x)`` for each padded field ``U``; fused groups of at most :func:`group_size` offsets, two at least.
* ``per_bond(fn, fields, per_offset)``: ``(K, nx, ny)`` stack of ``fn(*fields(x + o), *per_offset[o])``
  (a ``lax.scan`` over the stencil); ``elongation(U)`` is ``eta`` of every bond.
* ``present()``: bool ``(K, nx, ny)``, ``x`` in ``D`` and ``x + o`` in ``D ∪ C``; ``factors(dtype,
  energy=)``: ``(K, nx, ny)`` product of the kernel's masks, the notch and ``D``, built on device.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Literal, TypeVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool

from ._grid import FrozenArray, Grid
from ._memory import check_model_memory
from ._segments import cut_bonds

_Field = TypeVar("_Field", Array, np.ndarray)  # a padded field, jax or numpy: its slices are the same kind

# Offsets per fused pass of the stencil sums, float64 and float32 (measured, docs/speed.md): in float64
# the pass is bound by the arithmetic (16 and 24 run alike); a float32 bond costs half as much, and
# fewer passes over the grid pay at 2048² (32: 1.1-1.3x against 16, and no slower at 512²).
_GROUP = 16
_GROUP_FLOAT32 = 32


_PER_PASS: list[int] = []  # the sizes of the offsets_per_pass blocks entered, innermost last


def group_size(dtype) -> int:
    """Offsets per fused pass of :meth:`Bonds.sum` for fields of ``dtype``: ``_GROUP_FLOAT32`` up to 4 bytes, else ``_GROUP``.

    Inside :func:`offsets_per_pass`, the size of the innermost block, for every dtype.
    """
    if _PER_PASS:
        return _PER_PASS[-1]
    return _GROUP_FLOAT32 if np.dtype(dtype).itemsize <= 4 else _GROUP


@contextlib.contextmanager
def offsets_per_pass(size: int) -> Iterator[None]:
    """Stencil sums traced inside the block take at most ``size`` offsets per fused pass over the grid.

    The default is 16 offsets in float64 and 32 in float32 (measured, docs/speed.md); the
    sums stay balanced groups, two at least, so any size gives the same force to round-off.
    It is a compile option: it applies to the programs traced inside the block (e.g.
    ``jax.jit(f).lower(...).compile()``, or an entry point's first call at a new shape); a
    program compiled before for the same arguments is reused as it was compiled.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(
            f"offsets_per_pass: size must be a positive integer (offsets per fused pass), got {size!r}; the default is 16 (float64) and 32 (float32)"
        )
    _PER_PASS.append(int(size))
    try:
        yield
    finally:
        _PER_PASS.pop()


class Bonds(eqx.Module):
    """The bonds ``(x, x + o h)`` of a grid's stencil, with boundary masks and the notch's cuts (see the module doc)."""

    grid: Grid = eqx.field(static=True)
    _offsets: FrozenArray = eqx.field(static=True)
    _body: FrozenArray = eqx.field(static=True)  # D in padded coordinates
    _exists: FrozenArray | None = eqx.field(static=True)  # D ∪ C in padded coordinates (where not all)
    _collar: FrozenArray | None = eqx.field(static=True)  # C in padded coordinates (dirichlet)
    intact: Bool[Array, "K nx ny"] | None  # bonds no cut crosses; None without cuts

    def __init__(self, grid: Grid, offsets: ArrayLike, cuts: Sequence[ArrayLike] = (), *, name: str = "notch"):
        offsets = np.asarray(offsets)
        pad = int(np.abs(offsets).max())
        check_model_memory(grid, len(offsets), pad, cut=bool(cuts))
        self.grid, self._offsets = grid, FrozenArray(offsets)
        wrap: Literal["wrap", "constant"] = "wrap" if grid.boundary == "periodic" else "constant"
        body = np.pad(grid.mask, pad, mode=wrap)
        self._body = FrozenArray(body)
        need = grid.boundary == "free" or (grid.is_masked and grid.boundary == "periodic")
        self._exists = FrozenArray(body) if need else None
        self._collar = FrozenArray(~body) if grid.boundary == "dirichlet" else None
        cut = np.zeros((len(offsets),) + grid.shape, dtype=bool)
        for i, points in enumerate(cuts):
            cut |= cut_bonds(grid, offsets, points, f"{name}[{i}]" if len(cuts) > 1 else name)
        self.intact = jnp.asarray(~cut) if cuts else None

    @property
    def offsets(self) -> np.ndarray:
        """Integer offsets ``(K, 2)``."""
        return self._offsets.array

    @property
    def pad(self) -> int:
        """Width in nodes of the padding (and of the dirichlet collar)."""
        return int(np.abs(self.offsets).max())

    @property
    def padded_shape(self) -> tuple[int, int]:
        nx, ny = self.grid.shape
        return (nx + 2 * self.pad, ny + 2 * self.pad)

    @property
    def length(self) -> np.ndarray:
        """Bond lengths ``|o| h`` in m, ``(K,)``."""
        return np.hypot(self.offsets[:, 0], self.offsets[:, 1]) * self.grid.spacing

    @property
    def inside(self) -> np.ndarray:
        """Host bool ``(px, py)``: ``D`` in padded coordinates (periodic images included)."""
        return self._body.array

    def padded(self, u: Array, collar: ArrayLike | None = None) -> Array:
        """``u`` ``(nx, ny)`` on the padded grid ``(px, py)``; ``collar``: the collar's values (dirichlet)."""
        p, boundary = self.pad, self.grid.boundary
        if boundary == "periodic":
            return jnp.pad(u, p, mode="wrap")
        if boundary == "free":
            return jnp.pad(u, p)
        g = jnp.zeros(self.padded_shape, u.dtype) if collar is None else jnp.asarray(collar, u.dtype)
        if not self.grid.is_masked:
            return g.at[p:-p, p:-p].set(u)
        return jnp.where(self._body.array, jnp.pad(u, p), g)

    def shifted(self, field: _Field, o) -> _Field:
        """The ``(nx, ny)`` slice of the padded ``field`` at ``x + o``."""
        p, (nx, ny) = self.pad, self.grid.shape
        return field[p + o[0] : p + o[0] + nx, p + o[1] : p + o[1] + ny]

    def centre(self, field: _Field) -> _Field:
        return self.shifted(field, (0, 0))

    def masks(self, dtype, *, energy: bool = False) -> tuple:
        """Padded 0/1 (and 2) masks a kernel multiplies each bond by, read at ``x + o``."""
        out = []
        if energy and self._collar is not None:
            out.append(1.0 + jnp.asarray(self._collar.array, dtype))  # 2 from D's end of a D-C pair, 1 for a D-D pair
        if self._exists is not None:
            out.append(jnp.asarray(self._exists.array, dtype))
        return tuple(out)

    def restrict(self, total: Array) -> Array:
        """``total`` on ``D``, 0 elsewhere (masked grids; unchanged otherwise)."""
        return jnp.where(self.centre(self._body.array), total, 0.0) if self.grid.is_masked else total

    def per_offset(self, dtype) -> tuple:
        """``(1 / |o| h,)`` in ``dtype``, then the notch's bool ``(K, nx, ny)`` field when there is one.

        The field stays bool (a bond's term times it is the term or 0 in the term's dtype), so
        no float copy of it is materialized per call.
        """
        inverse = (jnp.asarray(1.0 / self.length, dtype),)
        return inverse if self.intact is None else inverse + (self.intact,)

    def cut(self) -> Array | None:
        """Bool ``(K, nx, ny)``: the bonds a cut removed, ``None`` without cuts."""
        return None if self.intact is None else ~self.intact

    def sum(self, fields: tuple, bond, per_offset: tuple, masks: tuple, init=None):
        """``sum_o bond(*eta_o, *per_offset[o], *masks(x + o))`` on ``D``'s grid, ``eta_o = U(x + o) - U(x)``.

        ``fields`` are padded fields ``U`` (one ``eta_o`` each), ``per_offset`` arrays ``(K, ...)``
        of per-offset scalars (or per-bond fields ``(K, nx, ny)``), ``masks`` padded arrays;
        ``bond`` returns a field, or the pytree of fields given by ``init`` (zeros of its
        structure; one zero field when ``None``). The sum loops over
        groups of at most :func:`group_size` offsets (two groups at least), each group one fused pass over the grid
        (measured, docs/speed.md): one unrolled pass over a few hundred offsets compiles
        to scalar code (8x slower) and compiles for seconds, and its reverse mode
        materializes a field per offset (18x the force, against 3x for the loop).
        Offsets that pad the last group have all scalars zero, so ``bond`` must vanish
        there (every caller's bond carries a weight factor).
        """
        offsets, shape, p = self.offsets, self.grid.shape, self.pad
        centres = [self.centre(U) for U in fields]
        # at least two groups: XLA removes a loop of one trip, and then shares the per-bond slices of every
        # stencil sum of a step between them (2K fields of memory) and pads the field once per slice family
        groups = max(2, -(-len(offsets) // group_size(fields[0].dtype)))
        size = -(-len(offsets) // groups)  # balanced groups: at most groups - 1 padding offsets
        extra = groups * size - len(offsets)
        starts = jnp.asarray(
            (np.concatenate([offsets, np.zeros((extra, 2), offsets.dtype)]) + p).reshape(groups, size, 2), jnp.int32
        )
        scalars = [
            jnp.pad(jnp.asarray(a), [(0, extra)] + [(0, 0)] * (jnp.ndim(a) - 1)).reshape((groups, size) + jnp.shape(a)[1:])
            for a in per_offset
        ]

        @jax.checkpoint  # reverse mode stores no per-group fields
        def group(g, total):
            for j in range(size):
                corner = (starts[g, j, 0], starts[g, j, 1])
                etas = (jax.lax.dynamic_slice(U, corner, shape) - c for U, c in zip(fields, centres))
                shifted = (jax.lax.dynamic_slice(m, corner, shape) for m in masks)
                total = jax.tree.map(jnp.add, total, bond(*etas, *(a[g, j] for a in scalars), *shifted))
            return total

        zeros = jnp.zeros(shape, fields[0].dtype) if init is None else init
        return jax.lax.fori_loop(0, groups, group, zeros)

    def per_bond(self, fn, fields: tuple, per_offset: tuple = ()) -> Array:
        """``(K, nx, ny)`` stack of ``fn(*F(x + o), *per_offset[o])`` for padded fields ``F``, by a ``lax.scan``."""
        starts = jnp.asarray(self.offsets + self.pad, dtype=jnp.int32)
        shape = self.grid.shape

        def body(carry, xs):
            o, rest = xs
            return carry, fn(*(jax.lax.dynamic_slice(F, (o[0], o[1]), shape) for F in fields), *rest)

        return jax.lax.scan(body, None, (starts, tuple(jnp.asarray(a) for a in per_offset)))[1]

    def elongation(self, U: Array) -> Array:
        """``eta = U(x + o) - U(x)`` of every bond, ``(K, nx, ny)``, for a padded field ``U``."""
        centre = self.centre(U)
        return self.per_bond(lambda shifted: shifted - centre, (U,))

    def present(self) -> Array:
        """Bool ``(K, nx, ny)``: bond ``(x, o)`` exists (``x`` in ``D``, ``x + o`` in ``D ∪ C``)."""
        centre = jnp.asarray(self.grid.mask)
        if self._exists is None:
            return jnp.broadcast_to(centre, (len(self.offsets),) + self.grid.shape)
        return self.per_bond(lambda other: centre & other, (jnp.asarray(self._exists.array),))

    def factors(self, dtype, *, energy: bool) -> Array:
        """``(K, nx, ny)`` product of :meth:`masks`, the notch's field and ``[x in D]``, computed on device."""
        intact = () if self.intact is None else (jnp.asarray(self.intact, dtype),)

        def product(*factors):
            out = jnp.ones(self.grid.shape, dtype)
            for factor in factors:
                out = out * factor
            return out

        out = self.per_bond(product, self.masks(dtype, energy=energy), intact)
        return out * jnp.asarray(self.centre(self._body.array), dtype) if self.grid.is_masked else out


def unit_index(offsets: np.ndarray, o) -> int:
    """Index ``k`` with ``offsets[k] == o``."""
    return int(np.flatnonzero((np.asarray(offsets) == np.asarray(o)).all(axis=1))[0])
