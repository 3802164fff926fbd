r"""Explicit dynamics ``rho u_tt = F(u) + b`` of one :class:`Model`: :func:`simulate` (docs/physics.md §1, §5).

A thin wrapper: the inputs are validated here, once, before any work; the run is
:func:`peridax.integrate._stepper.solve` over a :class:`peridax.integrate._terms.ModelTerm` (the model's force
with its body force, moving collar and, for irreversible runs, the per-bond history),
compiled as one program. See :mod:`peridax.integrate._stepper` for the scheme, the energy
bookkeeping and run health.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import _checks, _compile
from ..model import Model, check_run_memory
from . import _adjoints
from ._adjoints import AbstractAdjoint
from ._solution import CHECKS, RunError, Solution, report
from ._stepper import MAX_ENERGY_RESIDUAL, Limits, Rigid, check_save, solve
from ._terms import ModelTerm

__all__ = ["CHECKS", "MAX_ENERGY_RESIDUAL", "RunError", "RunOptions", "Solution", "simulate"]

BodyForce = None | ArrayLike | Callable[[Array, Array], Array]

# the former string spellings of the adjoints (peridax.integrate._adjoints)
ADJOINTS = tuple(_adjoints.BY_NAME)


def simulate(
    model: Model,
    u0: Float[ArrayLike, "nx ny"],
    v0: Float[ArrayLike, "nx ny"],
    *,
    dt: float | Array,
    steps: int,
    save_every: int = 1,
    body_force: BodyForce = None,
    boundary_displacement: Callable[[Array, Array], Array] | None = None,
    allow_unstable: bool = False,
    throw: bool = True,
    max_displacement: float | None = None,
    max_energy_residual: float | None = MAX_ENERGY_RESIDUAL,
    irreversible: bool = False,
    start_step: int = 0,
    adjoint: str | AbstractAdjoint = "autodiff",
    history0: ArrayLike | None = None,
) -> Solution:
    """Integrate ``rho u_tt = F(u) + b(t, x)`` with velocity Verlet for ``steps`` steps of ``dt``.

    Args:
        model: the discrete :class:`Model`.
        u0, v0: initial displacement (m) and velocity (m/s), shape ``grid.shape``.
        dt: time step in s, ``0 < dt <= model.stable_time_step()`` unless ``allow_unstable``.
        steps: number of steps, >= 1.
        save_every: steps between saves; must divide ``steps``.
        body_force: ``None``, an array ``(nx, ny)`` (constant in time), or a callable
            ``b(t, x)`` of time and node positions ``(nx, ny, 2)``, in N/m^3 (force per unit area).
        boundary_displacement: for ``"dirichlet"`` grids, a callable ``g(t, x)`` giving the
            collar's displacement at positions ``model.collar_coordinates()``; zero when ``None``.
        allow_unstable: permit ``dt`` above the stable step (for stability studies).
        throw: raise :class:`RunError` at the end when a check failed, naming the first bad
            step, its time and the quantity; with ``throw=False`` they are in
            ``Solution.first_bad_step``, ``bad_check`` (index into ``CHECKS``) and ``bad_value``,
            per member under ``vmap`` (``Solution.raise_if_bad()`` raises later). Under an
            outer ``jit``/``vmap`` a failure raises through ``eqx.error_if``.
        max_displacement: optional bound on ``max |u|`` (m), checked every step; ``None`` or
            ``math.inf``: off.
        max_energy_residual: bound on ``|energy_residual|``, relative to the energy put in up to
            that save (``Solution.energy_scale``, which a runaway cannot inflate), checked at every
            save: the step named is the first save past it. Default ``MAX_ENERGY_RESIDUAL`` = 1.0
            (docs/stability.md, "The energy alarm"); ``None`` or ``math.inf`` turns it off (and
            spares the energies at saves that do not keep them).
        irreversible: carry a per-bond history so that bonds past critical stay softened
            (:mod:`peridax.model._irreversible`); ``Solution.dissipated`` and ``Solution.history`` are set.
        start_step: index ``n0 >= 0`` of the first step, so that time runs as ``t = (n0 + n) dt``
            (loads, saves and reported steps included): a run continued from the state at
            step ``n0`` computes exactly what the run that got there would (chunked runs, restarts).
            Traced, so changing it does not recompile.
        history0: initial per-bond history ``kappa`` ``(K, nx, ny)`` of an irreversible run
            (``Solution.history`` of the run that got to ``u0``); zero (no bond broken) when ``None``.
            Needs ``irreversible=True``.
        adjoint: how derivatives go through the run, an adjoint object of :mod:`peridax.integrate`
            or its former string: :class:`AutodiffAdjoint` (``"autodiff"``: JAX's own rules; forward and
            reverse mode; every run); :class:`SymmetricAdjoint` (``"symmetric"``: reverse mode only, the
            cotangent of each force evaluation a forward-mode product since ``dF/du`` is symmetric);
            :class:`ReversibleAdjoint` (``"reversible"``: reverse mode only, velocity Verlet stepped back
            from each save, ``p_n = p_{n+1} - dt a_{n+1}``, ``u_n = u_{n+1} - dt p_n`` with
            ``p = v + dt a / 2``, nothing stored between saves); :class:`FusedAdjoint` (``"fused"``:
            forward mode only, the force's JVP rule computes two tangents per bond pass).
            ``benchmarks/gradient.py`` measures each. An adjoint refuses (``ValueError`` naming it,
            the feature and what to use instead) a run its rule does not cover: ``irreversible=True``
            and a ``boundary_displacement`` under all but ``AutodiffAdjoint``, a time-dependent
            ``body_force`` under ``ReversibleAdjoint``; and the mode it has no rule for.

    Returns:
        A :class:`Solution` with saves at steps ``0, save_every, ..., steps``.
    """
    options = RunOptions.of(locals())
    return execute(model, prepare(model, u0, v0, dt=dt, steps=steps, save_every=save_every, options=options), options)


@dataclasses.dataclass(frozen=True, eq=False)
class RunOptions:
    """The options of a run beyond its model, initial data and time grid: :func:`simulate`'s keyword arguments.

    Each entry point builds one from its own keyword arguments (only those it can honour) and
    hands it to :func:`prepare`, which checks every option once; meanings, units and ranges
    as in :func:`simulate`.
    """

    body_force: BodyForce = None
    boundary_displacement: Callable[[Array, Array], Array] | None = None
    allow_unstable: bool = False
    throw: bool = True
    max_displacement: float | None = None
    max_energy_residual: float | None = MAX_ENERGY_RESIDUAL
    irreversible: bool = False
    start_step: int = 0
    adjoint: str | AbstractAdjoint = "autodiff"
    history0: ArrayLike | None = None

    @classmethod
    def of(cls, arguments: Mapping[str, Any], **given: Any) -> RunOptions:
        """Every option from ``given`` or else from ``arguments``, an entry point's ``locals()`` (its arguments by name).

        An entry point whose signature lists an option under its own name passes it on this way; one
        that sets an option itself passes it in ``given``. An option found in neither is a
        ``TypeError`` (a parameter renamed without its field).
        """
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [name for name in names if name not in given and name not in arguments]
        if missing:
            raise TypeError(f"RunOptions.of: no value for {missing}")
        return cls(**{name: given[name] if name in given else arguments[name] for name in names})


class Run(eqx.Module):
    """The validated inputs of one run, converted to the run's dtype (what :func:`prepare` returns)."""

    u0: Array
    v0: Array
    dt: Array
    body: Any
    limits: Limits
    history0: Array | None
    n0: Array
    n_saves: int = eqx.field(static=True)
    save_every: int = eqx.field(static=True)
    adjoint: AbstractAdjoint = eqx.field(static=True)
    path: str = eqx.field(static=True)  # the entry point it was asked on


def prepare(model, u0, v0, *, dt, steps, save_every=1, options: RunOptions, path: str = "simulate") -> Run:
    """Every check of a run of ``model`` on the path ``path``, in one place, before any work; the inputs in the run's dtype."""
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    for name, flag in (
        ("allow_unstable", options.allow_unstable),
        ("throw", options.throw),
        ("irreversible", options.irreversible),
    ):
        _checks.flag(name, flag)
    shape = model.grid.shape
    dtype = _checks.run_dtype({"u0": u0, "v0": v0})
    _checks.field("u0", u0, shape)
    _checks.field("v0", v0, shape)
    steps, save_every = _checks.steps_and_saves(steps, save_every)
    dt = _checks.time_step(dt, dtype)
    start_step = _checks.integer("start_step", options.start_step, minimum=0)
    adjoint = _adjoints.of(options.adjoint, path)
    adjoint.check(options, path)
    if path == "simulate":  # saves u, v each time; the sweeps and decomposed runs check their own memory
        check_run_memory(model.grid, jnp.dtype(dtype).itemsize, steps // save_every, fields_per_save=2)
    body = _body(model, options.body_force, dtype)
    _collar(model, options.boundary_displacement, dtype)
    if not options.allow_unstable:
        _checks.stable_step(dt, lambda: stable_time_step(model), path, reads=model)
    limits = Limits.make(options.max_displacement, options.max_energy_residual, dtype)
    hist = _initial_history(model, options.history0, options.irreversible, dtype)
    u0, v0 = jnp.asarray(u0, dtype), jnp.asarray(v0, dtype)
    n0 = jnp.asarray(start_step)
    return Run(u0, v0, jnp.asarray(dt, dtype), body, limits, hist, n0, steps // save_every, save_every, adjoint, path)


def execute(model: Model, run: Run, options: RunOptions) -> Solution:
    """The compiled run of ``model`` from a prepared ``run`` (:func:`prepare`), reported as ``options.throw`` asks."""
    with run.adjoint.serving(run.path):
        sol = _solve_jit(
            model,
            run.u0,
            run.v0,
            run.dt,
            run.body,
            options.boundary_displacement,
            run.n_saves,
            run.save_every,
            run.limits,
            run.history0,
            run.n0,
            run.adjoint,
            "state",
        )
    return report(sol, options.throw)


def _body(model: Model, body_force, dtype):
    """``body_force`` checked: ``None``, a finite ``(nx, ny)`` array, or a callable of that shape (by ``eval_shape``)."""
    shape = model.grid.shape
    if body_force is None:
        return None
    if callable(body_force):
        _checks.returns_shape(
            "body_force",
            body_force,
            shape,
            (jnp.zeros((), dtype), jnp.zeros(shape + (2,), dtype)),
            "b(t, x) with x the node positions (nx, ny, 2)",
        )
        return body_force
    _checks.field("body_force", body_force, shape)
    return jnp.asarray(body_force, dtype)


def _collar(model: Model, boundary_displacement, dtype) -> None:
    if boundary_displacement is None:
        return
    if model.grid.boundary != "dirichlet":
        raise ValueError(f"boundary_displacement needs a 'dirichlet' grid; this grid is {model.grid.boundary!r}")
    if not callable(boundary_displacement):
        raise TypeError("boundary_displacement must be a callable g(t, x) returning the collar's displacement")
    xc = model.collar_coordinates()
    _checks.returns_shape(
        "boundary_displacement",
        boundary_displacement,
        xc.shape[:-1],
        (jnp.zeros((), dtype), jnp.zeros(xc.shape, dtype)),
        "g(t, x) with x = model.collar_coordinates()",
    )


def _initial_history(model: Model, history0, irreversible, dtype) -> Array | None:
    """The run's initial per-bond history: ``history0``, zeros for an irreversible run without one, else None."""
    if history0 is None:
        return jnp.zeros((len(model.offsets),) + model.grid.shape, dtype) if irreversible else None
    if not irreversible:
        raise ValueError("history0 is the per-bond history of an irreversible run; pass irreversible=True with it")
    _checks.field("history0", history0, (len(model.offsets),) + model.grid.shape)
    _checks.finite("history0", history0, minimum=0.0)
    return jnp.asarray(history0, dtype)


@_compile.jit
def stable_time_step(model: Model):
    """``model.stable_time_step()`` compiled as one program (op by op, each primitive compiles on its own: seconds)."""
    return model.stable_time_step()


@_compile.jit
def _solve_jit(model, u0, v0, dt, body, collar_fn, n_saves, save_every, limits, history0, n0, adjoint, save) -> Solution:
    """One compiled run of ``model`` (:func:`peridax.integrate._stepper.solve` over its :class:`ModelTerm`)."""
    return solve_model(model, u0, v0, dt, body, collar_fn, n_saves, save_every, limits, history0, n0, adjoint, save)


def solve_model(model, u0, v0, dt, body, collar_fn, n_saves, save_every, limits, history0, n0, adjoint, save) -> Solution:
    """:func:`peridax.integrate._stepper.solve` for ``model`` (traceable: the sweeps ``vmap`` it)."""
    term = ModelTerm(model, body, collar_fn, _adjoints.of(adjoint, "solve_model"), u0.dtype)
    rigid = None if model.grid.boundary == "dirichlet" else Rigid.of(jnp.asarray(model.grid.mask), u0, v0)
    return solve(
        term,
        u0,
        v0,
        dt,
        n_saves=n_saves,
        save_every=save_every,
        save=check_save(save),
        limits=limits,
        history0=history0,
        n0=n0,
        rigid=rigid,
    )
