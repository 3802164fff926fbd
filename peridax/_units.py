"""Units (SI) and one-line descriptions of every quantity peridax stores or prints: one table for all.

``UNITS[name] = (units, description)``; ``"1"`` marks a dimensionless quantity, ``""`` a label
(text, a count, an index). The body is 2D (antiplane shear): u is the out-of-plane displacement,
energies are per unit thickness (J/m), densities are per unit volume (kg/m^3) with G in Pa so that
c_s = sqrt(G / rho). The results files attach these as ``units`` and ``description`` attributes.
"""

from __future__ import annotations

# Dimensions of the bond potential, from PD(u) = int_x int_y J f(eta^2 / r) / eps^3 dy dx in J/m (per
# unit thickness; dx dy in m^4, eps^3 in m^3): f is J/m^2, its argument eta^2 / r is m, so f'(0) is
# J/m^3 = Pa; checks: G = 2 pi f'(0) M_2 (Pa) and G_c = 4 f_inf M_2 (J/m^2), M_2 dimensionless.
# Body force: rho u_tt = F + b with rho in kg/m^3 and u_tt in m/s^2, so b (like F) is N/m^3 = Pa/m.
UNITS: dict[str, tuple[str, str]] = {
    # material (continuum and discrete constants)
    "potential": ("", "bond potential f (name)"),
    "influence": ("", "influence function J (name)"),
    "fp0": ("Pa", "f'(0): initial slope of the bond potential f (bond stiffness)"),
    "finf": ("J/m^2", "f_inf: limit of the bond potential f at infinite stretch"),
    "horizon": ("m", "horizon eps: the nonlocal interaction length"),
    "density": ("kg/m^3", "mass density rho"),
    "shear_modulus": ("Pa", "continuum shear modulus G"),
    "wave_speed": ("m/s", "shear wave speed c_s = sqrt(G / rho)"),
    "energy_release_rate": ("J/m^2", "continuum critical energy release rate G_c"),
    "discrete_shear_modulus": ("Pa", "shear modulus G_h of the discrete model on its grid"),
    "discrete_energy_release_rate": ("J/m^2", "critical energy release rate G_c,h of the discrete model"),
    "discrete_wave_speed": ("m/s", "long-wave shear speed c_s,h = sqrt(G_h / density) of the discrete model"),
    "stable_time_step": ("s", "largest stable velocity-Verlet step of the discrete model"),
    "dt": ("s", "time step"),
    "steps": ("", "number of time steps of the run"),
    "steps_per_save": ("", "time steps between two saves"),
    # grid
    "x": ("m", "node x coordinates (cell centres)"),
    "y": ("m", "node y coordinates (cell centres)"),
    "xy": ("m", "node positions (x, y), nodes in C order"),
    "mask": ("1", "1 where a node belongs to the body, 0 outside"),
    "spacing": ("m", "grid spacing h"),
    "size": ("m", "side lengths (Lx, Ly) of the body"),
    "position": ("m", "a point (x, y) in the plane: a vertex, a centre, a corner"),
    "radius": ("m", "a radius"),
    # scene inputs: initial state, loads, time, health limits
    "jump": ("m", "jump u+ - u- of the displacement across a pre-crack"),
    "wave_amplitude": ("m", "amplitude A of an initial standing wave"),
    "noise": ("m", "amplitude of the uniform random initial displacement noise"),
    "collar_amplitude": ("m", "displacement U of the collar's face"),
    "body_force_amplitude": ("N/m^3", "peak body force b (force per unit area of the plate per unit thickness)"),
    "ramp": ("s", "ramp time of a load"),
    "duration": ("s", "simulated time"),
    "dt_fraction": ("1", "time step as a fraction of the stable step"),
    "figure_times": ("s", "times of the field snapshots"),
    "max_displacement": ("m", "health bound on max |u|"),
    "max_energy_residual": ("1", "health bound on |energy residual| (relative to the energy put in)"),
    # solution time series
    "t": ("s", "time of each save"),
    "u": ("m", "antiplane displacement u at each save"),
    "v": ("m/s", "velocity du/dt at each save"),
    "kinetic": ("J/m", "kinetic energy rho/2 h^2 sum v^2 (per unit thickness)"),
    "potential_energy": ("J/m", "peridynamic strain energy PD_h(u) (per unit thickness)"),
    "work": ("J/m", "h^2 sum b u: potential of the body force (per unit thickness)"),
    "load_work": ("J/m", "time integral of h^2 sum b_t u: work of a time-dependent body force"),
    "collar_work": ("J/m", "work done by the prescribed boundary displacement (collar)"),
    "dissipated": ("J/m", "energy dissipated by broken bonds (irreversible runs)"),
    "history": ("1", "per-bond history variable (irreversible runs: largest stretch / critical stretch)"),
    "first_bad_step": ("", "first step that failed a health check; -1 when healthy"),
    "bad_check": ("", "index of the failed health check"),
    "bad_value": ("", "value of the quantity that failed the health check (its own units)"),
    # derived fields and diagnostics
    "damage": ("1", "damage: fraction of broken bonds at each node, 0 (intact) to 1"),
    "crack_length": ("m", "length of the crack (the damaged set) at each save"),
    # bookkeeping
    "scene": ("", "the complete scene as TOML text (defaults and overrides included)"),
    "commits": ("", "chunks committed; the valid slot is slots/<(commits - 1) % 2>"),
    "saves_completed": ("", "saves completed, the initial state included"),
    "chunk": ("", "chunks completed"),
    "step": ("", "time steps completed"),
    "time": ("s", "time at the end of the last completed chunk"),
    "key": ("", "random state of the run (jax.random key data)"),
}


def unit(name: str) -> str:
    """The units of ``name`` alone (``"Pa"``, ``"m/s"``; ``"1"`` dimensionless, ``""`` a label)."""
    return units(name)[0]


def with_unit(text: str, name: str) -> str:
    """``text`` followed by the units of ``name`` in brackets (``"horizon eps (m)"``); unchanged when it has none."""
    u = unit(name)
    return text if u in ("", "1") else f"{text} ({u})"


def units(name: str) -> tuple[str, str]:
    """``(units, description)`` of a stored quantity; the solution's ``potential`` is the strain energy."""
    if name not in UNITS:
        raise KeyError(f"no units recorded for {name!r}: add it to peridax._units.UNITS")
    return UNITS[name]
