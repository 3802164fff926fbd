"""One calibration problem as a pytree: free log-parameters -> material -> predicted targets (docs/physics.md §2).

The free parameters are fitted as logs (``theta = log p``), so positivity is kept
by the parametrization; the predictions are the forward maps of
:mod:`peridax.calibration._forward` on the continuum material or on the discrete model of
the grid. The configuration (families, names, grid, stencil) is static, so
that the jitted Jacobian and fit compile once per kind of problem.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _compile
from ..model import AbstractInfluence, Bernstein, Grid, Material, Model
from . import _forward


def _object(mat: Material, grid: Grid | None, quadrature: str) -> Material | Model:
    return mat if grid is None else Model(mat, grid, quadrature)


class _Problem(eqx.Module):
    """Targets, fixed data and free log-parameters of one calibration.

    A pytree whose configuration (families, names, the model's grid and
    stencil) is static, so that the jitted fit and Jacobian are compiled once
    per kind of problem, not once per call.
    """

    potential: type = eqx.field(static=True)
    influence: AbstractInfluence
    horizon: jax.Array
    density: Any  # None when free
    fp0: Any  # None when free
    finf: Any  # None when free
    free: tuple[str, ...] = eqx.field(static=True)
    kinds: tuple[str, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    labels: tuple[str, ...] = eqx.field(static=True)
    log_target: jax.Array
    k: jax.Array | None
    model: Model | None  # the discrete model (its material is replaced by each trial material)
    quadrature: str = eqx.field(static=True)

    def __init__(self, potential, influence, horizon, density, free, kinds, values, k, grid, quadrature):
        pot = potential if isinstance(potential, type) else type(potential)
        self.potential, self.influence, self.quadrature = pot, influence, quadrature
        dtype = jnp.result_type(float)
        self.horizon = jnp.asarray(horizon, dtype)
        self.model = None if grid is None else Model(Material(pot(1.0, 1.0), influence, horizon, 1.0), grid, quadrature)
        self.density = None if density is None else jnp.asarray(density, dtype)
        given = not isinstance(potential, type)
        self.fp0 = jnp.asarray(potential.fp0, dtype) if given and "fp0" not in free else None
        self.finf = jnp.asarray(potential.finf, dtype) if given and "finf" not in free else None
        self.free, self.kinds = free, kinds
        self.k = None if k is None else jnp.asarray(k, dtype)
        self.log_target = jnp.log(jnp.asarray(values, dtype))
        n_w = influence.weights.shape[0] - 1 if "influence" in free else 0
        self.names = tuple(p for p in free if p != "influence") + tuple(f"J w{i}" for i in range(1, n_w + 1))
        self.labels = _labels(kinds, k)

    def material(self, theta: jax.Array) -> Material:
        value = dict(zip(self.names, jnp.exp(theta)))
        fixed = {"horizon": self.horizon, "density": self.density, "fp0": self.fp0, "finf": self.finf}
        scalar = {p: value.get(p, fixed[p]) for p in fixed}
        influence = self.influence
        if "influence" in self.free:
            assert isinstance(influence, Bernstein)  # a free influence is a Bernstein (checked by free_names)
            w = influence.weights
            influence = Bernstein(jnp.concatenate([w[:1], jnp.stack([value[f"J w{i}"] for i in range(1, w.shape[0])])]))
        return Material(self.potential(scalar["fp0"], scalar["finf"]), influence, scalar["horizon"], scalar["density"])

    def theta(self, mat: Material) -> jax.Array:
        known = {"fp0": mat.potential.fp0, "finf": mat.potential.finf, "density": mat.density, "horizon": mat.horizon}
        if "influence" in self.free:
            assert isinstance(mat.influence, Bernstein)  # a free influence is a Bernstein (checked by free_names)
            known.update({f"J w{i}": w for i, w in enumerate(mat.influence.weights) if i > 0})
        return jnp.log(jnp.stack([jnp.asarray(known[n], jnp.result_type(float)) for n in self.names]))

    @property
    def grid(self) -> Grid | None:
        return None if self.model is None else self.model.grid

    def discrete(self, mat: Material) -> Material | Model:
        """``mat`` itself (continuum) or the discrete model of ``mat`` on the grid."""
        return mat if self.model is None else eqx.tree_at(lambda m: m.material, self.model, mat)

    def log_predict(self, theta, kinds=None, k=None) -> jax.Array:
        obj = self.discrete(self.material(theta))
        return jnp.log(_predict(obj, self.kinds if kinds is None else kinds, self.k if k is None else k))

    def residual(self, theta) -> jax.Array:
        return self.log_predict(theta) - self.log_target

    def jacobian(self, theta, kinds=None, k=None) -> np.ndarray:
        return np.asarray(_jacobian(self, theta, kinds, k))


@_compile.jit
def _jacobian(problem: _Problem, theta, kinds, k):
    return jax.jacfwd(lambda t: problem.log_predict(t, kinds, k))(theta)


def _predict(obj: Material | Model, kinds: tuple[str, ...], k) -> jax.Array:
    out = []
    for kind in kinds:
        if kind == "dispersion":
            out.append(_forward.dispersion(obj, k))
        else:
            out.append(jnp.atleast_1d(getattr(_forward, kind)(obj)))
    return jnp.concatenate(out)


def _labels(kinds, k) -> tuple[str, ...]:
    labels = []
    for kind in kinds:
        labels += [f"dispersion[{i}]" for i in range(len(k))] if kind == "dispersion" else [kind]
    return tuple(labels)
