"""Crack set over the saves of a run: tips, length, speed and process zone per save (docs/fracture.md)."""

from __future__ import annotations

import numpy as np

from .. import _checks
from ..integrate import Solution
from ..model import Model
from ._crackset import crack_set


def track_tips(
    model: Model, u, t=None, *, collar=None, history=None, window: int = 5, irreversible: bool | None = None, **options
) -> dict:
    """Crack set over the saves of a run: tips, length (m), its rate (m/s) and the process zone.

    ``u`` is the run's :class:`peridax.Solution` (from :func:`peridax.simulate`, or
    :func:`peridax.io.load` of a results file), whose ``t`` are the times; or bare arrays: ``u``
    ``(n, nx, ny)`` at times ``t`` ``(n,)`` (s, increasing). ``collar`` the scene's
    ``boundary_displacement`` ``g(t, x)`` (evaluated at ``model.collar_coordinates()``), an
    array ``(px, py)`` or ``None``; ``history`` ``(n, K, nx, ny)`` or ``None``. ``speed`` is
    the slope of a least-squares line through ``length`` over ``window`` saves (odd, >= 3;
    fewer at the ends): the rate of crack advance, the tip speed of a single running tip.
    Returns ``t``, ``tips`` ``(n, max_tips, 2)`` (unused rows 0), ``tip_count``, ``length``,
    ``speed``, ``off_crack_length``, ``process_zone_area``, ``process_zone_size`` (largest
    over tips) per save. Other keywords as :func:`crack_set`.

    ``irreversible``: the run's bonds stay broken, so each save's crack set keeps the previous
    one's faces (``previous`` of :func:`crack_set`). Read from a Solution (an irreversible run
    holds its bond ``history``); an explicit value that contradicts it is refused, and bare
    arrays, which do not say, need it given.
    """
    u, t, irreversible = _run_saves(u, t, irreversible)
    if u.ndim != 3 or t.shape != u.shape[:1]:
        raise ValueError(f"u must have shape (n, nx, ny) and t shape (n,); got u {u.shape}, t {t.shape}")
    _checks.finite("t", t)
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    window = _checks.integer("window", window, minimum=3)
    if window % 2 == 0:
        raise ValueError(f"window must be odd, got {window}")
    if history is not None and np.shape(history)[:1] != t.shape:
        raise ValueError(f"history must have shape (n, K, nx, ny) with n = {len(t)}, got {np.shape(history)}")
    xc = model.collar_coordinates() if callable(collar) else None
    sets: list = []
    for i, ti in enumerate(t):
        g = collar(ti, xc) if callable(collar) else collar
        before = sets[-1] if irreversible and sets else None
        h = None if history is None else history[i]
        sets.append(crack_set(model, u[i], collar=g, history=h, previous=before, **options))
    return _history(sets, t, window)


def _run_saves(u, t, irreversible) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(u, t, irreversible)`` of a :class:`Solution` (``t`` must not be given) or of bare arrays (``irreversible`` must be)."""
    if isinstance(u, Solution):
        if t is not None:
            raise TypeError("track_tips: t comes from the Solution (its save times); pass t only with bare arrays u")
        if u.u is None:
            raise ValueError(f"track_tips: the Solution holds no displacement (its saves kept {u.kept!r}); run with save='state'")
        ran = u.history is not None  # an irreversible run carries (and returns) its bond history
        if irreversible is not None and _checks.flag("irreversible", irreversible) != ran:
            raise ValueError(
                f"track_tips: irreversible={irreversible} contradicts the run: it was "
                f"{'irreversible (its Solution holds the bond history)' if ran else 'reversible (no bond history)'}; "
                "leave irreversible out to use the run's"
            )
        return np.asarray(u.u), np.asarray(u.t, dtype=np.float64), ran
    if irreversible is None:
        raise TypeError(
            "track_tips: irreversible must be given with bare arrays u, t (True for an irreversible run: its crack never "
            "shrinks); or pass the run's Solution (peridax.simulate's, or peridax.io.load of its results file), which says"
        )
    if t is None:
        raise TypeError("track_tips: t (the save times, s) is needed with bare arrays u; or pass the run's Solution")
    return np.asarray(u), np.asarray(t, dtype=np.float64), _checks.flag("irreversible", irreversible)


def _history(sets, t: np.ndarray, window: int) -> dict:
    rows = crack_rows(sets, t, max(1, max((len(s.tips) for s in sets), default=0)))
    return {**rows, "speed": crack_speed(t, rows["length"], window)}


def crack_rows(sets, t, max_tips: int) -> dict:
    """Per-save arrays of a list of :class:`CrackSet` (all but ``speed``): ``tips`` padded with 0 to ``max_tips``.

    ``tip_count`` is the number of tips found (it may exceed ``max_tips``; the first ``max_tips`` are kept).
    """
    count = np.array([len(s.tips) for s in sets], dtype=np.int64)
    tips = np.zeros((len(sets), max_tips, 2))
    for i, s in enumerate(sets):
        tips[i, : min(len(s.tips), max_tips)] = s.tips[:max_tips]
    return {
        "t": np.asarray(t, dtype=np.float64),
        "tips": tips,
        "tip_count": count,
        "length": np.array([s.length for s in sets]),
        "off_crack_length": np.array([s.off_crack_length for s in sets]),
        "process_zone_area": np.array([s.process_zone_area for s in sets]),
        "process_zone_size": np.array([s.process_zone_size.max(initial=0.0) for s in sets]),
    }


def crack_speed(t, length, window: int = 5) -> np.ndarray:
    """Rate of crack advance (m/s) per save: slope of a least-squares line through ``length`` over ``window`` saves (fewer at the ends).

    ``v = sum (t - t_mean)(L - L_first) / sum (t - t_mean)^2`` over the window (``sum (t - t_mean) = 0``,
    so ``L_first`` does not change the slope): exactly 0 where the length does not change (a stopped
    crack reads 0 m/s, not round-off).
    """
    t, length = np.asarray(t, dtype=np.float64), np.asarray(length, dtype=np.float64)
    half, speed = window // 2, np.zeros(len(t))
    for i in range(len(t)):
        lo, hi = max(0, i - half), min(len(t), i + half + 1)
        if hi - lo >= 2:
            dt, dl = t[lo:hi] - t[lo:hi].mean(), length[lo:hi] - length[lo]
            speed[i] = np.sum(dt * dl) / np.sum(dt * dt)
    return speed


CRACK_UNITS = {
    "t": "s",
    "tips": "m",
    "tip_count": "1",
    "length": "m",
    "speed": "m/s",
    "off_crack_length": "m",
    "process_zone_area": "m^2",
    "process_zone_size": "m",
}
CRACK_DESCRIPTIONS = {
    "t": "time of the save",
    "tips": "crack tips (x, y) of the crack set per save, rows past tip_count are 0",
    "tip_count": "number of crack tips of the crack set",
    "length": "crack-set length: Cauchy-Crofton count of the broken bonds crossing the crack set",
    "speed": "rate of crack advance: least-squares slope of length over 5 saves",
    "off_crack_length": "Cauchy-Crofton count of the broken bonds that do not cross the crack set",
    "process_zone_area": "area of the nodes with off-crack broken bonds within 2 eps of a tip",
    "process_zone_size": "largest distance of a process-zone node from its tip",
}


def crack_history(model: Model, u, t=None, **options) -> dict:
    """:func:`track_tips` as ``{name: array}`` plus ``units`` ``{name: unit}``: a results file's ``crack`` group.

    Arrays per save (first axis ``n``): ``t`` (s), ``tips`` ``(n, max_tips, 2)`` (m, rows past
    ``tip_count`` are 0), ``tip_count``, ``length`` (m), ``speed`` (m/s), ``off_crack_length``
    (m), ``process_zone_area`` (m^2), ``process_zone_size`` (m). ``u`` (a Solution or arrays),
    ``t`` and keywords as :func:`track_tips`: irreversibility comes from a Solution.
    """
    track = track_tips(model, u, t, **options)
    return {**{k: np.asarray(v) for k, v in track.items()}, "units": dict(CRACK_UNITS)}
