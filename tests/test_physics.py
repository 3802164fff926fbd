"""The formulas of docs/physics.md that no other test checks: each against an independent quadrature.

Every test named on that page exists (the first test here), so the page cannot point at nothing.
"""

import math
import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import peridax as pdx

ROOT = Path(__file__).resolve().parents[1]
INFLUENCES = [pdx.Constant(), pdx.Linear(), pdx.Polynomial([1.0, 0.0, -0.5])]


def test_every_test_named_on_the_physics_page_exists():
    named = set(re.findall(r"`tests/(\w+\.py)::(\w+)`", (ROOT / "docs" / "physics.md").read_text()))
    assert len(named) > 30
    missing = [
        f"{f}::{t}" for f, t in sorted(named) if not re.search(rf"^def {t}\(", (ROOT / "tests" / f).read_text(), re.MULTILINE)
    ]
    assert not missing, missing


def test_physics_page_keeps_the_section_numbers_the_code_cites():
    text = (ROOT / "docs" / "physics.md").read_text()
    assert re.findall(r"^## (\d)\. ", text, re.MULTILINE) == ["1", "2", "3", "4", "5", "6"]
    cited = set()
    for path in [*(ROOT / "peridax").rglob("*.py"), *(ROOT / "peridax").rglob("*.toml"), *(ROOT / "docs").glob("*.md")]:
        cited |= {int(n) for n in re.findall(r"docs/physics\.md §(\d)", path.read_text())}
    assert cited and cited <= set(range(1, 7))


def _polar(eps: float, half: bool = False, n: int = 48):
    """Nodes and weights (Jacobian ``r`` included) on the disk of radius ``eps``, or its upper half.

    Gauss-Legendre in ``r``; in ``theta`` the midpoint rule over a full turn (spectral for periodic
    integrands) or Gauss-Legendre on ``[0, pi]``.
    """
    x, w = np.polynomial.legendre.leggauss(n)
    r, wr = 0.5 * eps * (x + 1), 0.5 * eps * w
    if half:
        theta, wt = 0.5 * np.pi * (x + 1), 0.5 * np.pi * w
    else:
        theta, wt = 2 * np.pi * (np.arange(4 * n) + 0.5) / (4 * n), np.full(4 * n, 2 * np.pi / (4 * n))
    return r[:, None], theta[None, :], (wr * r)[:, None] * wt[None, :]


@pytest.mark.parametrize("influence", INFLUENCES, ids=lambda j: type(j).__name__)
def test_small_shear_energy_is_half_g_grad_u_squared(influence):
    """``(1/eps^3) int J f((g . xi)^2 / |xi|) dxi`` for ``u = g . x`` equals ``(G/2)|g|^2``, ``G = 2 pi fp0 M_2``.

    Quadrature of the double integral itself (exact for polynomial ``J`` up to the potential's
    curvature); ``g`` small enough that ``fp0 g^2 eps / finf ~ 1e-12``, so the nonlinear part is below 1e-11.
    """
    eps, fp0, finf = 0.02, 3.0e9, 50.0
    mat = pdx.Material(pdx.Exponential(fp0, finf), influence, horizon=eps, density=1.0)
    g = np.array([0.6, -0.8]) * math.sqrt(1e-12 * finf / (fp0 * eps))
    r, theta, w = _polar(eps)
    s = (r * (g[0] * np.cos(theta) + g[1] * np.sin(theta))) ** 2 / r
    density = np.sum(w * np.asarray(influence(jnp.asarray(r / eps))) * np.asarray(mat.potential(jnp.asarray(s)))) / eps**3
    assert density / (0.5 * float(mat.shear_modulus) * g @ g) == pytest.approx(1.0, abs=1e-10)
    assert float(mat.shear_modulus) == pytest.approx(2 * math.pi * fp0 * float(influence.moment(2)), rel=1e-14)


@pytest.mark.parametrize("influence", INFLUENCES, ids=lambda j: type(j).__name__)
def test_opened_crack_energy_is_4_finf_m2(influence):
    """Energy per unit length of a step ``u = U H(x . n)`` with ``U`` far beyond critical.

    A pair ``(x, x + xi)`` with ``xi . n > 0`` straddles the line for ``x . n`` in ``(-xi . n, 0)``, and
    each straddling pair counts twice, so the energy is ``(2 / eps^3) int_{xi.n>0} J f(U^2/|xi|) (xi . n) dxi``.
    """
    eps, finf = 0.01, 0.7
    mat = pdx.Material(pdx.Arctan(2.0, finf), influence, horizon=eps, density=1.0)
    jump = 1e3
    r, theta, w = _polar(eps, half=True)
    normal = r * np.sin(theta)
    f = np.asarray(mat.potential(jnp.asarray(jump**2 / r)))
    energy = 2 * np.sum(w * np.asarray(influence(jnp.asarray(r / eps))) * f * normal) / eps**3
    # arctan tail: finf - f(s) ~ 4 finf^2 / (pi^2 fp0 s), s >= U^2 / eps = 1e8: a relative 1e-9
    assert energy == pytest.approx(float(mat.energy_release_rate), rel=1e-8)
    assert float(mat.energy_release_rate) == pytest.approx(4 * finf * float(influence.moment(2)), rel=1e-14)
    assert energy / (2 * math.pi * finf * float(influence.moment(2))) < 0.64  # the paper's 2 pi finf M_2: 57% too much


@pytest.mark.parametrize("influence", INFLUENCES, ids=lambda j: type(j).__name__)
def test_damage_normalization_is_2_pi_m2(influence):
    """``m = int_{|xi|<1} |xi| J(|xi|) dxi = 2 pi M_2``, so ``P = 1`` where every bond is broken."""
    inner, _ = integrate.quad(lambda q: q * q * float(influence(q)), 0.0, 1.0, epsabs=0, epsrel=1e-13)
    assert 2 * math.pi * inner == pytest.approx(2 * math.pi * float(influence.moment(2)), rel=1e-12)


@pytest.mark.parametrize("influence", [pdx.Constant(), pdx.Linear()], ids=lambda j: type(j).__name__)
def test_discrete_modulus_ratio_depends_on_m_alone(influence):
    """``G_h / G`` and ``G_c,h / G_c`` at ``m = 3`` are the same for horizons four decades apart."""
    ratios = []
    for eps in (1.0, 1e-2, 1e-4):
        mat = pdx.Material(pdx.Exponential(1.7, 0.3), influence, horizon=eps, density=1.0)
        model = pdx.Model(mat, pdx.Grid((16, 16), eps / 3, "periodic"))
        ratios.append(
            [float(model.shear_modulus / mat.shear_modulus), float(model.energy_release_rate / mat.energy_release_rate)]
        )
    np.testing.assert_allclose(ratios, [ratios[0]] * 3, rtol=1e-13)
    assert abs(ratios[0][0] - 1) > 1e-3  # at fixed m the plain rule does not hit G: what compatibility fixes


def _tip_field_release_rate(k3: float, shear: float, radius: float) -> float:
    """J-integral ``int (W n_1 - sigma . n du/dx_1) ds`` of ``u = (2 K / G) sqrt(r / 2 pi) sin(theta / 2)`` on a circle."""
    a = 2 * k3 / (shear * math.sqrt(2 * math.pi))

    def integrand(theta):
        ux = -a / (2 * math.sqrt(radius)) * math.sin(theta / 2)
        uy = a / (2 * math.sqrt(radius)) * math.cos(theta / 2)
        n1, n2 = math.cos(theta), math.sin(theta)
        return (0.5 * shear * (ux * ux + uy * uy) * n1 - shear * (ux * n1 + uy * n2) * ux) * radius

    return integrate.quad(integrand, -math.pi, math.pi, epsabs=0, epsrel=1e-13)[0]


@pytest.mark.parametrize("radius", [1e-3, 0.5])
def test_release_rate_of_the_mode_iii_tip_field(radius):
    """``G_release = K_III^2 / (2 G)``, on any contour around the tip."""
    k3, shear = 1.3e6, 1.7e9
    assert _tip_field_release_rate(k3, shear, radius) == pytest.approx(k3**2 / (2 * shear), rel=1e-12)


def test_crack_speed_solves_the_speed_relation():
    """``v = c_s (G0^2 - G_c^2) / (G0^2 + G_c^2)`` solves ``G0 sqrt((1 - v/c_s) / (1 + v/c_s)) = G_c``, below ``c_s``."""
    c_s, g_c = 1200.0, 300.0
    g0 = g_c * np.geomspace(1.0, 1e3, 50)
    v = c_s * (g0**2 - g_c**2) / (g0**2 + g_c**2)
    beta = v / c_s
    # 1 - beta = 2 G_c^2 / (G0^2 + G_c^2) is formed by cancellation: round-off of ~1e-16 (G0 / G_c)^2
    error = np.abs(g0 * np.sqrt((1 - beta) / (1 + beta)) / g_c - 1)
    assert np.all(error < 1e-15 * (1 + (g0 / g_c) ** 2))
    assert np.all((v >= 0) & (v < c_s)) and np.all(np.diff(v) > 0)
