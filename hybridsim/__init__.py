"""hybridsim: the electrorheological long-stroke damper model of Sims, Peel, Stanway, Johnson and Bullough.

Main entry points: :func:`simulate` and :func:`compare` (both techniques and the
SciPy reference), :func:`load_config` / :func:`nominal_config` (rig configs),
:class:`SineMotion`, :class:`SampledMotion`, :class:`FieldSchedule` (inputs) and
:mod:`hybridsim.physics` (the valve functions).
"""

from .config import RigConfig, load_config, nominal_config
from .errors import InputError, NumericalError
from .inputs import FieldSchedule, SampledMotion, SineMotion
from .params import NOMINAL_RIG, DamperParameters, RigGeometry
from .solvers import Comparison, SimulationResult, compare, simulate

__version__ = "0.1.0"

__all__ = [
    "Comparison",
    "DamperParameters",
    "FieldSchedule",
    "InputError",
    "NOMINAL_RIG",
    "NumericalError",
    "RigConfig",
    "RigGeometry",
    "SampledMotion",
    "SimulationResult",
    "SineMotion",
    "compare",
    "load_config",
    "nominal_config",
    "simulate",
]
