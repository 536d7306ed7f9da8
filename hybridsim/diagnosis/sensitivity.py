"""Sensitivities of the simulated force to each candidate effect's size at zero size, and to base parameters.

``dF/d(size)`` at size 0, by a forward difference of the full simulation with the
size at a small value (the size parameter's ``start``; linear in the size for every
catalogue effect at that scale), the other parameters at their start values.  The
diagnosis ranks candidates by how much of the baseline residual these directions
explain (a score test, :mod:`hybridsim.diagnosis.rank`).  Base-parameter
directions, ``dF/d ln(value)`` (``dF/d(value)`` for the yield exponent), are what
a refit would absorb; the ranking projects them out.

A difference never simulates a point beyond the wall of a falling valve function
(a dynamic-Hedstrom loss too large for the damping, which the simulator refuses as
outside the model): a base parameter is differenced backward there, and an
effect at a quarter, then a sixteenth of its start size; a direction with no
point inside is zero (no information), as in the fit's Jacobian.

An effect's other forms (:attr:`hybridsim.effects.Effect.ranked_forms`) are asked for
as secants, ``(F(form) - F(base)) / size`` at the form's typical point: a form whose
size-0 limit has no derivative has no direction at 0.  A form beyond the wall has no
smaller point to fall back on (its point is the form), so its secant is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybridsim import effects as registry
from hybridsim.model.valve import damper_function_is_increasing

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
    forms : dict
        ``{effect name: [secant per ranked form]}``: ``(F(form) - F(base)) / size``, N per unit of
        size, for each of the effect's :attr:`hybridsim.effects.Effect.ranked_forms` (when asked for;
        empty otherwise, and for an effect with none).
    """

    base_N: object
    effects: dict
    parameters: dict
    forms: dict = field(default_factory=dict)


#: Relative step of a base-parameter direction (absolute for the yield exponent).
BASE_STEP = 1e-4


#: Fractions of an effect's start size tried, in order, until the model is inside the wall.
EFFECT_STEP_FRACTIONS = (1.0, 0.25, 0.0625)


def _shifted(damper, name, sign=1.0):
    """``damper`` with base parameter ``name`` moved by ``sign`` :data:`BASE_STEP`: relatively, absolutely for the exponent."""
    value = getattr(damper, name)
    step = sign * BASE_STEP
    return damper.replace(**{name: value + step if name == "yield_exponent" else value * (1 + step)})


def _inside(damper, active, control_peak, context):
    """Whether ``(damper, active)`` has a strictly increasing valve function up to ``control_peak`` (simulable)."""
    applied = registry.assemble(active, damper, context).damper if active else damper
    return damper_function_is_increasing(applied, control_peak)


def sensitivities(prepared, damper, *, effects=(), parameters=(), active=None, sizes=None, base_force=None,
                  context=None, threads=None, forms=False):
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
    forms : bool
        Also the secants of the ranked forms of each of ``effects`` (:attr:`Sensitivities.forms`).

    Returns
    -------
    Sensitivities
    """
    active = active or {}
    sizes = sizes or {}
    control_peak = prepared.schedule.max_abs_value
    models = [] if base_force is not None else [(damper, active)]
    steps = []  # per direction: the step of its difference, or None (no point inside the wall)
    for name in parameters:
        step = None
        for sign in (1.0, -1.0):
            shifted = _shifted(damper, name, sign)
            if _inside(shifted, active, control_peak, context):
                models.append((shifted, active))
                step = sign * BASE_STEP
                break
        steps.append(step)
    for name in effects:
        effect = registry.get(name)
        step = None
        for fraction in EFFECT_STEP_FRACTIONS:
            values = effect.defaults()
            values[effect.size.name] = fraction * sizes.get(name, effect.size.start)
            if _inside(damper, {**active, name: values}, control_peak, context):
                models.append((damper, {**active, name: values}))
                step = values[effect.size.name]
                break
        steps.append(step)
    form_owners = []
    for name in effects if forms else ():
        effect = registry.get(name)
        for form in effect.ranked_forms:
            values = effect.complete(form)
            inside = _inside(damper, {**active, name: values}, control_peak, context)
            if inside:
                models.append((damper, {**active, name: values}))
            steps.append(values[effect.size.name] if inside else None)
            form_owners.append(name)
    forces = prepared.simulate_forces(models, threads=threads, context=context) if models else []
    base = forces[0] if base_force is None else base_force
    simulated = iter(forces[1:] if base_force is None else forces)
    quotients = [np.zeros_like(base) if step is None else (next(simulated) - base) / step for step in steps]
    n_named = len(parameters) + len(effects)
    secants = {}
    for name, quotient in zip(form_owners, quotients[n_named:]):
        secants.setdefault(name, []).append(quotient)
    return Sensitivities(base_N=base, parameters=dict(zip(parameters, quotients[:len(parameters)])),
                         effects=dict(zip(effects, quotients[len(parameters):n_named])),
                         forms=secants)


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
