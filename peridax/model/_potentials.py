r"""Concave bond potentials ``f(s)``, ``s = eta^2 / r`` (docs/physics.md §1, §3).

Every family has ``f(0) = 0``, slope ``f'(0) = fp0 > 0`` at zero and limit
``f(s) -> finf`` as ``s -> inf``. Units: ``fp0`` and ``finf`` carry the energy
scale of the bond potential ``W = J(r/eps) f(eta^2/r) / eps^3``; with lengths in
m and ``u`` in m, ``s`` is in m and ``fp0`` in J/m^3 so that the shear modulus
``G = 2 pi fp0 M_2`` is in Pa, and ``finf`` is in J/m^2 so that
``G_c = 4 finf M_2`` is in J/m^2.

All three are written in the scaled variable ``z = fp0 s / finf`` so that no
intermediate overflows: ``f``, ``f'`` and ``f''`` are finite (and tend to
``finf``, ``0``, ``0``) for every finite ``s >= 0`` up to the largest float.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import _checks
from ._exp import exp_neg


class AbstractPotential(eqx.Module):
    """A concave potential ``f(s)`` with ``f(0) = 0``, ``f'(0) = fp0``, ``f(inf) = finf``."""

    fp0: Float[Array, ""] = eqx.field(converter=_checks.as_array("fp0"))
    finf: Float[Array, ""] = eqx.field(converter=_checks.as_array("finf"))

    def __check_init__(self):
        _checks.positive("fp0", self.fp0)
        _checks.positive("finf", self.finf)

    def _z(self, s: ArrayLike) -> Array:
        return (self.fp0 / self.finf) * jnp.asarray(s)

    @abc.abstractmethod
    def __call__(self, s: ArrayLike) -> Array:
        """``f(s)``."""

    @abc.abstractmethod
    def d1(self, s: ArrayLike) -> Array:
        """``f'(s)``."""

    @abc.abstractmethod
    def d2(self, s: ArrayLike) -> Array:
        """``f''(s)``."""

    def scaled_d1(self, eta2: Array, inv_r: Array, coef: Array) -> Array:
        """``coef f'(eta2 inv_r)``: the force kernel's bond term; ``inv_r`` (1/m) and ``coef`` are per-offset scalars.

        A family folds them into its own constants (one product per offset, not per bond).
        """
        return coef * self.d1(eta2 * inv_r)

    @property
    @abc.abstractmethod
    def rbar(self) -> Array:
        """Inflection point of ``q -> f(q^2)``: ``f'(rbar^2) + 2 rbar^2 f''(rbar^2) = 0``."""


def _safe_ratio(z: Array) -> Array:
    """``z / (1 + z)`` for ``z >= 0``, finite for ``z = inf``."""
    big = z > 1
    zb, zs = jnp.where(big, z, 1.0), jnp.where(big, 0.0, z)  # each branch sees safe values only
    return jnp.where(big, 1.0 / (1.0 + 1.0 / zb), zs / (1.0 + zs))


class Exponential(AbstractPotential):
    r"""``f(s) = finf (1 - exp(-fp0 s / finf))``; ``rbar^2 = finf / (2 fp0)``.

    ``f'`` and ``f''`` use :func:`peridax.model._exp.exp_neg` (polynomial, no vector division; within 1 ulp of ``exp``).
    """

    def __call__(self, s):
        return -self.finf * jnp.expm1(-self._z(s))

    def d1(self, s):
        return self.fp0 * exp_neg(self._z(s))

    def d2(self, s):
        return -(self.fp0 * self.fp0 / self.finf) * exp_neg(self._z(s))

    def scaled_d1(self, eta2, inv_r, coef):
        return (coef * self.fp0) * exp_neg(eta2 * ((self.fp0 / self.finf) * inv_r))

    @property
    def rbar(self):
        return jnp.sqrt(self.finf / (2.0 * self.fp0))


class Arctan(AbstractPotential):
    r"""De Giorgi's ``f(s) = (2 finf / pi) atan(pi fp0 s / (2 finf))``; ``rbar^2 = 2 finf / (sqrt(3) pi fp0)``."""

    def _x(self, s):
        return (0.5 * math.pi) * self._z(s)

    def __call__(self, s):
        return (2.0 / math.pi) * self.finf * _atan(self._x(s))

    def _branches(self, s):
        """``1 / (1 + x^2)`` and ``x / (1 + x^2)``, written so that ``x^2`` never overflows."""
        x = self._x(s)
        big = x > 1
        xb, xs = jnp.where(big, x, 1.0), jnp.where(big, 0.0, x)  # each branch sees safe values only
        inv = jnp.where(big, (1.0 / xb) / (xb + 1.0 / xb), 1.0 / (1.0 + xs * xs))
        ratio = jnp.where(big, 1.0 / (xb + 1.0 / xb), xs / (1.0 + xs * xs))
        return inv, ratio

    def d1(self, s):
        return self.fp0 * self._branches(s)[0]

    def d2(self, s):
        inv, ratio = self._branches(s)
        return -(math.pi * self.fp0 * self.fp0 / self.finf) * ratio * inv

    @property
    def rbar(self):
        return jnp.sqrt(2.0 * self.finf / (math.sqrt(3.0) * math.pi * self.fp0))


class Rational(AbstractPotential):
    r"""``f(s) = fp0 s / (1 + fp0 s / finf)``; ``rbar^2 = finf / (3 fp0)``."""

    def __call__(self, s):
        return self.finf * _safe_ratio(self._z(s))

    def d1(self, s):
        w = 1.0 / (1.0 + self._z(s))  # not 1 - z / (1 + z): that cancels to 0 for z > 1 / machine epsilon
        return self.fp0 * w * w

    def d2(self, s):
        w = 1.0 / (1.0 + self._z(s))
        return -2.0 * (self.fp0 * self.fp0 / self.finf) * w * w * w

    @property
    def rbar(self):
        return jnp.sqrt(self.finf / (3.0 * self.fp0))


def _atan(x: Array) -> Array:
    """``atan(x)`` through ``asin``: XLA's CPU ``atan`` is wrong when compiled for 512-bit vectors, ``asin`` is right.

    ``atan(t) = asin(t / sqrt(1 + t^2))`` for ``|t| <= 1`` (an argument of at most ``1/sqrt(2)``,
    where ``asin`` is well conditioned), and ``atan(x) = sign(x) pi/2 - atan(1/x)`` beyond.
    """
    big = jnp.abs(x) > 1.0
    t = jnp.where(big, 1.0 / jnp.where(big, x, 1.0), x)  # no 1/0 in the branch not taken (its gradient would be NaN)
    a = jnp.arcsin(t / jnp.sqrt(1.0 + t * t))
    return jnp.where(big, jnp.sign(x) * (0.5 * math.pi) - a, a)


POTENTIALS = {"exponential": Exponential, "arctan": Arctan, "rational": Rational}
