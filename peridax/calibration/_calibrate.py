r"""Inverse calibration: measured constants -> ``fp0``, ``finf``, ``J``, density, horizon (docs/physics.md §2).

The classic three targets with a fixed ``J`` have a closed form, for the
continuum and for the discrete model alike (both are linear in ``fp0`` and
``finf``):

    fp0 = G / S_G,   finf = G_c / S_c,   density = G / c_s^2,

with ``S_G = 2 pi M_2`` and ``S_c = 4 M_2`` (continuum) or the stencil sums
``S_G = sum_o w_o |o| h``, ``S_c = sum_o w_o |o_y| h`` of a unit potential
(discrete, :class:`Model`). A strength adds
``tau_max = C sqrt(fp0 finf / eps)``, closed form for ``eps`` (or ``finf``).
Everything else (free coefficients of ``J``, dispersion data, inconsistent
combinations) is fitted by L-BFGS (optax) on the log-residuals
``log(predicted / target)``, over the logs of the free parameters, so that
positivity is kept by the parametrization and decades of scale do not matter.

Every answer comes with the :class:`~peridax.calibration._identify.Identifiability`
report: a request the targets cannot determine is answered with that report
(``converged = False``), not with an arbitrary optimum.

Precision: :func:`calibrate` runs in float64 whatever the global setting (a
scoped ``jax.enable_x64`` context), so that residuals of ``1e-8`` and the
gradient tolerance ``1e-13`` mean the same with x64 off; the fitted material
holds float64 numpy scalars, which JAX computes with in its default precision.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _checks, _compile
from ..model import QUADRATURES, AbstractInfluence, AbstractPotential, Grid, Material
from . import _forward
from ._identify import Identifiability, analyse, rank_of
from ._problem import _object, _predict, _Problem
from ._targets import check_consistent, dispersion_data, free_names, influence_of, potential_class

_SCALARS = ("shear_modulus", "wave_speed", "energy_release_rate", "shear_strength")


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        material: the fitted :class:`Material` (the start point when ``converged`` is False);
            its parameters are float64 numpy scalars (the fit runs in float64).
        targets: ``{name: value}`` as given (SI); ``"dispersion"`` is ``(k, w)``.
        predicted: the same quantities for ``material`` (on ``grid`` when one was given).
        residuals: ``{name: (predicted - target) / target}``; an array for dispersion.
        converged: True only when the targets are fixed (full rank) and reproduced within ``residual_tol``.
        message: how the answer was found, or why it is not a solution.
        iterations: optimizer iterations (0 for the closed form).
        identifiability: rank, condition number and what the targets fix, at the solution.
        free: the free parameter names.
        grid, quadrature: the discrete model fitted (``grid`` is None for the continuum).
    """

    material: Material
    targets: dict
    predicted: dict
    residuals: dict
    converged: bool
    message: str
    iterations: int
    identifiability: Identifiability
    free: tuple[str, ...]
    grid: Grid | None
    quadrature: str

    @property
    def max_residual(self) -> float:
        return max(float(np.max(np.abs(r))) for r in self.residuals.values())


def closed_form(
    *,
    shear_modulus: Any,
    energy_release_rate: Any,
    horizon: float,
    potential: type[AbstractPotential],
    influence: AbstractInfluence,
    density: Any = 1.0,
    grid: Grid | None = None,
    quadrature: str = "partial_area",
) -> Material:
    """The material (continuum, or discrete on ``grid``) with ``G``, ``G_c`` and ``density`` exactly.

    ``fp0 = G / S_G`` and ``finf = G_c / S_c`` (module doc); pure ``jnp``, so it
    can be ``vmap``-ed over the targets. Units: Pa, J/m^2, m, kg/m^3.
    """
    unit = _object(Material(potential(1.0, 1.0), influence, horizon, 1.0), grid, quadrature)  # type: ignore[arg-type]  # the fields' converters take floats
    fp0 = shear_modulus / _forward.shear_modulus(unit)
    finf = energy_release_rate / _forward.energy_release_rate(unit)
    return Material(potential(fp0, finf), influence, horizon, density)  # type: ignore[arg-type]  # the fields' converters take floats


def _float64(fn):
    """``fn`` run inside ``jax.enable_x64(True)``: float64 arrays, traces and compilations, whatever the global setting."""

    @functools.wraps(fn)
    def in_float64(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return in_float64


@_float64
def calibrate(
    *,
    shear_modulus: float | None = None,
    wave_speed: float | None = None,
    energy_release_rate: float | None = None,
    shear_strength: float | None = None,
    dispersion: tuple[Any, Any] | None = None,
    phase_speed: tuple[Any, Any] | None = None,
    horizon: float,
    potential: type[AbstractPotential] | AbstractPotential | str = "exponential",
    influence: AbstractInfluence | str | None = None,
    density: float | None = None,
    free: tuple[str, ...] = ("fp0", "finf"),
    grid: Grid | None = None,
    quadrature: str = "partial_area",
    consistency_rtol: float = 1e-6,
    residual_tol: float = 1e-8,
    tol: float = 1e-13,
    max_iter: int = 2000,
) -> Calibration:
    """Fit a material (continuum, or the discrete model on ``grid``) to measured constants.

    Args:
        shear_modulus: ``G`` in Pa.  wave_speed: ``c_s`` in m/s.
        energy_release_rate: ``G_c`` in J/m^2.  shear_strength: peak shear stress in Pa.
        dispersion: ``(k, w)``: wavenumbers (rad/m) and angular frequencies (rad/s)
            of plane waves (along x on a grid).
        phase_speed: ``(wavelength, c)`` in m and m/s; added to the dispersion data as ``k = 2 pi / wavelength``, ``w = c k``.
        horizon: ``eps`` in m (the start value when ``"horizon"`` is free).
        potential: a potential class or name (``"exponential"``, ``"arctan"``, ``"rational"``), or an
            instance, whose ``fp0``/``finf`` are kept where they are not free.
        influence: ``J`` or its name (``"constant"``, ``"linear"``; default :class:`Linear`); a
            :class:`Bernstein` when ``"influence"`` is free, whose ``weights[0] = J(0)`` is kept as the normalization.
        density: in kg/m^3; when None it is fitted from ``G`` and ``c_s`` (``"density"`` joins ``free``).
        free: names from ``("fp0", "finf", "density", "horizon", "influence")``.
        grid, quadrature: fit the discrete :class:`Model` on this grid instead of the continuum.
        consistency_rtol: allowed ``|density c_s^2 / G - 1|`` when all three are given.
        residual_tol: largest relative residual a converged fit may leave.
        tol: L-BFGS stops when the gradient norm of ``0.5 |log residuals|^2`` is below it.
        max_iter: iteration cap; a fit stopped by it has ``converged = False``.

    Runs in float64 whatever ``jax_enable_x64`` says (module doc).
    """
    pot = _to_float64(potential) if isinstance(potential, AbstractPotential) else potential_class(potential)
    influence = _to_float64(influence_of(influence))
    _checks.positive("horizon", horizon)
    given = {
        "shear_modulus": shear_modulus,
        "wave_speed": wave_speed,
        "energy_release_rate": energy_release_rate,
        "shear_strength": shear_strength,
    }
    scalars = {n: v for n, v in given.items() if v is not None}
    for n, v in scalars.items():
        _checks.positive(n, v)
    scalars = {n: float(v) for n, v in scalars.items()}
    check_derived(scalars, None if density is None else float(density))
    k, w = dispersion_data(dispersion, phase_speed)
    if not scalars and k is None:
        raise ValueError(f"calibrate needs at least one target: {', '.join(_SCALARS)}, dispersion or phase_speed")
    if density is not None:
        _checks.positive("density", density)
        density = float(density)
        check_consistent(scalars, density, consistency_rtol)
    elif "wave_speed" not in scalars:
        raise ValueError("density: give a density (kg/m^3), or a wave_speed so that it is fitted from G = density c_s^2")
    free = free_names(free, density, influence, grid, given_potential=isinstance(pot, AbstractPotential))
    if grid is not None and not isinstance(grid, Grid):
        raise TypeError(f"grid must be a peridax.Grid, got {type(grid).__name__}")
    _checks.choice("quadrature", quadrature, QUADRATURES)
    kinds = tuple(n for n in _SCALARS if n in scalars) + (("dispersion",) if k is not None else ())
    values = np.concatenate([[scalars[n] for n in kinds if n != "dispersion"], [] if w is None else w])
    problem = _Problem(pot, influence, horizon, density, free, kinds, values, k, grid, quadrature)
    targets = {n: scalars[n] for n in kinds if n != "dispersion"} | ({} if k is None else {"dispersion": (k, w)})
    return _solve(problem, _start(problem, scalars), targets, residual_tol, tol, max_iter)


def check_derived(scalars: dict, density: float | None) -> None:
    """Raise ``ValueError`` unless ``density = G / c_s^2`` (or ``G = density c_s^2``) is a finite float64 > 0.

    Checked before any work, naming ``wave_speed`` and its allowed range for the given ``G`` (or density).
    """
    g, c = scalars.get("shear_modulus"), scalars.get("wave_speed")
    if c is None or (g is None and density is None):
        return
    big, tiny = np.finfo(np.float64).max, np.finfo(np.float64).tiny
    with np.errstate(all="ignore"):
        c2 = np.float64(c) * np.float64(c)
        derived = np.float64(g) / c2 if density is None else np.float64(density) * c2
    if np.isfinite(derived) and tiny <= derived <= big:
        return
    what, given = ("density = shear_modulus / wave_speed^2", g) if density is None else ("G = density wave_speed^2", density)
    root, lo, hi = math.sqrt(float(given or 0.0)), math.sqrt(float(big)), math.sqrt(float(tiny))
    low, high = (root / lo, root / hi) if density is None else (hi / root, lo / root)
    raise ValueError(
        f"wave_speed = {c:g} m/s gives {what} = {float(derived):g}, not a finite float64 number > 0; "
        f"wave_speed must lie in [{low:.3g}, {high:.3g}] m/s here"
    )


def _solve(problem: _Problem, start: Material, targets, residual_tol, tol, max_iter) -> Calibration:
    theta0 = problem.theta(start)
    jac0 = problem.jacobian(theta0)
    if rank_of(jac0) < len(problem.names):
        report = analyse(jac0, problem.names, problem.labels, _suggestions(problem, theta0, jac0))
        message = (
            "not identifiable: the targets do not fix the free parameters; material is the closed-form start point\n"
            + report.statement
        )
        return _result(problem, theta0, targets, False, message, 0, report)
    if float(jnp.max(jnp.abs(problem.residual(theta0)))) <= 1e-13:
        theta, iterations, message, converged = theta0, 0, "closed form (0 iterations)", True
    else:
        theta, iterations, gnorm = _lbfgs(problem, theta0, tol, max_iter)
        worst = float(jnp.max(jnp.abs(jnp.expm1(problem.residual(theta)))))
        converged = gnorm <= tol and worst <= residual_tol
        if gnorm > tol:
            message = (
                f"did not converge within max_iter={max_iter} iterations (gradient norm {gnorm:.3g} > tol {tol:.3g}); "
                "material is the last iterate, not a solution"
            )
        elif worst > residual_tol:
            message = (
                f"stationary point after {iterations} iterations, but residuals reach {worst:.3g} > residual_tol {residual_tol:.3g}: "
                "no material of this family reproduces these targets (they are inconsistent with each other or with the family); "
                "material is the least-squares compromise"
            )
        else:
            message = f"L-BFGS (optax) from the closed form: {iterations} iterations, gradient norm {gnorm:.3g}"
    report = analyse(problem.jacobian(theta), problem.names, problem.labels)
    return _result(problem, theta, targets, converged, message, iterations, report)


def _lbfgs(problem: _Problem, theta0, tol: float, max_iter: int):
    """Minimize ``0.5 |residual|^2`` over the free log-parameters; returns (theta, iterations, gradient norm)."""
    theta, it, gnorm = _lbfgs_run(problem, theta0, jnp.asarray(tol, theta0.dtype), jnp.asarray(max_iter))
    return theta, int(it), float(gnorm)


@_compile.jit
def _lbfgs_run(problem: _Problem, theta0, tol, max_iter):

    def loss(theta):
        r = problem.residual(theta)
        return 0.5 * jnp.sum(r * r)

    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(loss)

    def step(carry):
        theta, state, it = carry
        value, grad = value_and_grad(theta, state=state)
        updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(theta, updates), state, it + 1

    def keep_going(carry):
        _, state, it = carry
        gnorm = optax.tree_utils.tree_norm(optax.tree_utils.tree_get(state, "grad"))
        return (it == 0) | ((it < max_iter) & (gnorm > tol))

    theta, _, it = jax.lax.while_loop(keep_going, step, (theta0, opt.init(theta0), jnp.asarray(0)))
    return theta, it, jnp.linalg.norm(jax.grad(loss)(theta))


def _to_float64(tree):
    """The floating leaves of ``tree`` (a potential or influence given by the caller) as float64 arrays."""
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float64) if eqx.is_inexact_array(x) else x, tree)


def _start(problem: _Problem, scalars: dict) -> Material:
    """Closed-form start: ``fp0``, ``finf``, density (and ``eps`` from a strength) with ``J`` as given."""
    eps0 = float(problem.horizon)
    rho = None if problem.density is None else float(problem.density)
    unit = problem.discrete(Material(problem.potential(1.0, 1.0), problem.influence, eps0, 1.0))  # type: ignore[arg-type]  # the fields' converters take floats
    g = scalars.get("shear_modulus")
    c = scalars.get("wave_speed")
    if g is None and c is not None and rho is not None:
        g = rho * c * c
    fp0 = (1.0 if g is None else g) / float(_forward.shear_modulus(unit))
    finf = scalars.get("energy_release_rate")
    finf = None if finf is None else finf / float(_forward.energy_release_rate(unit))
    eps = eps0
    if "shear_strength" in scalars:
        tau1 = float(_forward.shear_strength(unit))  # tau = tau1 sqrt(fp0 finf) at eps0
        if finf is None:
            finf = (scalars["shear_strength"] / tau1) ** 2 / fp0
        elif "horizon" in problem.free:  # continuum: tau scales like eps^(-1/2)
            eps = eps0 * (tau1 * math.sqrt(fp0 * finf) / scalars["shear_strength"]) ** 2
    finf = 1.0 / float(_forward.energy_release_rate(unit)) if finf is None else finf
    fp0 = fp0 if problem.fp0 is None else float(problem.fp0)
    finf = finf if problem.finf is None else float(problem.finf)
    if rho is None:
        assert c is not None  # no density: calibrate requires a wave_speed
        rho = 1.0 if g is None else g / (c * c)
    for name, value in (("fp0", fp0), ("finf", finf), ("horizon", eps), ("density", rho)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(
                f"the targets give {name} = {value:g}, not a finite number > 0: targets {scalars} are out of float64 range"
            )
    return Material(problem.potential(fp0, finf), problem.influence, eps, rho)  # type: ignore[arg-type]  # the fields' converters take floats


def _suggestions(problem: _Problem, theta, jac) -> dict:
    """Rank reached when a dispersion curve and/or a shear strength are added to the targets."""
    eps = float(problem.material(theta).horizon)
    k = np.linspace(0.5, 8.0, 8) / eps
    extra = {}
    if "dispersion" not in problem.kinds:
        extra["a dispersion curve (k eps from 0.5 to 8)"] = problem.jacobian(theta, ("dispersion",), k)
    if "shear_strength" not in problem.kinds:
        extra["a shear strength"] = problem.jacobian(theta, ("shear_strength",), k)
    out = {name: rank_of(np.vstack([jac, j])) for name, j in extra.items()}
    if len(extra) == 2:
        out["both"] = rank_of(np.vstack([jac, *extra.values()]))
    return out


def _result(problem, theta, targets, converged, message, iterations, report) -> Calibration:
    mat = problem.material(theta)
    obj = problem.discrete(mat)
    pred = np.asarray(_predict(obj, problem.kinds, problem.k))
    rel = np.expm1(np.asarray(problem.residual(theta)))
    predicted, residuals, i = {}, {}, 0
    for kind in problem.kinds:
        n = len(problem.k) if kind == "dispersion" else 1
        predicted[kind] = pred[i : i + n] if kind == "dispersion" else float(pred[i])
        residuals[kind] = rel[i : i + n] if kind == "dispersion" else float(rel[i])
        i += n
    return Calibration(
        jax.tree.map(np.asarray, mat),
        targets,
        predicted,
        residuals,
        bool(converged),
        message,
        iterations,
        report,
        problem.free,
        problem.grid,
        problem.quadrature,
    )
