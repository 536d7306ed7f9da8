"""Sensitivities of the simulated force to each candidate effect's size at zero size.

``dF/d(size)`` at size 0, by a forward difference of the full simulation with the
size at a small value (the size parameter's ``start``; linear in the size for every
catalogue effect at that scale), the other parameters at their start values.  The
diagnosis ranks candidates by how much of the baseline residual these directions
explain (a score test).
"""

from __future__ import annotations

import numpy as np

from hybridsim import effects as registry


def effect_sensitivity(prepared, damper, name, *, context=None, base_force=None, step=None, threads=None):
    """Force sensitivity of one recording to effect ``name``'s size, N per unit of size.

    Parameters
    ----------
    prepared : PreparedRecording
    damper : DamperParameters
        The base model (e.g. the recalibrated baseline).
    name : str
        A catalogue name.
    base_force : ndarray, optional
        The base model's force at the samples (computed if omitted).
    step : float, optional
        The size used for the difference (default: the size parameter's start).

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    effect = registry.get(name)
    step = effect.size.start if step is None else step
    values = effect.defaults()
    values[effect.size.name] = step
    models = [(damper, {name: values})]
    if base_force is None:
        models.insert(0, damper)
    forces = prepared.simulate_forces(models, threads=threads, context=context)
    base = base_force if base_force is not None else forces[0]
    return (forces[-1] - base) / step


def all_sensitivities(prepared, damper, *, context=None, base_force=None, threads=None):
    """``{name: sensitivity}`` for every catalogue effect (one batch per channel delay)."""
    names = registry.names()
    models = [damper]
    for name in names:
        effect = registry.get(name)
        values = effect.defaults()
        models.append((damper, {name: values}))
    forces = prepared.simulate_forces(models, threads=threads, context=context)
    base = forces[0] if base_force is None else base_force
    return {name: (forces[i + 1] - base) / registry.get(name).size.start for i, name in enumerate(names)}
