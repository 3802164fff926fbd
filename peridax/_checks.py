"""Validation of concrete inputs, shared by every constructor and entry point.

Checks run only on concrete values: under ``jit``/``vmap``/``grad`` the inputs
are tracers and the checks are skipped (the traced code reports failures as
values instead, see :mod:`peridax._integrate`).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np


def is_concrete(x: Any) -> bool:
    """True when no leaf of ``x`` is a tracer (the value is known on the host)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))


def as_array(name: str) -> Callable[[Any], jax.Array]:
    """A field converter: ``jnp.asarray``, raising a ``TypeError`` that names ``name`` on non-numbers."""

    def convert(value: Any) -> jax.Array:
        if isinstance(value, (str, bytes)) or value is None:
            raise TypeError(f"{name} must be a real number or array, got {value!r}")
        try:
            return jnp.asarray(value)
        except (TypeError, ValueError) as error:
            raise TypeError(f"{name} must be a real number or array, got {value!r}") from error

    return convert


def _real(name: str, value: Any) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a real number or array, got {value!r}") from error
    if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
        raise TypeError(f"{name} must be a real number or array, got {value!r}")
    return a


def positive(name: str, value: Any) -> None:
    """Raise ``ValueError`` unless every entry of a concrete ``value`` is finite and > 0."""
    if not is_concrete(value):
        return
    a = _real(name, value)
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {_show(a)}")


def finite(name: str, value: Any, *, minimum: float | None = None) -> None:
    """Raise unless a concrete ``value`` is real with finite entries (each ``>= minimum`` when given)."""
    if not is_concrete(value):
        return
    a = _real(name, value)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {_show(a)}")
    if minimum is not None and np.any(a < minimum):
        raise ValueError(f"{name} must be >= {minimum:g}, got {_show(a)}")


def scalar(name: str, value: Any) -> None:
    """Raise ``TypeError`` unless ``value`` is a scalar (a 0-d array or a number)."""
    if np.ndim(value) != 0:
        raise TypeError(f"{name} must be a scalar, got an array of shape {np.shape(value)}")


def integer(name: str, value: Any, *, minimum: int) -> int:
    """Return ``value`` as an int, raising unless it is an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    """Raise ``ValueError`` unless ``value`` is one of the ``allowed`` strings."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")
    return value


def field(name: str, value: Any, shape: tuple[int, ...]) -> None:
    """Raise unless ``value`` has ``shape`` and (when concrete) only finite entries."""
    got = tuple(np.shape(value))
    if got != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {got}")
    if is_concrete(value):
        a = np.asarray(value)
        if not np.issubdtype(a.dtype, np.floating) and not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"{name} must be a real array, got dtype {a.dtype}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite everywhere; it holds {np.sum(~np.isfinite(a))} NaN or inf entries")


def _show(a: np.ndarray) -> str:
    if a.ndim == 0:
        v = float(a)
        return repr(v) if math.isfinite(v) else str(v)
    return np.array2string(a, threshold=6)
