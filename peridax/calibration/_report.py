"""Reports of a calibration for the command line: the plain-text table and the scene's ``[material]`` table."""

from __future__ import annotations

import jax
import numpy as np

from ..model import AbstractInfluence, Bernstein, Constant, Linear, Model
from ._calibrate import Calibration


def _influence_name(j: AbstractInfluence) -> tuple[str, list[float]]:
    """The family of ``J`` and its parameters (Bernstein weights, or monomial coefficients), for the table."""
    if isinstance(j, Bernstein):
        return "bernstein", [float(x) for x in j.weights]
    name = {Constant: "constant", Linear: "linear"}.get(type(j), "polynomial")
    return name, [float(x) for x in j.coeffs]


def calibration_table(fit: Calibration) -> str:
    """Plain-text table: targets, fitted parameters, residuals, wave speeds, identifiability."""
    mat = fit.material
    kind = "continuum"
    if fit.grid is not None:
        kind = f"discrete, grid spacing {fit.grid.spacing:g} m, m = {float(mat.horizon) / fit.grid.spacing:g}, {fit.quadrature}"
    status = "converged" if fit.converged else "NOT CONVERGED"
    lines = [f"calibration ({kind}): {status}: {fit.message.splitlines()[0]}", ""]
    lines.append(f"{'target':<22}{'given':>15}{'fitted':>15}{'rel. residual':>15}")
    for name, target in fit.targets.items():
        if name == "dispersion":
            for kk, ww, pp, rr in zip(*target, fit.predicted[name], fit.residuals[name]):
                lines.append(f"{'w(k=' + format(kk, '.4g') + ')':<22}{ww:>15.6g}{pp:>15.6g}{rr:>15.2e}")
        else:
            lines.append(f"{name:<22}{target:>15.6g}{fit.predicted[name]:>15.6g}{fit.residuals[name]:>15.2e}")
    jname, jcoef = _influence_name(mat.influence)
    lines += ["", f"{'parameter':<22}{'value':>15}", f"{'potential':<22}{type(mat.potential).__name__.lower():>15}"]
    lines += [f"{'fp0':<22}{float(mat.potential.fp0):>15.8g}", f"{'finf':<22}{float(mat.potential.finf):>15.8g}"]
    lines += [f"{'horizon':<22}{float(mat.horizon):>15.8g}", f"{'density':<22}{float(mat.density):>15.8g}"]
    lines += [f"{'influence':<22}{jname:>15}", f"{'  coefficients':<22}{' '.join(f'{c:.6g}' for c in jcoef):>15}"]
    lines += ["", *_wave_speeds(fit), "", "identifiability: " + fit.identifiability.statement]
    return "\n".join(lines)


def _wave_speeds(fit: Calibration) -> list[str]:
    """The continuum ``sqrt(G / rho)`` and, on a grid, the discrete long-wave ``sqrt(G_h / rho)`` (m/s), in float64."""
    with jax.enable_x64(True):
        lines = [f"{'wave speed, continuum':<22}{float(fit.material.wave_speed):>15.8g} m/s  sqrt(G / density)"]
        if fit.grid is not None:
            c_h = float(Model(fit.material, fit.grid, fit.quadrature).wave_speed)
            lines.append(f"{'wave speed, discrete':<22}{c_h:>15.8g} m/s  sqrt(G_h / density), long waves on the grid")
    return lines


def fit_to_toml(fit: Calibration) -> str:
    """The fitted material as the ``[material]`` table of a scene file (``peridax run`` reads it as it is).

    ``quadrature`` is part of the table: a run of the scene builds its model with the
    quadrature the material was calibrated for. ``fitted_model`` (``"discrete"`` or
    ``"continuum"``) and, for a grid fit, ``fitted_spacing`` (m) record what the
    parameters reproduce the targets on: a scene whose grid spacing differs (another
    ``m = horizon / spacing``, other ``G_h`` and ``G_c,h``) is refused.
    """
    mat = fit.material
    header = (
        "continuum" if fit.grid is None else f"discrete model, spacing = {fit.grid.spacing!r} m, quadrature = {fit.quadrature}"
    )
    res = ", ".join(f"{n} {float(np.max(np.abs(r))):.2e}" for n, r in fit.residuals.items())
    return "\n".join(
        [
            f"# peridax calibrate ({header}); converged = {str(fit.converged).lower()}; max relative residuals: {res}",
            "[material]",
            f'potential = "{type(mat.potential).__name__.lower()}"',
            f"influence = {_influence_spec(mat.influence)}",
            f"fp0 = {float(mat.potential.fp0)!r}",
            f"finf = {float(mat.potential.finf)!r}",
            f"horizon = {float(mat.horizon)!r}",
            f"density = {float(mat.density)!r}",
            f'quadrature = "{fit.quadrature}"',
            f'fitted_model = "{"continuum" if fit.grid is None else "discrete"}"',
            *([] if fit.grid is None else [f"fitted_spacing = {float(fit.grid.spacing)!r}"]),
            "",
        ]
    )


def _influence_spec(j: AbstractInfluence) -> str:
    """A scene's ``influence`` value: ``"constant"``, ``"linear"`` or the monomial coefficients of ``J``."""
    if type(j) in (Constant, Linear):
        return f'"{type(j).__name__.lower()}"'
    return "[" + ", ".join(repr(float(c)) for c in j.coeffs) + "]"
