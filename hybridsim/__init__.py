"""hybridsim: the electrorheological long-stroke damper model of Sims, Peel, Stanway, Johnson and Bullough."""

from .config import RigConfig, load_config, nominal_config
from .errors import InputError, NumericalError
from .params import NOMINAL_RIG, DamperParameters, RigGeometry

__version__ = "0.1.0"

__all__ = [
    "DamperParameters",
    "InputError",
    "NOMINAL_RIG",
    "NumericalError",
    "RigConfig",
    "RigGeometry",
    "load_config",
    "nominal_config",
]
