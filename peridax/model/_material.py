r"""Continuum constants of the peridynamic material (docs/physics.md §2).

Units (SI): lengths in m, ``density`` in kg/m^3 (energies are per unit
thickness, J/m), ``shear_modulus`` in Pa, ``wave_speed`` in
m/s, ``energy_release_rate`` in J/m^2.

Relation to the source paper (Lipton, "Dynamic brittle fracture as a small
horizon limit of peridynamics"):

* The paper's ``mu = pi f'(0) M_2`` is the coefficient of ``|grad u|^2`` in the
  limit energy, so the limit equation is ``rho u_tt = 2 mu Laplace(u)``. The
  physical shear modulus is therefore ``G = 2 mu = 2 pi f'(0) M_2``, and that
  is what :attr:`Material.shear_modulus` returns.
* The paper states ``G_c = 2 pi f_inf M_2``. The energy of a fully opened
  straight crack computed from ``PD`` is ``2 f_inf int_{|xi|<1} J(|xi|)
  (xi . n)^+ dxi = 4 f_inf M_2`` per unit length (the integral of
  ``|sin theta|`` over a turn is 4, not 2 pi); later work by the same author
  gives the same value. peridax uses ``G_c = 4 f_inf M_2``; a test measures it
  from the discrete energy of an opened crack.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _checks
from ._influence import AbstractInfluence
from ._potentials import AbstractPotential

# Quadrature for the dispersion integral: Gauss-Legendre in q on [0, 1], and the
# trapezoidal rule (exponentially accurate for periodic integrands) in theta for
# 1 - J0(x) = (2/pi) int_0^pi sin^2(x sin(theta)/2) dtheta, which has no
# cancellation at small x.
_GL_Q, _GL_W = np.polynomial.legendre.leggauss(160)
_GL_Q, _GL_W = 0.5 * (_GL_Q + 1.0), 0.5 * _GL_W
_THETA = (np.arange(128) + 0.5) * (math.pi / 128)


class Material(eqx.Module):
    """Potential, influence function, horizon and density: the continuum model.

    Args:
        potential: the bond potential ``f`` (:class:`Exponential`, ...).
        influence: the influence function ``J`` (:class:`Constant`, ...).
        horizon: ``eps`` in m, > 0.
        density: ``rho`` in kg/m^3 (c_s = sqrt(G / rho) with G in Pa), > 0.
    """

    potential: AbstractPotential
    influence: AbstractInfluence
    horizon: Float[Array, ""] = eqx.field(converter=_checks.as_array("horizon"))
    density: Float[Array, ""] = eqx.field(converter=_checks.as_array("density"), default=1.0)

    def __check_init__(self):
        if not isinstance(self.potential, AbstractPotential):
            raise TypeError(f"potential must be a peridax potential (Exponential, Arctan, Rational), got {self.potential!r}")
        if not isinstance(self.influence, AbstractInfluence):
            raise TypeError(
                f"influence must be a peridax influence function (Constant, Linear, Polynomial), got {self.influence!r}"
            )
        _checks.positive("horizon", self.horizon)
        _checks.positive("density", self.density)

    @property
    def shear_modulus(self) -> Array:
        """``G = 2 pi f'(0) M_2`` in Pa (twice the paper's ``mu``)."""
        return 2.0 * math.pi * self.potential.fp0 * self.influence.moment(2)

    @property
    def wave_speed(self) -> Array:
        """Shear wave speed ``c_s = sqrt(G / rho)`` in m/s."""
        return jnp.sqrt(self.shear_modulus / self.density)

    @property
    def energy_release_rate(self) -> Array:
        """``G_c = 4 f_inf M_2`` in J/m^2 (the paper's ``2 pi f_inf M_2`` is a slip; see module doc)."""
        return 4.0 * self.potential.finf * self.influence.moment(2)

    def dispersion(self, k: ArrayLike) -> Array:
        r"""Angular frequency ``w(|k|)`` (rad/s) of the linearized continuum model.

        ``rho w^2 = (8 pi f'(0) / eps^2) int_0^1 J(q) (1 - J0(|k| eps q)) dq``, which
        tends to ``G |k|^2`` as ``eps |k| -> 0``. ``k`` in rad/m, any shape;
        relative accuracy about 1e-12 for ``eps |k| <= 100`` in float64.
        """
        _checks.finite("k", k)
        k = jnp.abs(jnp.asarray(k))
        x = (k * self.horizon)[..., None, None] * jnp.asarray(_GL_Q)[:, None] * jnp.sin(jnp.asarray(_THETA))
        one_minus_j0 = (2.0 / 128) * jnp.sum(jnp.sin(0.5 * x) ** 2, axis=-1)
        integral = jnp.sum(jnp.asarray(_GL_W) * self.influence(jnp.asarray(_GL_Q)) * one_minus_j0, axis=-1)
        omega2 = 8.0 * math.pi * self.potential.fp0 * integral / (self.horizon**2 * self.density)
        return jnp.sqrt(omega2)

    def critical_stretch(self, r: ArrayLike) -> Array:
        """``sqrt(r) * rbar`` in m: a bond of length ``r`` (m, >= 0) is past critical when ``|eta|`` exceeds it."""
        _checks.finite("r", r, minimum=0.0)
        return jnp.sqrt(jnp.asarray(r)) * self.potential.rbar
