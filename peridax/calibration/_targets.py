"""Validation of calibration inputs: target data, names of families and of free parameters."""

from __future__ import annotations

import math

import numpy as np

from .. import _checks
from ..model import INFLUENCES, POTENTIALS, AbstractInfluence, AbstractPotential, Bernstein, Linear

FREE = ("fp0", "finf", "density", "horizon", "influence")


def potential_class(potential) -> type[AbstractPotential]:
    if isinstance(potential, str):
        return POTENTIALS[_checks.choice("potential", potential, tuple(POTENTIALS))]
    if isinstance(potential, type) and issubclass(potential, AbstractPotential) and potential is not AbstractPotential:
        return potential
    if isinstance(potential, AbstractPotential):
        return type(potential)
    classes = ", ".join(c.__name__ for c in POTENTIALS.values())
    raise TypeError(f"potential must be a potential class ({classes}) or its name ({', '.join(POTENTIALS)}), got {potential!r}")


def dispersion_data(dispersion, phase_speed):
    ks, ws = [], []
    for name, data in (("dispersion", dispersion), ("phase_speed", phase_speed)):
        if data is None:
            continue
        if not isinstance(data, (tuple, list)) or len(data) != 2:
            raise ValueError(f"{name} must be a pair of equal-length 1-D arrays, got {type(data).__name__}")
        a, b = (np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in data)
        if a.ndim != 1 or a.shape != b.shape or a.size == 0:
            raise ValueError(f"{name} must be a pair of equal-length 1-D arrays, got shapes {a.shape} and {b.shape}")
        _checks.positive(f"{name}[0]", a)
        _checks.positive(f"{name}[1]", b)
        k = a if name == "dispersion" else 2.0 * math.pi / a
        ks.append(k)
        ws.append(b if name == "dispersion" else b * k)
    if not ks:
        return None, None
    return np.concatenate(ks), np.concatenate(ws)


def check_consistent(scalars: dict, density: float, rtol: float) -> None:
    if "shear_modulus" in scalars and "wave_speed" in scalars:
        implied = density * scalars["wave_speed"] ** 2
        mismatch = implied / scalars["shear_modulus"] - 1.0
        if abs(mismatch) > rtol:
            raise ValueError(
                f"density, shear_modulus and wave_speed are inconsistent: density * wave_speed^2 = {implied:.6g} Pa "
                f"but shear_modulus = {scalars['shear_modulus']:.6g} Pa (relative mismatch {mismatch:.3g}, allowed "
                f"consistency_rtol = {rtol:g}); give two of the three"
            )


def influence_of(influence) -> AbstractInfluence:
    """``influence`` itself, or the family of that name; ``Linear()`` for None."""
    if influence is None:
        return Linear()
    if isinstance(influence, str):
        return INFLUENCES[_checks.choice("influence", influence, tuple(INFLUENCES))]()
    if not isinstance(influence, AbstractInfluence):
        raise TypeError(
            f"influence must be a peridax influence function (Constant, Linear, Polynomial, Bernstein) or its name, got {influence!r}"
        )
    return influence


def free_names(free, density, influence, grid, *, given_potential: bool) -> tuple[str, ...]:
    if isinstance(free, str) or not all(isinstance(f, str) for f in free):
        raise TypeError(f"free must be a tuple of names from {FREE}, got {free!r}")
    for f in free:
        _checks.choice("free", f, FREE)
    names = tuple(dict.fromkeys(free))
    if density is None and "density" not in names:
        names = names + ("density",)
    for p in ("fp0", "finf"):
        if p not in names and not given_potential:
            raise ValueError(
                f"free: {p!r} is not free, so potential must be an instance (e.g. Exponential(fp0=..., finf=...)) that gives its value"
            )
    if density is not None and "density" in names:
        raise ValueError("free: 'density' is free but a density was given; drop one")
    if "horizon" in names and grid is not None:
        raise ValueError(
            "free: 'horizon' cannot be free in a discrete calibration (the stencil changes with eps / h); fix it or fit the continuum"
        )
    if "influence" in names:
        if not isinstance(influence, Bernstein) or influence.weights.shape[0] < 2:
            raise ValueError(
                "free: 'influence' needs influence=peridax.Bernstein(weights) of degree >= 1 (its weights are the free coefficients)"
            )
        if _checks.is_concrete(influence.weights) and np.any(np.asarray(influence.weights) <= 0):
            raise ValueError(
                f"influence: a free Bernstein J needs weights > 0 (they are fitted as logs), got {np.asarray(influence.weights)}"
            )
    return names
