"""hybridsim: the electrorheological long-stroke damper model of Sims, Peel, Stanway, Johnson and Bullough.

Main entry points: :func:`simulate` and :func:`compare` (both techniques and the
SciPy reference), :func:`load_config` / :func:`nominal_config` (rig configs),
:class:`SineMotion`, :class:`SampledMotion`, :class:`FieldSchedule` (inputs) and
:mod:`hybridsim.model.valve` (the valve functions).
"""

from hybridsim.model.config import RigConfig, load_config, nominal_config
from hybridsim.errors import InputError, NumericalError
from hybridsim.model.inputs import FieldSchedule, SampledMotion, SineMotion
from hybridsim.model.params import NOMINAL_RIG, DamperParameters, RigGeometry
from hybridsim.simulation.methods import Comparison, SimulationResult, compare, simulate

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
