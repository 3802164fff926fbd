"""Fracture: damage, broken bonds, the crack set, its length and tips, nucleation, the LEFM energy, notches and pre-cracks, the strip's Griffith threshold, steady crack speed and energy per crack advance."""

from typing import NoReturn

from .. import _moved
from ..model import bond_history as bond_history
from ._crackfield import crack_path_length as crack_path_length
from ._crackfield import mode_iii_crack_field as mode_iii_crack_field
from ._cracks import crack_opening as crack_opening
from ._cracks import opened_crack_energy as opened_crack_energy
from ._cracks import periodic_step as periodic_step
from ._cracks import subtended_angle as subtended_angle
from ._crackset import CrackSet as CrackSet
from ._crackset import crack_set as crack_set
from ._crackset import crack_tips as crack_tips
from ._cracktrack import CRACK_DESCRIPTIONS as CRACK_DESCRIPTIONS
from ._cracktrack import CRACK_UNITS as CRACK_UNITS
from ._cracktrack import crack_history as crack_history
from ._cracktrack import crack_rows as crack_rows
from ._cracktrack import crack_speed as crack_speed
from ._cracktrack import track_tips as track_tips
from ._diagnostics import Nucleation as Nucleation
from ._diagnostics import bond_critical_stretch as bond_critical_stretch
from ._diagnostics import bond_elongation as bond_elongation
from ._diagnostics import crack_length as crack_length
from ._diagnostics import critical_bonds as critical_bonds
from ._diagnostics import critical_count as critical_count
from ._diagnostics import damage as damage
from ._diagnostics import lefm_energy as lefm_energy
from ._diagnostics import nucleation as nucleation
from ._diagnostics import unstable_area as unstable_area
from ._diagnostics import unstable_neighborhoods as unstable_neighborhoods
from ._saves import SAVED as SAVED
from ._saves import SAVED_FIELDS as SAVED_FIELDS
from ._saves import SAVED_SERIES as SAVED_SERIES
from ._saves import damage_field as damage_field
from ._steady import energy_partition as energy_partition
from ._steady import energy_per_advance as energy_per_advance
from ._steady import line_bonds as line_bonds
from ._steady import line_tip as line_tip
from ._steady import steady_crack as steady_crack
from ._steady import tip_speed_fit as tip_speed_fit
from ._strip import notched_strip as notched_strip
from ._strip import strip_energy as strip_energy
from ._strip import strip_threshold as strip_threshold


def __getattr__(name: str) -> NoReturn:
    raise _moved.missing(__name__, name)
