"""Calibration: forward maps from a material to its constants, targets, identifiability, fits, arrival-time fits."""

from ._calibrate import Calibration as Calibration
from ._calibrate import calibrate as calibrate
from ._forward import Constants as Constants
from ._forward import constants as constants
from ._forward import critical_strain as critical_strain
from ._forward import shear_strength as shear_strength
from ._forward import shear_stress as shear_stress
from ._identify import Identifiability as Identifiability
from ._pulse import arrival_time as arrival_time
from ._pulse import calibrate_by_arrival as calibrate_by_arrival
from ._report import calibration_table as calibration_table
from ._report import fit_to_toml as fit_to_toml
