"""Names that moved before the first release: asking the old place for one is an ``AttributeError`` that says where it lives.

One table, ``MOVED[module][name] = "peridax.<package>.<name>"``, read by the module
``__getattr__`` of each old place (called only for a name the module does not define).
"""

from __future__ import annotations

_TOP = {
    "integrate": ("simulate_chunks", "CHECKS"),
    "batch": ("simulate_decomposed", "MemoryEstimate", "pair_sweep", "parameter_sweep", "stack_models", "sweep", "sweep_memory"),
    "calibration": (
        "Calibration",
        "Constants",
        "constants",
        "shear_strength",
        "shear_stress",
        "Identifiability",
        "arrival_time",
        "calibrate_by_arrival",
    ),
    "fracture": (
        "crack_opening",
        "opened_crack_energy",
        "periodic_step",
        "crack_tips",
        "CrackSet",
        "crack_history",
        "track_tips",
        "crack_path_length",
        "mode_iii_crack_field",
        "bond_elongation",
        "critical_bonds",
        "critical_count",
        "Nucleation",
        "unstable_area",
        "bond_history",
    ),
    "experiments": ("mode_iii_edge_crack", "nucleation_plate", "nucleation_report", "track_crack"),
    "limit": (
        "convergence_study",
        "ConvergenceStudy",
        "eigenmode_solution",
        "local_reference",
        "LocalModel",
        "mode_frequencies",
        "ModeFrequencies",
        "standing_wave",
        "verlet_frequency",
        "wave_vector",
    ),
}
_EXPERIMENTS = (
    "crack_tip",
    "edge_crack_scene",
    "griffith_displacement",
    "mode_iii_edge_crack",
    "nucleation_plate",
    "nucleation_report",
    "nucleation_scene",
    "path_deviation",
    "track_crack",
)

MOVED: dict[str, dict[str, str]] = {
    "peridax": {
        **{name: f"peridax.{package}.{name}" for package, names in _TOP.items() for name in names},
        "SweepResult": "peridax.integrate.Solution",
        "critical_stretch": "peridax.fracture.bond_critical_stretch",
        "build_scene": "peridax.scene.build",
        "load_scene": "peridax.scene.load",
        "SceneError": "peridax.scene.SceneError",
    },
    "peridax.fracture": {name: f"peridax.experiments.{name}" for name in _EXPERIMENTS},
    "peridax.limit": {name: f"peridax.advise.{name}" for name in ("TARGETS", "Candidate", "Recommendation", "recommend")},
    "peridax.io": {name: f"peridax.scene.{name}" for name in ("embedded_scenes", "embedded_scene_text", "read_scene_file")},
}


def missing(module: str, name: str) -> AttributeError:
    """The error for ``module.name``: where the name lives now, if it moved."""
    new = MOVED.get(module, {}).get(name)
    return AttributeError(f"module {module!r} has no attribute {name!r}" + (f"; it moved to {new}" if new else ""))
