"""The settings advisor: the cheapest settings of a scene (``m = horizon / h``, quadrature, ``dt / stable_time_step()``, dtype) that meet stated error targets, from the model's own error formulas and short timed pilot runs."""

from ._advise import FRACTIONS as FRACTIONS
from ._advise import RATIOS as RATIOS
from ._advise import TARGETS as TARGETS
from ._advise import Candidate as Candidate
from ._advise import Recommendation as Recommendation
from ._advise import recommend as recommend
from ._pilot import Cost as Cost
