"""What a run returns: :class:`Solution` (saves, energies, run health) and :class:`RunError`."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .. import _checks


class RunError(RuntimeError):
    """A run went bad; the message names the first bad step, its time and the quantity that failed."""


# what Solution.bad_check means: index into this tuple
CHECKS = ("healthy", "non-finite state", "max_displacement", "max_energy_residual")


class Solution(eqx.Module):
    """Saves of a run; every series has a leading time axis ``(n_saves, ...)`` (after a batch axis for sweeps).

    Saves are at steps ``0, save_every, 2 save_every, ..., steps`` (the initial state included).
    What a save keeps is the run's save request (``kept``): ``"state"`` (``u``, ``v`` and the
    energies), ``"u"``, ``"uv"``, ``"energies"``, ``"norm"`` (``observed`` = ``||u||_L2``) or a
    callable ``observe(u, v)`` (``observed`` = its pytree); what was not kept is ``None``.
    """

    t: Float[Array, " n"]
    dt: Float[Array, ""]
    first_bad_step: Int[Array, ""]  # first step that failed a check; -1 when healthy
    u: Float[Array, "n nx ny"] | None = None
    v: Float[Array, "n nx ny"] | None = None
    kinetic: Float[Array, " n"] | None = None  # rho/2 h^2 sum_D v^2
    potential: Float[Array, " n"] | None = None  # PD_h(u, g(t))
    work: Float[Array, " n"] | None = None  # h^2 sum_D b u
    load_work: Float[Array, " n"] | None = None  # int_0^t int b_t u dx dt
    collar_work: Float[Array, " n"] | None = None  # int_0^t dPD_h/dg . g_t dt
    bad_check: Int[Array, ""] = eqx.field(default=0, converter=jnp.asarray)  # index into CHECKS
    bad_value: Float[Array, ""] = eqx.field(default=0.0, converter=jnp.asarray)  # the quantity that failed
    dissipated: Float[Array, " n"] | None = None  # energy dissipated by broken bonds (irreversible runs)
    history: Array | None = None  # final per-bond history (K, nx, ny) (irreversible runs)
    observed: Any = None  # the reduced save ("norm" or a callable's pytree)
    kept: Any = eqx.field(static=True, default="state")  # the save request

    @property
    def saved(self) -> Any:
        """What the save request kept: ``u`` (``"u"``, ``"state"``), ``(u, v)`` (``"uv"``), else ``observed``."""
        if self.kept in ("u", "state"):
            return self.u
        return (self.u, self.v) if self.kept == "uv" else self.observed

    @property
    def total_energy(self) -> Float[Array, " n"]:
        """``E(t) = kinetic + potential - work`` (``+ dissipated`` for irreversible runs)."""
        self._need_energies("total_energy")
        assert self.kinetic is not None and self.potential is not None and self.work is not None  # checked above; saved together
        total = self.kinetic + self.potential - self.work
        return total if self.dissipated is None else total + self.dissipated

    @property
    def energy_scale(self) -> Float[Array, " n"]:
        """Energy put in up to each save (J), what the residual is relative to: :func:`energy_input` of the series."""
        self._need_energies("energy_scale")
        return energy_input(self.kinetic, self.potential, self.work, self.load_work, self.collar_work, self.dissipated)

    @property
    def energy_residual(self) -> Float[Array, " n"]:
        """``(E(t) - E(0) + int_0^t int b_t u - W_collar(t)) / energy_scale(t)``: zero for exact dynamics."""
        total = self.total_energy  # checks the energies were saved
        assert self.load_work is not None and self.collar_work is not None  # saved with the other energies
        balance = total - total[..., :1] + self.load_work - self.collar_work
        return balance / self.energy_scale

    @property
    def healthy(self) -> Array:
        """True where no check failed (one entry per member of a batched run)."""
        return self.first_bad_step < 0

    def _need_energies(self, name: str) -> None:
        if self.kinetic is None:
            raise ValueError(
                f"Solution.{name} needs the energies, which this run did not save (save={self.kept!r}); "
                "run with save='state' or save='energies'"
            )

    def raise_if_bad(self) -> Solution:
        """Raise :class:`RunError` naming each bad member's first bad step, time and quantity; else return self."""
        shape = np.shape(self.first_bad_step)
        steps = np.asarray(self.first_bad_step).ravel()
        bad = np.flatnonzero(steps >= 0)
        if bad.size == 0:
            return self
        checks, values, dts = (np.broadcast_to(np.asarray(a), shape).ravel() for a in (self.bad_check, self.bad_value, self.dt))
        lines = [
            (f"member {tuple(int(j) for j in np.unravel_index(i, shape))}: " if shape else "")
            + _describe(int(steps[i]), float(steps[i] * dts[i]), int(checks[i]), float(values[i]))
            for i in bad
        ]
        raise RunError(
            "peridax.simulate: " + "; ".join(lines) + ". Reduce dt (see model.stable_time_step()) or the loading, "
            "or pass throw=False to inspect the Solution"
        )


def _describe(step: int, time: float, check: int, value: float) -> str:
    what = {
        1: f"the state is not finite (max |u| + |v| = {value})",
        2: f"max |u| = {value:.6g} m passed max_displacement",
        3: f"the energy residual {value:.6g} passed max_energy_residual",
    }[check]
    return f"the run went bad at step {step} (t = {time:.6g} s): {what}"


def initial_input(kinetic, potential, work):
    """``(K_0 + P_0 + |W_0|, W_0)`` from the energies at the first save: the energy a run starts with."""
    return kinetic + jnp.abs(potential) + jnp.abs(work), work


def put_in(start, running, energies):
    """One save of the energy put in: ``(running, S)`` with ``running`` the max so far of ``|A_b| + |W_collar|``.

    ``S = K_0 + P_0 + |W_0| + max_{s <= t} (|W(s) - W_0 - L(s)| + |W_collar(s)|) + D(t)``, at least
    the dtype's smallest normal number; ``A_b = W - W_0 - L`` is the work of the body force on the
    moving body (``int_0^t int b u_t``), ``L = int_0^t int b_t u`` and ``D`` the dissipated energy
    (docs/stability.md, "The energy alarm").
    """
    kinetic, potential, work, load_work, collar_work, dissipated = energies
    base, work0 = start
    running = jnp.maximum(running, jnp.abs(work - work0 - load_work) + jnp.abs(collar_work))
    scale = base + running + (0.0 if dissipated is None else dissipated)
    return running, jnp.maximum(scale, jnp.finfo(jnp.result_type(kinetic)).tiny)


def energy_input(kinetic, potential, work, load_work, collar_work, dissipated=None):
    """The energy put in up to each save (series along the last axis; batch axes first): :func:`put_in`'s ``S``."""
    start = initial_input(kinetic[..., :1], potential[..., :1], work[..., :1])
    flow = jnp.abs(work - start[1] - load_work) + jnp.abs(collar_work)
    running = jax.lax.cummax(flow, axis=flow.ndim - 1)
    return put_in(start, running, (kinetic, potential, work, load_work, collar_work, dissipated))[1]


def report(sol: Solution, throw: bool) -> Solution:
    """``sol`` when ``throw`` is False; else raise :class:`RunError` on a bad run (under a trace: ``eqx.error_if``)."""
    if not throw:
        return sol
    if not _checks.is_concrete((sol.first_bad_step, sol.bad_check, sol.bad_value, sol.dt)):  # under jit, vmap or grad
        messages = [f"peridax.simulate: the run went bad ({c}); pass throw=False to see the step" for c in CHECKS[1:]]
        bad = sol.first_bad_step >= 0
        if jnp.ndim(bad):
            return eqx.error_if(sol, jnp.any(bad), "peridax: a member of the batch went bad; pass throw=False to see which")
        return eqx.branched_error_if(sol, bad, jnp.clip(sol.bad_check - 1, 0, 2), messages)
    return sol.raise_if_bad()
