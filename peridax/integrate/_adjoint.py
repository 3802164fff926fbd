r"""Reverse mode through the force by forward-mode products: the force of :class:`~peridax.integrate.SymmetricAdjoint`.

The force is minus the gradient of the discrete energy, ``F(u; theta) = -grad_u PD_h(u; theta) / h^2``,
so its Jacobian ``dF/du = -Hess PD_h / h^2`` is symmetric (rows and columns off ``D`` are zero:
``F`` vanishes there and does not read ``u`` there). The cotangent a reverse pass needs,
``(dF/du)^T lam``, is therefore the forward-mode product ``(dF/du) lam``, a stencil sum like the
force itself, where JAX's own transpose scatters a field per offset back into the padded grid.

Per bond, with ``s = eta^2 / r``, ``g = f'(s)`` and ``c = 4 w_o / r``, the force term is
``c g eta``; the pass accumulates ``c (g + 2 s f''(s)) (lam(x + o) - lam(x))`` (the ``u``
cotangent) and, for each perturbed scalar ``theta_k`` of the potential, ``c eta dg/dtheta_k``
(so that ``theta_bar_k = sum_x lam dF/dtheta_k``), with ``f''`` and ``dg/dtheta`` from one JVP
of ``f'`` per bond. The weights ``w_o`` (areas, influence, horizon) enter every offset; when
they are differentiated their path goes through JAX's reverse mode. The density is not read.
Measured (``benchmarks/gradient.py --kernels-only``): the force's VJP costs 2.4x a force this way against 7.4x.

``jax.custom_vjp`` rules out forward mode: ``jax.jvp``/``jax.jacfwd`` through a run with
``adjoint=SymmetricAdjoint()`` are refused (:mod:`peridax.integrate._adjoints`); use
``AutodiffAdjoint()`` or ``FusedAdjoint()`` for those.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from ..model import Model, cast_floating
from . import _fused

symmetric_force = eqx.filter_custom_vjp(_fused.force_of)  # its reverse-mode rule: the symmetric Jacobian


@symmetric_force.def_fwd
def _fwd(perturbed, primals):
    model, u = primals
    return model.force(u), None


@symmetric_force.def_bwd
def _bwd(residuals, lam, perturbed, primals):
    model, u = primals
    flags, u_flag = perturbed
    lam = jnp.asarray(lam, u.dtype)
    if model.grid.is_masked:  # dF/du has zero rows and columns off D: project the cotangent first
        lam = jnp.where(jnp.asarray(model.grid.mask), lam, 0.0)
    nothing = jax.tree.map(lambda _: False, flags)
    weight_spec = weights_spec(flags)
    u_bar, potential_bar = _cotangents(model, u, lam, flags.material.potential)
    model_bar = eqx.tree_at(
        lambda m: m.material.potential, eqx.filter(model, nothing), potential_bar, is_leaf=lambda x: x is None
    )
    if any(jax.tree.leaves(weight_spec)):  # w_o (areas, influence, horizon): JAX's reverse mode for that path
        weights, rest = eqx.partition(model, weight_spec)
        (weights_bar,) = jax.vjp(lambda w: eqx.combine(w, rest).force(u), weights)[1](lam)
        model_bar = eqx.combine(weights_bar, model_bar)
    return model_bar, (u_bar if u_flag else None)


def weights_spec(flags):
    """The perturbed leaves among ``flags`` (a model's) that the force reads besides the potential: areas, influence, horizon."""
    return eqx.tree_at(
        lambda m: (m.material.potential, m.material.density),
        flags,
        (jax.tree.map(lambda _: False, flags.material.potential), False),
    )


def _cotangents(model: Model, u, lam, flags):
    """``((dF/du) lam, sum_x lam dF/dtheta)`` in one pass; ``theta``: the potential's leaves marked in ``flags``."""
    dtype = u.dtype
    perturbed, rest = eqx.partition(cast_floating(model.material.potential, dtype), flags)
    theta, unravel = ravel_pytree(perturbed)

    def d1(t, s):  # f'(s) with the perturbed parameters t
        return eqx.combine(unravel(t), rest).d1(s)

    bonds = model.bonds
    w = model.weights.astype(dtype)
    basis = jnp.eye(theta.size + 1, theta.size, k=-1, dtype=dtype)  # direction 0: s; then theta_1..P
    ds_dir = jnp.eye(theta.size + 1, 1, dtype=dtype)[:, 0]

    def bond(eta, eta_lam, w_o, inv_r, *factors):
        s = eta * eta * inv_r
        # g = f'(s) and its derivatives in s and in each theta_k: one primal, P + 1 tangents
        g, derivatives = jax.vmap(lambda dt, ds: jax.jvp(d1, (theta, s), (dt, ds * jnp.ones_like(s))), out_axes=(None, 0))(
            basis, ds_dir
        )
        c = 4.0 * w_o * inv_r
        for factor in factors:
            c = c * factor
        return (c * (g + 2.0 * s * derivatives[0]) * eta_lam, [c * eta * d for d in derivatives[1:]])

    fields = (bonds.padded(u, None), bonds.padded(lam, None))
    init = (jnp.zeros(u.shape, dtype), [jnp.zeros(u.shape, dtype) for _ in range(theta.size)])
    u_bar, d_theta = bonds.sum(fields, bond, (w,) + bonds.per_offset(dtype), bonds.masks(dtype), init)
    u_bar = bonds.restrict(u_bar)
    theta_bar = jnp.stack([jnp.sum(lam * d) for d in d_theta]) if d_theta else jnp.zeros((0,), dtype)
    potential = model.material.potential
    return u_bar, jax.tree.map(lambda bar, p: bar.astype(p.dtype), unravel(theta_bar), eqx.filter(potential, flags))
