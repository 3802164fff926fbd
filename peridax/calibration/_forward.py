r"""Forward maps: material (or discrete model) -> the constants a measurement sees (docs/physics.md §2, §3).

Every map is a pure, differentiable function of the parameters (``fp0``,
``finf``, the influence coefficients, ``density`` and, for the continuum,
``horizon``). The discrete maps take a :class:`Model` and return what a
simulation on its grid really sees.

* shear modulus ``G = 2 pi fp0 M_2`` (discrete ``G_h = fp0 sum_o w_o |o| h``),
* wave speed ``c_s = sqrt(G / rho)``,
* energy release rate ``G_c = 4 finf M_2`` (discrete ``G_c,h = finf sum_o w_o |o_y| h``),
* critical stretch ``s_c = rbar / sqrt(eps)``: the bond strain ``|eta| / r``
  past which a bond of length ``r = eps`` softens (``|eta| > sqrt(r) rbar``),
* shear strength ``tau_max = max_g tau(g)``: the peak of the shear stress of
  homogeneous shear ``u = g x . e`` (below),
* dispersion ``w(k)`` (continuum: :meth:`Material.dispersion`; discrete:
  :meth:`Model.angular_frequency` along the direction ``e``).

Shear stress of homogeneous shear ``u = g (e . x)``: continuum
``tau(g) = 2 g int_0^1 int_0^{2 pi} J(q) q^2 cos^2(theta) f'(eps q g^2 cos^2 theta) dtheta dq``
(the derivative of ``psi(g)`` of PHYSICS §2; ``tau = G g`` for small ``g``),
discrete ``tau_h(g) = sum_o w_o f'((g e.o h)^2 / (|o| h)) 2 g (e.o h)^2 / (|o| h)``.
Its peak sits at ``g* ~ sqrt(finf / (fp0 eps))`` and is
``tau_max = C sqrt(fp0 finf / eps)`` with ``C`` set by the family of ``f`` and by
``J`` alone, so a strength fixes the horizon once ``G`` and ``G_c`` are known.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _compile
from ..model import Material, Model

_GL_Q, _GL_W = np.polynomial.legendre.leggauss(64)
_GL_Q, _GL_W = 0.5 * (_GL_Q + 1.0), 0.5 * _GL_W
_N_THETA = 128  # midpoint rule on a period of a smooth periodic integrand: spectrally accurate
_THETA = (np.arange(_N_THETA) + 0.5) * (math.pi / _N_THETA)


class Constants(eqx.Module):
    """The measurable constants of a material or discrete model (SI units)."""

    shear_modulus: Float[Array, ""]  # Pa
    wave_speed: Float[Array, ""]  # m/s
    energy_release_rate: Float[Array, ""]  # J/m^2
    critical_strain: Float[Array, ""]  # dimensionless bond strain |eta| / r at critical, for r = eps
    shear_strength: Float[Array, ""]  # Pa


def _material(obj: Material | Model) -> Material:
    if isinstance(obj, Model):
        return obj.material
    if isinstance(obj, Material):
        return obj
    raise TypeError(f"expected a peridax.Material or peridax.Model, got {type(obj).__name__}")


def shear_stress(obj: Material | Model, g: ArrayLike, direction: float = 0.0) -> Array:
    """Shear stress ``tau(g)`` in Pa of homogeneous shear ``u = g (e . x)``, ``e = (cos a, sin a)``.

    ``g`` is the shear strain (dimensionless), any shape. For a :class:`Material`
    the continuum integral (isotropic, ``direction`` unused); for a :class:`Model`
    the stencil sum, which depends on ``direction`` (rad).
    """
    return _stress(obj, jnp.asarray(g), direction)[0]


def _stress(obj: Material | Model, g: Array, direction: float) -> tuple[Array, Array]:
    """``tau(g)`` and ``dtau/dg``, both in closed form from ``f'`` and ``f''``.

    With ``s = g^2 a`` for a bond of weight ``a``: ``tau = 2 g sum a f'(s)`` and
    ``dtau/dg = 2 sum a (f'(s) + 2 s f''(s))`` (the inflection quantity of PHYSICS §3).
    """
    axes: tuple[int, ...]
    if isinstance(obj, Model):
        e = np.array([math.cos(direction), math.sin(direction)])
        proj = jnp.asarray(obj.offsets @ e * obj.grid.spacing)  # e . o h
        a = proj * proj / jnp.asarray(obj.bond_length)
        weight = obj.weights * a
        potential, axes = obj.material.potential, (-1,)
        s = (g * g)[..., None] * a
    else:
        mat = _material(obj)
        q = jnp.asarray(_GL_Q)[:, None]
        c2 = jnp.cos(jnp.asarray(_THETA)) ** 2
        a = mat.horizon * q * c2
        # int_0^{2 pi} dtheta = 2 int_0^pi, midpoint weights pi / N; Gauss weights in q
        weight = (2.0 * math.pi / _N_THETA) * jnp.asarray(_GL_W)[:, None] * mat.influence(q) * q * q * c2
        potential, axes = mat.potential, (-2, -1)
        s = (g * g)[..., None, None] * a
    d1 = potential.d1(s)
    tau = 2.0 * g * jnp.sum(weight * d1, axis=axes)
    slope = 2.0 * jnp.sum(weight * (d1 + 2.0 * s * potential.d2(s)), axis=axes)
    return tau, slope


def _strain_scale(mat: Material) -> Array:
    """``sqrt(finf / (fp0 eps))``: the shear strain where bonds of length ``eps`` reach ``rbar``."""
    return jnp.sqrt(mat.potential.finf / (mat.potential.fp0 * mat.horizon))


@_compile.jit
def peak_strain(obj: Material | Model, direction: float = 0.0) -> Array:
    """Shear strain ``g*`` at the peak of ``tau(g)``, where ``dtau/dg = 0``.

    A grid search in ``log g`` brackets the root of ``dtau/dg``; the Illinois
    (modified regula falsi) iteration then converges to round-off.
    """
    obj = jax.lax.stop_gradient(obj)
    scale = _strain_scale(_material(obj))
    gs = scale * jnp.exp(jnp.linspace(-4.0, 3.0, 141))
    i = jnp.clip(jnp.argmax(_stress(obj, gs, direction)[0]), 1, gs.shape[0] - 2)
    lo, hi = gs[i - 1], gs[i + 1]

    def slope(g):
        return _stress(obj, g, direction)[1]

    def illinois(_, state):
        lo, flo, hi, fhi, side = state
        g = (lo * fhi - hi * flo) / (fhi - flo)
        fg = slope(g)
        left = fg * flo > 0  # the root lies in [g, hi]
        flo_new = jnp.where(left, fg, jnp.where(side == -1, 0.5 * flo, flo))
        fhi_new = jnp.where(left, jnp.where(side == 1, 0.5 * fhi, fhi), fg)
        keep = fhi - flo == 0  # converged exactly: stay
        return (
            jnp.where(keep, lo, jnp.where(left, g, lo)),
            jnp.where(keep, flo, jnp.where(left, fg, flo_new)),
            jnp.where(keep, hi, jnp.where(left, hi, g)),
            jnp.where(keep, fhi, jnp.where(left, fhi_new, fg)),
            jnp.where(left, 1, -1),
        )

    lo, flo, hi, fhi, _ = jax.lax.fori_loop(0, 60, illinois, (lo, slope(lo), hi, slope(hi), 0))
    return jnp.where(jnp.abs(flo) < jnp.abs(fhi), lo, hi)


def shear_strength(obj: Material | Model, direction: float = 0.0) -> Array:
    """Shear strength ``tau_max = max_g tau(g)`` in Pa.

    Differentiable: the maximizer is found without gradient and ``tau`` is
    evaluated there, which is the exact derivative of the maximum (envelope theorem).
    """
    g_star = jax.lax.stop_gradient(peak_strain(obj, direction))
    return shear_stress(obj, g_star, direction)


def shear_modulus(obj: Material | Model) -> Array:
    """``G`` (continuum) or ``G_h`` (discrete) in Pa."""
    return obj.shear_modulus


def energy_release_rate(obj: Material | Model) -> Array:
    """``G_c`` (continuum) or ``G_c,h`` (discrete, crack along x) in J/m^2."""
    return obj.energy_release_rate


def wave_speed(obj: Material | Model) -> Array:
    """``c_s = sqrt(G / rho)`` in m/s (``G_h`` for a model: the long-wave speed on its grid)."""
    return obj.wave_speed


def critical_strain(obj: Material | Model) -> Array:
    """``s_c = rbar / sqrt(eps)``: critical bond strain ``|eta| / r`` of a bond of length ``eps``."""
    mat = _material(obj)
    return mat.potential.rbar / jnp.sqrt(mat.horizon)


def dispersion(obj: Material | Model, k: ArrayLike, direction: float = 0.0) -> Array:
    """Angular frequency ``w(|k|)`` in rad/s for wavenumbers ``k`` (rad/m), any shape.

    A :class:`Model` is probed along ``e = (cos a, sin a)``, ``a = direction``.
    """
    k = jnp.asarray(k)
    if isinstance(obj, Model):
        e = jnp.asarray([math.cos(direction), math.sin(direction)], k.dtype)
        return obj.angular_frequency(k[..., None] * e)
    return _material(obj).dispersion(k)


def constants(obj: Material | Model, direction: float = 0.0) -> Constants:
    """All of :class:`Constants` for a material (continuum) or a model (discrete)."""
    return Constants(
        shear_modulus=shear_modulus(obj),
        wave_speed=wave_speed(obj),
        energy_release_rate=energy_release_rate(obj),
        critical_strain=critical_strain(obj),
        shear_strength=shear_strength(obj, direction),
    )
