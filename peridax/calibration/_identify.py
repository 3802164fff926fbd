r"""Identifiability of a calibration: what the targets fix, from the Jacobian at the solution.

The Jacobian is ``D[i, j] = d log(target_i) / d log(parameter_j)``: scale-free,
so targets spanning decades and parameters of any units compare. Its rank
(singular values above ``rtol * sigma_max``) is the number of parameter
combinations the data fix; its null space holds the combinations they leave
free (moving the log-parameters along a null vector changes no target to
first order). With ``G``, ``c_s`` and ``G_c`` alone the rank is 3 however many
coefficients of ``J`` are free: they fix ``fp0 M_2``, ``finf M_2`` and the
density, and nothing about the shape of ``J``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

RANK_RTOL = 1e-8

_WHAT_FIXES = {
    "shear_modulus": "fp0 M_2 (G = 2 pi fp0 M_2)",
    "wave_speed": "G / density (c_s^2)",
    "energy_release_rate": "finf M_2 (G_c = 4 finf M_2)",
    "shear_strength": "sqrt(fp0 finf / horizon) times a shape factor of J",
    "dispersion": "fp0 and the shape of J (its moments beyond M_2)",
}


@dataclasses.dataclass(frozen=True)
class Identifiability:
    """Rank, condition number and plain-words statement of what the targets fix.

    Attributes:
        parameters: names of the free parameters (columns), e.g. ``("fp0", "finf", "density", "J w1")``.
        targets: names of the target rows (a dispersion curve contributes one row per point).
        jacobian: ``d log target / d log parameter``, shape ``(len(targets), len(parameters))``.
        singular_values: of ``jacobian``, descending.
        rank: number of singular values above ``RANK_RTOL * sigma_max``.
        condition_number: ``sigma_max / sigma_min`` over the free parameters (inf when rank deficient).
        null_space: ``(len(parameters), len(parameters) - rank)`` orthonormal directions the data leave free.
        identified: parameters fixed individually (orthogonal to the null space).
        suggestions: ``{data name: rank reached when that data is added}`` (rank-deficient cases only).
        statement: the report in words.
    """

    parameters: tuple[str, ...]
    targets: tuple[str, ...]
    jacobian: np.ndarray
    singular_values: np.ndarray
    rank: int
    condition_number: float
    null_space: np.ndarray
    identified: tuple[str, ...]
    suggestions: dict
    statement: str

    @property
    def full_rank(self) -> bool:
        return self.rank == len(self.parameters)


def rank_of(jacobian: np.ndarray) -> int:
    """Numerical rank: singular values above ``RANK_RTOL`` times the largest."""
    s = np.linalg.svd(np.atleast_2d(jacobian), compute_uv=False)
    return int(np.sum(s > RANK_RTOL * s.max())) if s.size and s.max() > 0 else 0


def analyse(
    jacobian: np.ndarray, parameters: tuple[str, ...], targets: tuple[str, ...], suggestions: dict | None = None
) -> Identifiability:
    """Build the :class:`Identifiability` report of a Jacobian ``d log targets / d log parameters``."""
    jac = np.atleast_2d(np.asarray(jacobian, dtype=np.float64))
    n = len(parameters)
    _, s, vt = np.linalg.svd(jac, full_matrices=True)
    s_full = np.zeros(n)
    s_full[: s.size] = s[:n]
    rank = rank_of(jac)
    cond = float(s_full[0] / s_full[-1]) if rank == n and s_full[-1] > 0 else float("inf")
    null = vt[rank:].T if rank < n else np.zeros((n, 0))
    identified = tuple(p for i, p in enumerate(parameters) if np.linalg.norm(null[i]) < 1e-6)
    suggestions = dict(suggestions or {})
    statement = _statement(parameters, targets, rank, cond, null, identified, suggestions)
    return Identifiability(parameters, tuple(targets), jac, s_full, rank, cond, null, identified, suggestions, statement)


def _combination(v: np.ndarray, parameters: tuple[str, ...]) -> str:
    v = v / np.max(np.abs(v))
    terms = [f"{c:+.3g} log {p}" for c, p in zip(v, parameters) if abs(c) > 1e-6]
    return " ".join(terms)


def _statement(parameters, targets, rank, cond, null, identified, suggestions) -> str:
    n = len(parameters)
    kinds = list(dict.fromkeys(t.split("[")[0] for t in targets))
    lines = [
        f"{len(targets)} target value(s) ({', '.join(kinds)}) for {n} free parameter(s) ({', '.join(parameters)}): "
        f"the Jacobian d log(targets) / d log(parameters) has rank {rank} of {n}, condition number {cond:.3g}."
    ]
    lines.append("What each kind of target fixes: " + "; ".join(f"{k}: {_WHAT_FIXES.get(k, k)}" for k in kinds) + ".")
    if rank == n:
        lines.append("Every free parameter is fixed by the targets (locally unique solution).")
        return "\n".join(lines)
    lines.append(f"Not identifiable: the targets fix only {rank} combination(s) of the {n} parameters.")
    if identified:
        lines.append("Fixed individually: " + ", ".join(identified) + ".")
    lines.append(
        "Left free (any move along these changes no target to first order): "
        + "; ".join(f"[{_combination(v, parameters)}]" for v in null.T)
        + "."
    )
    if set(kinds) <= {"shear_modulus", "wave_speed", "energy_release_rate"}:
        lines.append(
            "Shear modulus, wave speed and energy release rate fix fp0 M_2, finf M_2 and the density only; "
            "they say nothing about the shape of J or the horizon."
        )
    if suggestions:
        lines.append(
            "Data that would fix more: "
            + "; ".join(f"adding {name} gives rank {r} of {n}" for name, r in suggestions.items())
            + "."
        )
    return "\n".join(lines)
