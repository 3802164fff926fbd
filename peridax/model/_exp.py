r"""``exp(-z)`` for ``z >= 0`` as straight-line vector arithmetic (no division, no table), for the stencil kernels.

XLA's CPU ``exp`` in float64 is a Padé form with a vector division (``vdivpd``), which
bounds the float64 force (docs/speed.md). This one is Cody-Waite range reduction and a
polynomial, with ``x = -min(z, Z_MAX)``:

    n = round(x / ln 2),   r = (x - n c1) - n c2   (c1 + c2 = ln 2, c1 with trailing zero bits),
    e^x = 2^n (1 + r + r^2 q(r)),   |r| <= ln(2) / 2,

``q`` a near-minimax polynomial (Chebyshev interpolation of ``(e^r - 1 - r) / r^2``):
degree 9 in float64 (approximation error 7e-17 relative), degree 4 in float32 (1e-8).
``round`` adds ``1.5 2^p`` (``p`` = 52 or 23 mantissa bits), whose low bits are then ``n``
as an integer: ``2^n`` is that integer plus the exponent bias, shifted past the mantissa bits,
and no float-to-integer conversion (with its saturation selects) is needed. For ``z > Z_MAX``
the integer arithmetic is meaningless and the result is selected as 0.
``Z_MAX`` is 708.7 in float64 and 87.6 in float32, where ``e^-z`` is subnormal, which XLA's
CPU backend flushes to zero anyway; NaN stays NaN. Error against
``np.exp``: at most 1 ulp (``tests/test_potentials.py``, both CPU vector widths).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

# Chebyshev-interpolated coefficients of q(r) = (exp(r) - 1 - r) / r^2 on |r| <= 1.0001 ln(2) / 2, lowest first
_Q = {
    np.float64: (
        0.5000000000000001,
        0.1666666666666672,
        0.041666666666629985,
        0.008333333333258685,
        0.00138888889142935,
        0.0001984127011072328,
        2.4801525829899336e-05,
        2.755695621363851e-06,
        2.7617933096071126e-07,
        2.5229702012473635e-08,
    ),
    np.float32: (0.5000000013470303, 0.16666576967247573, 0.04166646489535717, 0.00836318154467817, 0.0013933652487614283),
}
_LOG2E = float(1.0 / np.log(2.0))
_LN2_HI = {np.float64: 0.6931471803691238, np.float32: 0.693145751953125}  # ln 2 to 32 / 16 significant bits
_LN2_LO = {np.float64: 1.90821492927058770002e-10, np.float32: 1.42860682030941723212e-06}  # ln 2 - hi, to 53 bits
# (int type, mantissa bits p, exponent bias, Z_MAX)
_FORMAT = {np.float64: (jnp.int64, 52, 1023, 708.7), np.float32: (jnp.int32, 23, 127, 87.6)}


Z_MAX = {np.dtype(k).name: v[3] for k, v in _FORMAT.items()}


@jax.custom_jvp
def exp_neg(z: ArrayLike) -> Array:
    """``e^-z`` elementwise for float32/float64 ``z >= 0`` (dimensionless), as the module doc says."""
    z = jnp.asarray(z)
    if z.dtype not in (jnp.float32, jnp.float64):
        raise TypeError(f"z must be float32 or float64, got {z.dtype}")
    kind = np.float64 if z.dtype == jnp.float64 else np.float32
    integer, bits, bias, z_max = _FORMAT[kind]
    x = -z
    magic = 1.5 * 2.0**bits  # adding it rounds to an integer: the sum's low mantissa bits hold n
    t = jax.lax.bitcast_convert_type(x * _LOG2E + magic, integer)
    n_bits = t - np.asarray(magic, kind).view(np.dtype(integer))
    n = n_bits.astype(z.dtype)
    r = (x - n * _LN2_HI[kind]) - n * _LN2_LO[kind]
    coefficients = _Q[kind]
    q = jnp.full_like(r, coefficients[-1])
    for c in reversed(coefficients[:-1]):
        q = q * r + c
    scale = jax.lax.bitcast_convert_type((n_bits + bias) << bits, z.dtype)
    return jnp.where(z > z_max, 0.0, (1.0 + (r + r * r * q)) * scale)


@exp_neg.defjvp
def _exp_neg_jvp(primals, tangents):
    (z,), (dz,) = primals, tangents
    y = exp_neg(z)
    return y, -y * dz
