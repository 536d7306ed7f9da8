"""hybridsim: the electrorheological long-stroke damper model of Sims, Peel, Stanway, Johnson and Bullough.

Main entry points: :func:`simulate` and :func:`compare` (both techniques and the
SciPy reference), :func:`load_config` / :func:`nominal_config` (rig configs),
:class:`SineMotion`, :class:`SampledMotion`, :class:`FieldSchedule` (inputs) and
:mod:`hybridsim.model.valve` (the valve functions).
"""

import hashlib as _hashlib
from pathlib import Path as _Path


def _drop_stale_kernel_caches(kernels=None):
    """Delete numba's on-disk kernel caches when any kernel source has changed since they were written.

    numba checks a cached function against its *own* file only, so a kernel that inlines code
    from another file (the batch kernel runs the lock kernel's loop; the loop inlines the hooks)
    would keep running the old code after an edit or an update.  One stamp over every kernel
    source catches that; where the package folder is read-only nothing is done (numba then
    caches elsewhere, per user).  ``kernels``: the kernel folder (default: the package's).
    """
    kernels = _Path(__file__).parent / "kernels" if kernels is None else _Path(kernels)
    cache = kernels / "__pycache__"
    digest = _hashlib.sha256()
    for source in sorted(kernels.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    stamp = cache / "kernel_sources.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            stale.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        pass


_drop_stale_kernel_caches()

from hybridsim.kernel_cache import serialise_cache_saves as _serialise_cache_saves  # noqa: E402

_serialise_cache_saves()

from hybridsim.model.config import RigConfig, load_config, nominal_config  # noqa: E402
from hybridsim.errors import InputError, NumericalError  # noqa: E402
from hybridsim.model.inputs import FieldSchedule, SampledMotion, SineMotion  # noqa: E402
from hybridsim.model.params import NOMINAL_RIG, DamperParameters, RigGeometry  # noqa: E402
from hybridsim.simulation.methods import Comparison, SimulationResult, compare, simulate  # noqa: E402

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
