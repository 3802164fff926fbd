r"""Influence functions ``J(q)`` on ``q = r / eps`` (docs/physics.md §1).

``J`` is bounded, non-negative on ``[0, 1]`` and zero outside. Its moments
``M_p = int_0^1 q^p J(q) dq`` set the continuum constants (``G = 2 pi fp0 M_2``,
``G_c = 4 finf M_2``); higher moments show only in dispersion.

Every family here is a polynomial on ``[0, 1]``, so moments are exact sums.
``extension(q)`` is the polynomial evaluated past ``q = 1`` and clipped at zero:
the partial-area quadrature uses it for cells that straddle the horizon, whose
centre may sit just outside it (it is never negative there).
"""

from __future__ import annotations

from math import comb

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _checks


class AbstractInfluence(eqx.Module):
    """``J(q) = sum_k coeffs[k] q^k`` on ``[0, 1]``, zero outside."""

    @property
    def coeffs(self) -> Float[Array, " n"]:
        raise NotImplementedError

    def extension(self, q: ArrayLike) -> Array:
        """The polynomial at any ``q >= 0``, clipped at zero (used by the quadrature)."""
        q = jnp.asarray(q)
        c = self.coeffs
        value = jnp.zeros_like(q * c[0])
        for k in range(c.shape[0] - 1, -1, -1):  # Horner
            value = value * q + c[k]
        return jnp.maximum(value, 0.0)

    def __call__(self, q: ArrayLike) -> Array:
        """``J(q)``: the polynomial on ``[0, 1]``, zero outside."""
        q = jnp.asarray(q)
        return jnp.where((q >= 0) & (q <= 1), self.extension(q), 0.0)

    def moment(self, p: float) -> Array:
        """``M_p = int_0^1 q^p J(q) dq = sum_k coeffs[k] / (p + k + 1)`` (exact), for ``p > -1``."""
        _checks.finite("p", p)
        if _checks.is_concrete(p) and np.any(np.asarray(p) <= -1):
            raise ValueError(f"p must be > -1 (M_p diverges at q = 0 otherwise), got {p}")
        c = self.coeffs
        return jnp.sum(c / (p + 1.0 + jnp.arange(c.shape[0], dtype=c.dtype)))


class Constant(AbstractInfluence):
    """``J(q) = 1`` on ``[0, 1]``."""

    @property
    def coeffs(self):
        return jnp.array([1.0])


class Linear(AbstractInfluence):
    """``J(q) = 1 - q`` on ``[0, 1]``."""

    @property
    def coeffs(self):
        return jnp.array([1.0, -1.0])


class Polynomial(AbstractInfluence):
    """``J(q) = sum_k coeffs[k] q^k`` on ``[0, 1]``; must be >= 0 there and not identically 0."""

    _coeffs: Float[Array, " n"] = eqx.field(converter=_checks.as_array("coeffs"))

    def __init__(self, coeffs: ArrayLike):
        self._coeffs = coeffs  # type: ignore[assignment]  # the field's converter makes it an Array

    @property
    def coeffs(self):
        return self._coeffs

    def __check_init__(self):
        a = _concrete_vector("coeffs", self._coeffs, finite=True)
        if a is None:
            return
        q = np.linspace(0.0, 1.0, 1025)
        values = np.polynomial.polynomial.polyval(q, a)
        if np.any(values < -1e-12 * np.max(np.abs(a))):
            raise ValueError(f"coeffs must give J(q) >= 0 on [0, 1]; J({q[np.argmin(values)]:.3f}) = {values.min():.3g}")
        if np.max(values) <= 0:
            raise ValueError("coeffs must give a J that is positive somewhere on [0, 1]")


INFLUENCES = {"constant": Constant, "linear": Linear}


class Bernstein(AbstractInfluence):
    r"""``J(q) = sum_k weights[k] C(n, k) q^k (1 - q)^(n - k)`` on ``[0, 1]``, degree ``n = len(weights) - 1``.

    Non-negative weights give ``J >= 0`` on ``[0, 1]`` by construction (each
    Bernstein basis polynomial is), which is why calibration fits the logs of the
    weights. ``J(0) = weights[0]`` and ``J(1) = weights[-1]``; ``Bernstein([1, 0])``
    is :class:`Linear`, ``Bernstein([1, 1, ..., 1])`` is :class:`Constant`.
    """

    weights: Float[Array, " n"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        a = _concrete_vector("weights", self.weights)
        if a is None:
            return
        if not np.all(np.isfinite(a)) or np.any(a < 0) or not np.any(a > 0):
            raise ValueError(f"weights must be finite, >= 0 and not all 0 (so that J >= 0 on [0, 1]), got {a}")

    @property
    def coeffs(self):
        return self.weights @ jnp.asarray(_bernstein_to_monomial(self.weights.shape[0] - 1), self.weights.dtype)


def _concrete_vector(name: str, x: Array, *, finite: bool = False) -> np.ndarray | None:
    """``x`` as a float64 vector once it is known (``None`` while traced); refuse anything but a non-empty 1-D array
    (``finite``: and a complex or non-finite one, naming ``name``)."""
    if x.ndim != 1 or x.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {x.shape}")
    if not _checks.is_concrete(x):
        return None
    if finite:
        _checks.finite(name, x)
    return np.asarray(x, dtype=np.float64)


def _bernstein_to_monomial(n: int) -> np.ndarray:
    """Matrix ``T`` with ``B_{k,n}(q) = sum_j T[k, j] q^j``: ``T[k, j] = C(n, j) C(j, k) (-1)^(j - k)``."""
    return np.array(
        [[comb(n, j) * comb(j, k) * (-1) ** (j - k) if j >= k else 0 for j in range(n + 1)] for k in range(n + 1)], float
    )
