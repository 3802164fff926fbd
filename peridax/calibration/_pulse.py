r"""Calibration through simulation: the arrival time of a plane-wave pulse in a periodic strip.

A Gaussian pulse ``u0 = A exp(-(x - x0)^2 / (2 w^2))`` with ``v0 = -c_h du0/dx``
(``c_h = sqrt(G_h / rho)``, the model's own long-wave speed, so that the pulse
runs right) crosses a sensor line ``x = x_s``. The arrival time is the
centroid of the squared sensor signal ``s(t)`` (the displacement averaged over
the sensor line),

    t_a = sum_n t_n s_n^2 / sum_n s_n^2,

a smooth function of the parameters (no thresholds, no argmax), so
``jax.jvp``/``jax.grad`` go through it and through :func:`peridax.simulate`.
For a pulse that keeps its shape, ``t_a = (x_s - x0) / c`` exactly; the
dispersion of the model (a pulse of width ``w`` sees ``k ~ 1/w``) makes it
slightly later, by ``O((eps / w)^2)``.

:func:`calibrate_by_arrival` fits ``fp0`` (so ``G`` at fixed density) by
Newton's method on ``log fp0``, with the derivative of the arrival time from
forward mode (``jax.jvp``: one parameter, so one tangent, and memory that does
not grow with the number of steps).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from .. import _compile
from ..integrate import simulate
from ..model import Model


def pulse(model: Model, *, source: float, width: float, amplitude: float = 1e-6) -> tuple[Array, Array]:
    """Initial ``(u0, v0)`` of a right-running Gaussian pulse centred at ``x = source`` (m), width ``width`` (m)."""
    x = model.grid.coordinates()[..., 0]
    u0 = amplitude * jnp.exp(-0.5 * ((x - source) / width) ** 2)
    c = model.wave_speed
    v0 = c * (x - source) / width**2 * u0  # -c du0/dx
    return u0, v0


def arrival_time(
    model: Model, *, source: float, sensor: float, width: float, dt: float, steps: int, save_every: int = 1
) -> Array:
    """Arrival time (s) at the sensor line ``x = sensor`` of the pulse of :func:`pulse`: the centroid of ``s(t)^2``.

    The grid must be periodic; ``steps * dt`` must cover the passage of the
    pulse past the sensor, and end before its wrapped-around front returns.
    """
    if model.grid.boundary != "periodic":
        raise ValueError(f"arrival_time needs a periodic strip; the grid is {model.grid.boundary!r}")
    u0, v0 = pulse(model, source=source, width=width)
    sol = simulate(model, u0, v0, dt=dt, steps=steps, save_every=save_every, allow_unstable=True)
    x = model.grid.coordinates()[:, 0, 0]
    i = jnp.argmin(jnp.abs(x - sensor))
    assert sol.u is not None  # the default save, "state", keeps u
    s2 = jnp.mean(sol.u[:, i, :], axis=-1) ** 2
    return jnp.sum(sol.t * s2) / jnp.sum(s2)


def measured_wave_speed(
    model: Model, *, source: float, sensor: float, width: float, dt: float, steps: int, save_every: int = 1
) -> Array:
    """``(x_sensor - source) / t_a`` in m/s, with ``x_sensor`` the sensor node's position."""
    x = model.grid.coordinates()[:, 0, 0]
    xs = x[jnp.argmin(jnp.abs(x - sensor))]
    return (xs - source) / arrival_time(
        model, source=source, sensor=sensor, width=width, dt=dt, steps=steps, save_every=save_every
    )


def _with_fp0(model: Model, log_fp0: Array) -> Model:
    return eqx.tree_at(lambda m: m.material.potential.fp0, model, jnp.exp(log_fp0))


@_compile.jit
def _arrival_and_slope(model: Model, log_fp0: Array, source, sensor, width, dt, steps, save_every):
    def t_a(log_fp0):
        return arrival_time(
            _with_fp0(model, log_fp0), source=source, sensor=sensor, width=width, dt=dt, steps=steps, save_every=save_every
        )

    return jax.jvp(t_a, (log_fp0,), (jnp.ones_like(log_fp0),))


def calibrate_by_arrival(
    model: Model,
    *,
    wave_speed: float,
    source: float,
    sensor: float,
    width: float,
    dt: float,
    steps: int,
    save_every: int = 1,
    iterations: int = 4,
) -> tuple[Model, list[float]]:
    """Fit ``fp0`` so that the simulated pulse arrives at ``(x_s - source) / wave_speed``.

    Newton on ``log fp0`` with ``d t_a / d log fp0`` from ``jax.jvp`` through
    :func:`peridax.simulate`. ``dt`` stays fixed; keep it below the stable step
    of the stiffest model the iteration visits. Returns the fitted model and the
    relative arrival-time errors ``t_a / t_target - 1`` of the start and of each iterate.
    """
    x = model.grid.coordinates()[:, 0, 0]
    target = (float(x[jnp.argmin(jnp.abs(x - sensor))]) - source) / wave_speed
    log_fp0 = jnp.log(model.material.potential.fp0)
    errors = []
    for i in range(iterations + 1):
        t_a, slope = _arrival_and_slope(model, log_fp0, source, sensor, width, dt, steps, save_every)
        errors.append(float(t_a / target - 1.0))
        if i < iterations:
            log_fp0 = log_fp0 - (t_a - target) / slope
    return _with_fp0(model, log_fp0), errors
