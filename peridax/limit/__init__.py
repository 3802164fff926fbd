"""The small-horizon limit: the local wave equation (with traction-free crack faces), exact modes, convergence studies."""

from typing import NoReturn

from .. import _moved
from ._convergence import ConvergenceStudy as ConvergenceStudy
from ._convergence import convergence_study as convergence_study
from ._local import LocalModel as LocalModel
from ._local import ModeFrequencies as ModeFrequencies
from ._local import eigenmode_solution as eigenmode_solution
from ._local import local_reference as local_reference
from ._local import mode_frequencies as mode_frequencies
from ._local import standing_wave as standing_wave
from ._local import verlet_frequency as verlet_frequency
from ._local import wave_vector as wave_vector


def __getattr__(name: str) -> NoReturn:
    raise _moved.missing(__name__, name)
