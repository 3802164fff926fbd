"""Validation of concrete inputs, shared by every constructor and entry point.

Checks run only on concrete values: under ``jit``/``vmap``/``grad`` the inputs
are tracers and the checks are skipped (the traced code reports failures as
values instead, see :mod:`peridax.integrate`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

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
    """Return ``value`` as a Python int (also for ``np.int64`` and 0-d integer arrays), raising unless an integer >= ``minimum``."""
    if (
        isinstance(value, (np.ndarray, jax.Array))
        and value.ndim == 0
        and is_concrete(value)
        and np.issubdtype(value.dtype, np.integer)
    ):
        value = int(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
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
    try:
        got = tuple(np.shape(value))
    except ValueError as error:  # a ragged list
        raise ValueError(f"{name} must have shape {tuple(shape)}, got a ragged {type(value).__name__}") from error
    if got != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {got}")
    if is_concrete(value):
        a = np.asarray(value)
        if not np.issubdtype(a.dtype, np.floating) and not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"{name} must be a real array, got dtype {a.dtype}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite everywhere; it holds {np.sum(~np.isfinite(a))} NaN or inf entries")


def flag(name: str, value: Any) -> bool:
    """Return ``value`` as a bool, raising ``TypeError`` unless it is True or False."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


SUPPORTED_DTYPES = ("float32", "float64")


def run_dtype(fields: dict[str, Any]) -> np.dtype:
    """The floating dtype of a run from its initial ``fields`` (name -> value), refusing what it cannot use.

    Lists and arrays alike; booleans, complex numbers, objects and ragged lists raise ``TypeError``
    naming the field (without printing it); float16 and bfloat16 raise, naming the supported dtypes.
    """
    dtypes = []
    for name, value in fields.items():
        if isinstance(value, jax.core.Tracer) or isinstance(value, (jax.Array, np.ndarray)):
            dtype = np.dtype(value.dtype)
        else:
            try:
                dtype = np.asarray(value).dtype
            except (TypeError, ValueError) as error:
                raise TypeError(
                    f"{name} must be a real array, got a {type(value).__name__} that is not one (a ragged or non-numeric list?)"
                ) from error
        low = dtype.name in ("float16", "bfloat16") or (np.issubdtype(dtype, np.floating) and dtype.name not in SUPPORTED_DTYPES)
        if not low and (dtype == np.bool_ or not (np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer))):
            raise TypeError(f"{name} must be a real array, got dtype {dtype}")
        if low:
            raise TypeError(
                f"{name} has dtype {dtype.name}, which peridax does not support (too few bits for the "
                f"energy balance); supported dtypes: {', '.join(SUPPORTED_DTYPES)}"
            )
        dtypes.append(dtype)
    return np.dtype(jnp.result_type(*dtypes, float))


def steps_and_saves(steps: Any, save_every: Any) -> tuple[int, int]:
    """``(steps, save_every)`` as Python ints, raising unless both are >= 1 and ``save_every`` divides ``steps``."""
    steps = integer("steps", steps, minimum=1)
    save_every = integer("save_every", save_every, minimum=1)
    if steps % save_every:
        raise ValueError(f"save_every must divide steps; got steps={steps}, save_every={save_every}")
    return steps, save_every


def time_step(dt: Any, dtype: Any, *, per_member: int | None = None) -> Any:
    """Raise unless ``dt`` is finite, > 0 and stays > 0 in the run's ``dtype``; a scalar unless ``per_member``.

    ``per_member``: the batch size, for which ``dt`` may also have shape ``(per_member,)``.
    """
    if per_member is None or np.ndim(dt) == 0:
        scalar("dt", dt)
    elif np.shape(dt) != (per_member,):
        raise ValueError(f"dt must be a scalar or have shape ({per_member},) (one per member), got {np.shape(dt)}")
    positive("dt", dt)
    if is_concrete(dt):
        rounded = np.asarray(dt).astype(dtype)
        if np.any(rounded <= 0) or np.any(~np.isfinite(rounded)):
            info = np.finfo(dtype)
            raise ValueError(
                f"dt = {_show(_real('dt', dt))} s is not a positive normal number in the run's dtype "
                f"{np.dtype(dtype).name} (smallest {info.tiny:.3g}, largest {info.max:.3g})"
            )
    return dt


def stable_step(dt: Any, stable: Callable[[], Any], path: str, *, reads: Any, what: str = "model.stable_time_step()") -> None:
    """Raise unless a concrete ``dt`` (scalar or one per member) is at most ``stable()`` (the same shape).

    ``stable`` is called only when ``dt`` and ``reads`` (the model(s) it reads) are concrete, and
    then evaluated on the spot, also inside a caller's ``jit`` (``jax.ensure_compile_time_eval``):
    a traced model (a gradient with respect to the material) is not checked, and the check never
    becomes part of the caller's program. A tolerance of ``1e-9`` relative absorbs the round-off
    of computing the stable step.
    """
    if not (is_concrete(dt) and is_concrete(reads)):
        return
    with jax.ensure_compile_time_eval():
        limit = stable()
    limit = np.asarray(limit)
    steps = np.broadcast_to(np.asarray(dt, dtype=float), limit.shape)
    over = np.flatnonzero(~(steps <= limit * (1.0 + 1e-9)))
    if over.size == 0:
        return
    i = int(over[0])
    member = f" of member {i}" if limit.ndim else ""
    its = "its stable_time_step()" if limit.ndim else what
    raise ValueError(
        f"{path}: dt = {float(steps.flat[i]):.6g} s{member} exceeds {its} = {float(limit.flat[i]):.6g} s; "
        f"use dt <= {float(limit.flat[i]):.6g} or pass allow_unstable=True"
    )


def returns_shape(name: str, fn: Callable, shape: tuple[int, ...], args: tuple, signature: str) -> None:
    """Raise unless ``fn(*args)`` returns an array of ``shape`` (checked by ``jax.eval_shape``: nothing is computed)."""
    try:
        out = jax.eval_shape(fn, *args)
    except Exception as error:  # the user's callable failed on inputs of the documented shapes
        raise TypeError(
            f"{name} must be a callable {signature}; calling it on inputs of those shapes failed: "
            f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
        ) from error
    got = getattr(out, "shape", None)
    if got is None or tuple(got) != tuple(shape):
        raise ValueError(
            f"{name} must return an array of shape {tuple(shape)} ({signature}), got "
            + (f"shape {tuple(got)}" if got is not None else f"a {type(out).__name__}")
        )


def refuse(path: str, options: dict[str, Any], supported: tuple[str, ...], why: str) -> None:
    """Raise ``ValueError`` naming the first option of ``options`` set to a non-default value that ``path`` lacks."""
    for name, value in options.items():
        if name not in supported and value is not None and value is not False:
            raise ValueError(f"{path} does not support {name}: {why}")


def _show(a: np.ndarray) -> str:
    if a.ndim == 0:
        v = float(a)
        return repr(v) if math.isfinite(v) else str(v)
    return np.array2string(a, threshold=6)
