r"""How derivatives go through a run: one object per method, each refusing the runs it cannot serve.

``simulate``, ``simulate_chunks`` and ``sweep`` take ``adjoint=`` one of

* :class:`AutodiffAdjoint` (``"autodiff"``): JAX's own rules, forward and reverse mode, every run;
  reverse mode recomputes each save chunk (``jax.checkpoint``).
* :class:`SymmetricAdjoint` (``"symmetric"``): reverse mode; each force evaluation's cotangent
  ``(dF/du)^T lam = (dF/du) lam`` (``F = -grad PD_h / h^2``, so ``dF/du`` is symmetric) is a
  forward-mode stencil sum (:mod:`peridax.integrate._adjoint`).
* :class:`ReversibleAdjoint` (``"reversible"``): reverse mode; velocity Verlet stepped back from each
  save, ``p_n = p_{n+1} - dt a_{n+1}``, ``u_n = u_{n+1} - dt p_n``, nothing stored between saves
  (:mod:`peridax.integrate._reversible`).
* :class:`FusedAdjoint` (``"fused"``): forward mode; the force's JVP rule computes the force and two
  tangents per bond pass (:mod:`peridax.integrate._fused`).

The strings are the former spelling and still accepted (:func:`of`). Each object's :meth:`check`
refuses, before any work, a run its rule does not cover (the bond history of ``irreversible=True``,
a moving collar, a time-dependent body force), and :meth:`serving` turns JAX's error for a mode it
has no rule for into one naming the adjoint, the entry point and what to use instead: no run
quietly falls back to another method.
"""

from __future__ import annotations

import abc
import contextlib
from collections.abc import Callable, Iterator
from typing import Any, ClassVar

import equinox as eqx
from jaxtyping import Array

from ..model import Model
from . import _adjoint, _fused


class AbstractAdjoint(eqx.Module):
    """How derivatives go through a run: the force the steps evaluate, and the runs and modes it serves."""

    name: ClassVar[str]  # the former string spelling of ``adjoint=``
    steps_back: ClassVar[bool] = False  # reverse mode steps velocity Verlet back (peridax.integrate._reversible)
    modes: ClassVar[str] = "forward and reverse mode"
    # run feature -> what to use instead, for the features this adjoint's rule does not cover
    refuses: ClassVar[dict[str, str]] = {}

    @abc.abstractmethod
    def force(self, model: Model) -> Callable[[Array], Array]:
        """``u -> F(u)`` (Pa/m) for the steps of a run without history or moving collar."""

    def check(self, options: Any, path: str) -> None:
        """Raise ``ValueError`` if the run of ``options`` (its ``irreversible``, ``boundary_displacement`` and
        ``body_force``) on the entry point ``path`` has a feature this adjoint's rule does not cover."""
        for feature, instead in self.refuses.items():
            if _has(options, feature):
                raise ValueError(
                    f"{path}(adjoint={type(self).__name__}()) cannot serve a run with {feature}: {self._why(feature)}; "
                    f"use adjoint={instead}"
                )

    def _why(self, feature: str) -> str:
        """Why this adjoint's rule does not cover ``feature``."""
        return {
            "irreversible=True": "the force of a run with bond history is the history-softened force, not the model's "
            f"force its {self.modes} rule is written for",
            "a boundary_displacement": "with a moving collar the force and the collar reaction are the energy's gradient "
            f"in (u, g), not the model's force its {self.modes} rule is written for",
        }[feature]

    @contextlib.contextmanager
    def serving(self, path: str) -> Iterator[None]:
        """Around the compiled call of ``path``: JAX's error for a mode this adjoint has no rule for, made plain."""
        yield


class AutodiffAdjoint(AbstractAdjoint):
    """JAX's own rules through every step: forward and reverse mode (reverse recomputes each save chunk); every run."""

    name: ClassVar[str] = "autodiff"

    def force(self, model: Model) -> Callable[[Array], Array]:
        return model.force


class SymmetricAdjoint(AbstractAdjoint):
    """Reverse mode with the force's cotangent as a forward-mode product, ``(dF/du)^T lam = (dF/du) lam``.

    Serves ``jax.grad``/``jax.vjp`` of runs without bond history or moving collar (the force of
    those is another function of ``u``: use :class:`AutodiffAdjoint`); its ``jax.custom_vjp``
    has no forward mode (use :class:`AutodiffAdjoint` or :class:`FusedAdjoint`).
    """

    name: ClassVar[str] = "symmetric"
    modes: ClassVar[str] = "reverse mode"
    refuses: ClassVar[dict[str, str]] = {
        "irreversible=True": "AutodiffAdjoint()",
        "a boundary_displacement": "AutodiffAdjoint()",
    }

    def force(self, model: Model) -> Callable[[Array], Array]:
        return lambda u: _adjoint.symmetric_force((model, u))

    @contextlib.contextmanager
    def serving(self, path: str) -> Iterator[None]:
        with _forward_mode_refused(self, path):
            yield


class ReversibleAdjoint(AbstractAdjoint):
    """Reverse mode by stepping velocity Verlet back from each save: one pass of ``F`` and ``(dF/du) lam`` per step back.

    Serves ``jax.grad``/``jax.vjp`` of runs that can be stepped back: no bond history (it forgets),
    no moving collar, a constant body force (the time-dependent ones are not implemented here);
    no forward mode (use :class:`AutodiffAdjoint` or :class:`FusedAdjoint`).
    """

    name: ClassVar[str] = "reversible"
    steps_back: ClassVar[bool] = True
    modes: ClassVar[str] = "reverse mode"
    refuses: ClassVar[dict[str, str]] = {
        "irreversible=True": "AutodiffAdjoint()",
        "a boundary_displacement": "AutodiffAdjoint()",
        "a time-dependent body_force": "SymmetricAdjoint() or AutodiffAdjoint()",
    }

    def force(self, model: Model) -> Callable[[Array], Array]:
        """``model.force``: the one force outside the steps (at ``u0``); the steps are :mod:`peridax.integrate._reversible`'s."""
        return model.force

    def _why(self, feature: str) -> str:
        if feature == "irreversible=True":
            return "it steps velocity Verlet back in time, and the bond history forgets (a bond past critical stays so)"
        return "it steps velocity Verlet back in time, with constant loads only (moving loads are not implemented)"

    @contextlib.contextmanager
    def serving(self, path: str) -> Iterator[None]:
        with _forward_mode_refused(self, path):
            yield


class FusedAdjoint(AbstractAdjoint):
    """Forward mode with the force's JVP rule computing the force and its tangents in one bond pass (two per pass).

    Serves ``jax.jvp``/``jax.jacfwd`` of runs without bond history or moving collar (use
    :class:`AutodiffAdjoint` for those). The rule's force is computed with its tangent, so
    ``jax.grad``/``jax.vjp``/``jax.linearize`` cannot split the two: reverse mode is refused
    (use :class:`SymmetricAdjoint` or :class:`ReversibleAdjoint`).
    """

    name: ClassVar[str] = "fused"
    modes: ClassVar[str] = "forward mode"
    refuses: ClassVar[dict[str, str]] = {
        "irreversible=True": "AutodiffAdjoint()",
        "a boundary_displacement": "AutodiffAdjoint()",
    }

    def force(self, model: Model) -> Callable[[Array], Array]:
        return lambda u: _fused.fused_force((model, u))

    @contextlib.contextmanager
    def serving(self, path: str) -> Iterator[None]:
        try:
            yield
        except ValueError as error:  # JAX's partial evaluation: the primal force depends on the tangent
            if "Linearization failed" not in str(error):
                raise
            raise ValueError(
                f"{path}(adjoint=FusedAdjoint()) serves forward mode only (jax.jvp, jax.jacfwd): its force is computed "
                "in one pass with its tangent, which jax.grad, jax.vjp and jax.linearize cannot split; for reverse mode "
                "use adjoint=SymmetricAdjoint() or ReversibleAdjoint()"
            ) from error


BY_NAME: dict[str, type[AbstractAdjoint]] = {
    cls.name: cls for cls in (AutodiffAdjoint, SymmetricAdjoint, ReversibleAdjoint, FusedAdjoint)
}


def of(adjoint: str | AbstractAdjoint, path: str) -> AbstractAdjoint:
    """The adjoint object for ``adjoint=`` of the entry point ``path``: an :class:`AbstractAdjoint`, or its former string."""
    if isinstance(adjoint, AbstractAdjoint):
        return adjoint
    if isinstance(adjoint, str) and adjoint in BY_NAME:
        return BY_NAME[adjoint]()
    objects = ", ".join(f"{cls.__name__}() ({name!r})" for name, cls in BY_NAME.items())
    raise ValueError(f"{path}: adjoint must be one of peridax.integrate's {objects}; got {adjoint!r}")


def _has(options: Any, feature: str) -> bool:
    """Whether the run of ``options`` has ``feature`` (a key of :attr:`AbstractAdjoint.refuses`)."""
    return {
        "irreversible=True": options.irreversible is True,
        "a boundary_displacement": options.boundary_displacement is not None,
        "a time-dependent body_force": callable(options.body_force),
    }[feature]


@contextlib.contextmanager
def _forward_mode_refused(adjoint: AbstractAdjoint, path: str) -> Iterator[None]:
    """JAX's ``TypeError`` for forward mode through a ``jax.custom_vjp``, naming ``adjoint`` and what serves forward mode."""
    try:
        yield
    except TypeError as error:
        if "custom_vjp" not in str(error):
            raise
        raise TypeError(
            f"{path}(adjoint={type(adjoint).__name__}()) serves reverse mode only (its rule is a jax.custom_vjp): "
            "jax.jvp and jax.jacfwd need adjoint=AutodiffAdjoint() or FusedAdjoint()"
        ) from error
