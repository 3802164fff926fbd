r"""Reverse mode by stepping back: :class:`~peridax.integrate.ReversibleAdjoint`.

Velocity Verlet is time-reversible. With ``p_n = v_n + dt/2 a_n`` (the half-step velocity
after step ``n``) one step is ``u_{n+1} = u_n + dt p_n``, ``a_{n+1} = M (F(u_{n+1}) + b) / rho``,
``p_{n+1} = p_n + dt a_{n+1}`` (``M``: the mask of ``D``), so the backward sweep recovers

    p_n = p_{n+1} - dt a_{n+1},    u_n = u_{n+1} - dt p_n

from the state at a save instead of storing or recomputing the steps between saves. Each
step back needs ``F(u_{n+1})`` (for ``a_{n+1}``) and, for the cotangents, ``J lam_n``
with ``J = dF/du`` at the same ``u_{n+1}``: one bond pass
(:func:`peridax.integrate._fused.force_and_product`). With ``(u_bar, v_bar, a_bar)`` the
cotangents of step ``n + 1``'s state and ``h = dt / 2``:

    lam_n = M (a_bar + h v_bar) / rho,    p_bar = v_bar + dt (u_bar + J lam_n),
    (u_bar, v_bar, a_bar)_n = (u_bar + J lam_n, p_bar, h p_bar),

and the parameters collect ``sum_x lam_n dF/dtheta`` (:mod:`peridax.integrate._fused`),
``rho_bar -= (a_bar + h v_bar) . a_{n+1} / rho``, ``b_bar += lam_n`` (a constant body force)
and, when ``dt`` is differentiated, ``dt_bar += p_bar . a_n / 2 + (u_bar + J lam_n) . p_n
+ v_bar . a_{n+1} / 2``. The weights (areas, influence, horizon) take JAX's VJP of the
force at each step (costly; only when they are differentiated).

Round-off: the states of the backward sweep are not bit for bit the forward ones (``p_n``
and ``u_n`` are rounded again); each save restarts the sweep from the exact saved state,
so the drift grows over one save chunk only. ``tests/test_adjoint.py`` bounds the
gradient's difference from ``AutodiffAdjoint()``. Runs that are not reversible are
refused (:meth:`ReversibleAdjoint.check <peridax.integrate.ReversibleAdjoint.check>`): irreversible
bonds (the history forgets) and moving collars (use ``AutodiffAdjoint()``), time-dependent
body forces (not implemented here; use ``SymmetricAdjoint()``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from . import _adjoint, _fused


def advance(stepper, state, first: Array, count: int):
    """``count`` steps of ``stepper`` from ``state`` at step ``first``; reverse mode steps back (see the module doc)."""
    return _advance((stepper, state), first, count)


def _forward(stepper, state, first, count):
    return jax.lax.scan(lambda s, n: (stepper.step(s, n), None), state, first + jnp.arange(count))[0]


@eqx.filter_custom_vjp
def _advance(primals, first, count):
    stepper, state = primals
    return _forward(stepper, state, first, count)


@_advance.def_fwd
def _advance_fwd(perturbed, primals, first, count):
    stepper, state = primals
    out = _forward(stepper, state, first, count)
    return out, (out.u, out.v, out.a)


@_advance.def_bwd
def _advance_bwd(residuals, out_bar, perturbed, primals, first, count):
    stepper, state = primals
    flags = perturbed[0]
    model, body, dt = stepper.term.model, stepper.term.body, stepper.dt
    u, v, a = residuals
    zeros = jnp.zeros_like(u)
    bars = tuple(zeros if x is None else x for x in (out_bar.u, out_bar.v, out_bar.a))
    sums = _Sums.zeros(model, flags, body, u.dtype)
    carry = (u, v + 0.5 * dt * a, bars, sums, None if sums.dt is None else zeros)
    (_, _, (u_bar, v_bar, a_bar), sums, last), _ = jax.lax.scan(
        lambda c, _: (_step_back(stepper, flags, c), None), carry, None, length=count
    )
    if sums.dt is not None:  # the deferred p_bar . a_0 / 2 of the first step
        sums = eqx.tree_at(lambda s: s.dt, sums, sums.dt + 0.5 * jnp.sum(last * state.a))
    state_bar = jax.tree.map(lambda _: None, state)
    state_bar = eqx.tree_at(
        lambda s: (s.u, s.v, s.a, s.load_work, s.collar_work),
        state_bar,
        (u_bar, v_bar, a_bar, out_bar.load_work, out_bar.collar_work),
        is_leaf=lambda x: x is None,
    )
    return sums.stepper_bar(stepper, flags), state_bar


class _Sums(eqx.Module):
    """What the backward sweep accumulates for the stepper's parameters (``None``: not differentiated)."""

    potential: tuple | None  # (fp0_bar, finf_bar)
    density: Array | None
    body: Array | None
    dt: Array | None
    weights: object | None  # cotangent of the model's weights path (JAX's VJP)

    @staticmethod
    def zeros(model, flags, body, dtype) -> _Sums:
        zero = jnp.zeros((), dtype)
        term = flags.term
        potential = (zero, zero) if any(jax.tree.leaves(term.model.material.potential)) else None
        weights = _adjoint.weights_spec(term.model)
        return _Sums(
            potential,
            zero if term.model.material.density else None,
            jnp.zeros_like(body) if body is not None and term.body else None,
            zero if flags.dt else None,
            jax.tree.map(jnp.zeros_like, eqx.filter(model, weights)) if any(jax.tree.leaves(weights)) else None,
        )

    def add(self, model, flags, u1, lam, potential, a_total, a1, rho, dt_terms) -> _Sums:
        """These sums after one step back at ``u_{n+1} = u1`` with ``lam_n = lam`` (the module doc's formulas)."""
        weights = self.weights
        if weights is not None:
            params, rest = eqx.partition(model, _adjoint.weights_spec(flags.term.model))
            (pulled,) = jax.vjp(lambda w: eqx.combine(w, rest).force(u1), params)[1](lam)
            weights = jax.tree.map(jnp.add, weights, pulled)
        return _Sums(
            None if self.potential is None else (self.potential[0] + potential[0], self.potential[1] + potential[1]),
            None if self.density is None else self.density - jnp.sum(a_total * a1) / rho,
            None if self.body is None else self.body + lam,
            None if self.dt is None else self.dt + sum(jnp.sum(x * y) for x, y in dt_terms),
            weights,
        )

    def stepper_bar(self, stepper, flags):
        """The cotangent of ``stepper`` (the structure of ``stepper``, ``None`` where nothing flows)."""
        model = stepper.term.model
        bar = jax.tree.map(lambda _: None, stepper)
        if self.weights is not None:
            bar = eqx.tree_at(lambda s: s.term.model, bar, self.weights, is_leaf=lambda x: x is None)
        replace = []
        if self.potential is not None:
            p, pf = model.material.potential, flags.term.model.material.potential
            replace += [(lambda s: s.term.model.material.potential.fp0, self.potential[0].astype(p.fp0.dtype), pf.fp0)]
            replace += [(lambda s: s.term.model.material.potential.finf, self.potential[1].astype(p.finf.dtype), pf.finf)]
        if self.density is not None:
            replace.append((lambda s: s.term.model.material.density, self.density.astype(model.material.density.dtype), True))
        if self.body is not None:
            replace.append((lambda s: s.term.body, self.body, True))
        if self.dt is not None:
            replace.append((lambda s: s.dt, self.dt, True))
        for where, value, wanted in replace:
            if wanted:
                bar = eqx.tree_at(where, bar, value, is_leaf=lambda x: x is None)
        return bar


def _step_back(stepper, flags, carry):
    """One step back: from ``(u_{n+1}, p_{n+1})`` and the cotangents of step ``n + 1`` to those of step ``n``."""
    u1, p1, (u_bar, v_bar, a_bar), sums, pending = carry
    term, dt, h = stepper.term, stepper.dt, 0.5 * stepper.dt
    model, mask = term.model, term.in_body
    rho = term.density(u1.dtype)
    a_total = a_bar + h * v_bar
    lam = a_total / rho if mask is None else jnp.where(mask, a_total / rho, 0.0)
    if _fused.scaling_family(model):
        force, product = _fused.force_and_product(model, u1, lam)
        potential = _fused.potential_cotangents(model, u1, lam, force, product)
    else:  # another potential: the force, and the generic cotangent pass
        force = model.force(u1)
        product, potential_bar = _adjoint._cotangents(model, u1, lam, jax.tree.map(lambda _: True, model.material.potential))
        potential = (potential_bar.fp0, potential_bar.finf)
    a1 = stepper.acceleration(force, term.load(stepper.time(jnp.asarray(0))))  # b: None or constant (checked)
    p0 = p1 - dt * a1
    u0 = u1 - dt * p0
    u_total = u_bar + product
    p_bar = v_bar + dt * u_total
    dt_terms = [] if pending is None else [(u_total, p0), (0.5 * v_bar, a1), (0.5 * pending, a1)]
    sums = sums.add(model, flags, u1, lam, potential, a_total, a1, rho, dt_terms)
    return (u0, p0, (u_total, p_bar, h * p_bar), sums, None if sums.dt is None else p_bar)
