r"""The force and its derivatives in one bond pass: the kernels of ``ReversibleAdjoint`` and ``FusedAdjoint``.

Per bond, with ``s = eta^2 / r``, ``c = 4 w_o / r`` (times the bond's masks), ``g = f'(s)`` and
``q = s f''(s)``, one evaluation of ``c g`` and of its derivative along ``eta^2`` (one
exponential for :class:`peridax.Exponential`) gives the stencil sums

    F = sum_o c g eta,    J t = (dF/du) t = sum_o c (g + 2 q) (t(x + o) - t(x)),    Q = sum_o c q eta.

Every family is ``f(s) = finf Phi(fp0 s / finf)`` (:mod:`peridax.model._potentials`), so
``dg/dfp0 = (g + q) / fp0`` and ``dg/dfinf = -q / finf``:

    dF/dfp0 = (F + Q) / fp0,    dF/dfinf = -Q / finf,

and no per-parameter field is needed. ``J`` is symmetric (``F = -grad PD_h / h^2``) and
``J u = F + 2 Q``, so the reverse-mode cotangents ``sum_x lam dF/dtheta`` need only
``lam . F`` and ``lam . Q = (u . J lam - lam . F) / 2``.

XLA's CPU backend gives each output field of a loop its own fusion, which recomputes the
bond's exponential; a complex field is one output, so :func:`packed` returns two real sums
as the real and imaginary parts of one complex sum (``F + i J lam`` costs 1.5 force
evaluations, two real fields 2.1: ``benchmarks/gradient.py --kernels-only``). The weights
``w_o`` (areas, influence, horizon) keep JAX's own rules.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ..model import POTENTIALS, Model, cast_floating


def packed(model: Model, u: Array, t: tuple, alpha: tuple, beta: tuple) -> Array:
    """``S_re + i S_im``, ``S_k = J t_k + alpha_k F + beta_k Q`` (Pa/m), in one bond pass.

    ``t``, ``alpha``, ``beta``: pairs (real part, imaginary part) of fields ``(nx, ny)`` and
    scalars; ``None`` for a term that is absent (so that it costs nothing).
    """
    dtype = u.dtype
    potential, w = cast_floating((model.material.potential, model.weights), dtype)
    bonds = model.bonds
    inv_length, *intact = bonds.per_offset(dtype)
    present = [k for k in (0, 1) if t[k] is not None]

    def bond(eta, *rest):
        etas_t, (w_o, inv_r), factors = rest[: len(present)], rest[len(present) : len(present) + 2], rest[len(present) + 2 :]
        c = 4.0 * w_o * inv_r
        for factor in factors:
            c = c * factor
        eta2 = eta * eta
        cg, cq = jax.jvp(lambda e2: potential.scaled_d1(e2, inv_r, c), (eta2,), (eta2,))  # (c g, c q): d f' = f'' s
        stiffness = cg + 2.0 * cq
        parts = []
        for k in (0, 1):
            part = stiffness * etas_t[present.index(k)] if k in present else None
            for scale, value in ((alpha[k], cg), (beta[k], cq)):
                if scale is not None:
                    term = (scale * value) * eta
                    part = term if part is None else part + term
            parts.append(jnp.zeros_like(eta) if part is None else part)
        return jax.lax.complex(*parts)

    fields = (bonds.padded(u, None),) + tuple(bonds.padded(t[k], None) for k in present)
    complex_dtype = jnp.result_type(dtype, jnp.complex64)
    total = bonds.sum(fields, bond, (w, inv_length) + tuple(intact), bonds.masks(dtype), jnp.zeros(u.shape, complex_dtype))
    return bonds.restrict(total)


def force_and_product(model: Model, u: Array, lam: Array) -> tuple[Array, Array]:
    """``(F(u), (dF/du) lam)`` in Pa/m in one bond pass (``lam``: a field ``(nx, ny)``)."""
    out = packed(model, u, (None, lam), (1.0, None), (None, None))
    return jnp.real(out), jnp.imag(out)


def scaling_family(model: Model) -> bool:
    """Whether the potential is one of peridax's families ``finf Phi(fp0 s / finf)`` (the identities above hold)."""
    return type(model.material.potential) in tuple(POTENTIALS.values())


def potential_cotangents(model: Model, u: Array, lam: Array, force: Array, product: Array) -> tuple[Array, Array]:
    """``(sum_x lam dF/dfp0, sum_x lam dF/dfinf)`` from ``lam . F`` and ``lam . Q = (u . J lam - lam . F) / 2``.

    ``force = F(u)``, ``product = J lam``; ``lam`` zero off ``D``.
    """
    p = cast_floating(model.material.potential, u.dtype)
    lam_f = jnp.sum(lam * force)
    lam_q = 0.5 * (jnp.sum(model.bonds.restrict(u) * product) - lam_f)
    return (lam_f + lam_q) / p.fp0, -lam_q / p.finf


def force_of(primals: tuple[Model, Array]) -> Array:
    """``model.force(u)`` for ``primals = (model, u)``: the function both custom rules wrap."""
    model, u = primals
    return model.force(u)


fused_force = eqx.filter_custom_jvp(force_of)  # its JVP rule: the force and its tangent in one packed pass


@fused_force.def_jvp
def _fused_jvp(primals, tangents):
    ((model, u),), ((model_t, u_t),) = primals, tangents
    if not scaling_family(model):  # a potential of another form: JAX's own rule
        return eqx.filter_jvp(lambda m, u: m.force(u), (model, u), (model_t, u_t))
    potential_t = None if model_t is None else model_t.material.potential
    alpha, beta = _scales(model, potential_t, u.dtype)
    force, tangent = _force_and_tangent(model, u, jnp.zeros_like(u) if u_t is None else u_t, alpha, beta)
    return force, tangent + _weights_tangent(model, model_t, u)


def _scales(model: Model, potential_t, dtype) -> tuple[Array, Array]:
    """``(alpha, beta)`` with ``dF/dtheta . theta_t = alpha F + beta Q``: ``alpha = fp0_t / fp0``, ``beta = alpha - finf_t / finf``."""
    p = cast_floating(model.material.potential, dtype)
    zero = jnp.zeros((), dtype)
    fp0_t = zero if potential_t is None or potential_t.fp0 is None else potential_t.fp0.astype(dtype)
    finf_t = zero if potential_t is None or potential_t.finf is None else potential_t.finf.astype(dtype)
    alpha = fp0_t / p.fp0
    return alpha, alpha - finf_t / p.finf


@jax.custom_batching.custom_vmap
def _force_and_tangent(model, u, u_t, alpha, beta):
    """``(F, J u_t + alpha F + beta Q)``: one packed pass; under ``vmap`` over tangents, two tangents per pass."""
    return _one_tangent(model, u, u_t, alpha, beta)


@_force_and_tangent.def_vmap
def _force_and_tangents(axis_size, in_batched, model, u, u_t, alpha, beta):
    """``B`` stacked tangents: the first beside ``F`` (imaginary part), then two per pass (real and imaginary)."""
    args = (model, u, u_t, alpha, beta)
    if any(jax.tree.leaves(in_batched[:2])):  # a batch of primal states (a sweep's members): one pass per member
        axes = jax.tree.map(lambda b: 0 if b else None, in_batched)
        return jax.vmap(_one_tangent, in_axes=axes)(*args), (True, True)
    u_t, alpha, beta = (x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x)) for x, b in zip(args[2:], in_batched[2:]))
    force, first = _one_tangent(model, u, u_t[0], alpha[0], beta[0])
    tangents = [first]
    for k in range(1, axis_size, 2):
        two = k + 1 < axis_size
        pair = packed(
            model,
            u,
            (u_t[k], u_t[k + 1] if two else None),
            (alpha[k], alpha[k + 1] if two else None),
            (beta[k], beta[k + 1] if two else None),
        )
        tangents += [jnp.real(pair), jnp.imag(pair)] if two else [jnp.real(pair)]
    return (force, jnp.stack(tangents)), (False, True)


def _one_tangent(model, u, u_t, alpha, beta):
    out = packed(model, u, (None, u_t), (1.0, alpha), (None, beta))
    return jnp.real(out), jnp.imag(out)


def _weights_tangent(model: Model, model_t, u: Array):
    """``dF/dw . w_t`` by JAX's JVP for the tangents of what the force reads besides the potential (areas, influence,
    horizon); 0 when there are none (the density is not read)."""
    if model_t is None:
        return 0.0
    is_none = lambda x: x is None  # noqa: E731
    no_potential = jax.tree.map(lambda _: None, model_t.material.potential, is_leaf=is_none)
    rest_t = eqx.tree_at(lambda m: (m.material.potential, m.material.density), model_t, (no_potential, None), is_leaf=is_none)
    if not jax.tree.leaves(rest_t):
        return 0.0
    return eqx.filter_jvp(lambda m: m.force(u), (model,), (rest_t,))[1]
