"""Sensitivities of the simulated force to each candidate effect's size at zero size, and to base parameters.

``dF/d(size)`` at size 0, by a forward difference of the full simulation with the
size at a small value (the size parameter's ``start``; linear in the size for every
catalogue effect at that scale), the other parameters at their start values.  The
diagnosis ranks candidates by how much of the baseline residual these directions
explain (a score test, :mod:`hybridsim.diagnosis.rank`).  Base-parameter
directions, ``dF/d ln(value)`` (``dF/d(value)`` for the yield exponent), are what
a refit would absorb; the ranking projects them out.
"""

from __future__ import annotations

from dataclasses import dataclass

from hybridsim import effects as registry

@dataclass(frozen=True)
class Sensitivities:
    """One recording's force and its directions, each shape (n_samples,).

    Attributes
    ----------
    base_N : ndarray
        Force of the base model, N.
    effects : dict
        ``{effect name: dF/d(size)}``, N per unit of size.
    parameters : dict
        ``{base parameter: dF/d ln(value)}`` (``dF/d(value)`` for the yield exponent), N.
    """

    base_N: object
    effects: dict
    parameters: dict


#: Relative step of a base-parameter direction (absolute for the yield exponent).
BASE_STEP = 1e-4


def _shifted(damper, name):
    """``damper`` with base parameter ``name`` moved by :data:`BASE_STEP`: relatively, absolutely for the exponent."""
    value = getattr(damper, name)
    return damper.replace(**{name: value + BASE_STEP if name == "yield_exponent" else value * (1 + BASE_STEP)})


def sensitivities(prepared, damper, *, effects=(), parameters=(), active=None, sizes=None, base_force=None,
                  context=None, threads=None):
    """Sensitivities of one recording's force, every model in one batch per channel delay.

    Parameters
    ----------
    prepared : PreparedRecording
    damper : DamperParameters
        The base model (e.g. the recalibrated baseline).
    effects : sequence of str
        Candidate names; each is added to ``active`` with its start values.
    parameters : sequence of str
        Base-parameter names (:class:`DamperParameters` fields).
    active : dict, optional
        Effects already in the base model, ``{name: {parameter: value}}``.
    sizes : dict, optional
        ``{name: size}`` used for an effect's difference (default: its size parameter's start).
    base_force : ndarray, optional
        The base model's force at the samples (simulated when omitted).

    Returns
    -------
    Sensitivities
    """
    active = active or {}
    sizes = sizes or {}
    models = [] if base_force is not None else [(damper, active)]
    steps = []
    for name in parameters:
        models.append((_shifted(damper, name), active))
        steps.append(BASE_STEP)
    for name in effects:
        effect = registry.get(name)
        values = effect.defaults()
        values[effect.size.name] = sizes.get(name, effect.size.start)
        models.append((damper, {**active, name: values}))
        steps.append(values[effect.size.name])
    forces = prepared.simulate_forces(models, threads=threads, context=context)
    base = forces[0] if base_force is None else base_force
    directions = forces[len(models) - len(steps):]
    quotients = [(force - base) / step for force, step in zip(directions, steps)]
    return Sensitivities(base_N=base, parameters=dict(zip(parameters, quotients[:len(parameters)])),
                         effects=dict(zip(effects, quotients[len(parameters):])))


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
    sizes = {name: step} if step is not None else None
    return sensitivities(prepared, damper, effects=[name], sizes=sizes, base_force=base_force, context=context,
                         threads=threads).effects[name]


def all_sensitivities(prepared, damper, *, context=None, base_force=None, threads=None):
    """``{name: sensitivity}`` for every catalogue effect (one batch per channel delay; not the open-vocabulary term)."""
    return sensitivities(prepared, damper, effects=registry.catalogue_names(), base_force=base_force, context=context,
                         threads=threads).effects
