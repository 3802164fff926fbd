"""Experiments built on scenes: the mode-III edge-cracked plate and the nucleation plate (scene data, ready to run), and the measurements made on their runs (crack tip and path, nucleation report)."""

from ._plates import crack_tip as crack_tip
from ._plates import edge_crack_scene as edge_crack_scene
from ._plates import griffith_displacement as griffith_displacement
from ._plates import mode_iii_edge_crack as mode_iii_edge_crack
from ._plates import nucleation_plate as nucleation_plate
from ._plates import nucleation_report as nucleation_report
from ._plates import nucleation_scene as nucleation_scene
from ._plates import path_deviation as path_deviation
from ._plates import track_crack as track_crack
