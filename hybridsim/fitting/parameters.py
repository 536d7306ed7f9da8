"""Named fit parameters: value, bounds, vary, transform -- and the optimiser's vector.

Modelled on lmfit's ``Parameters``: a fit is set up as a :class:`Parameters` set
(:func:`model_parameters` builds the calibration's), the optimiser sees only
:meth:`Parameters.vector` and :meth:`Parameters.bounds` of the varying ones in
their transformed units, and every answer goes back through
:meth:`Parameters.with_vector`.  :func:`model_of` turns a set into the model a
simulation runs: a :class:`DamperParameters` and the effects
``{name: {parameter: value}}`` (docs/design.md, fitting).

A base-model parameter other than the yield exponent is fitted in ``log`` units
(positive, with a range of three decades either side of its start); an effect
parameter in its own units within the effect's bounds.  Bounds are held in the
optimiser's units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hybridsim import effects as registry
from hybridsim.errors import InputError

#: The base-model (lumped) parameters a fit can free, and their config keys in a lumped config.
LUMPED_KEYS = {
    "damping_N_s_m": "lumped.damping_N_s_m",
    "yield_force_coeff_N": "lumped.yield_force_coeff_N",
    "yield_exponent": "lumped.yield_exponent",
    "stiffness_N_m": "lumped.stiffness_N_m",
    "mass_kg": "lumped.mass_kg",
}
#: Relative finite-difference step of a base-parameter Jacobian column (in the parameter's fit units).
RELATIVE_FD_STEP = 1e-6
#: Relative step of an effect parameter: the events it moves (sticks, unlocks) shift by tiny amounts
#: whose rounding would dominate a 1e-6 difference.
EFFECT_RELATIVE_FD_STEP = 1e-3
#: A log-scaled base parameter may move this factor either way from its start.
LOG_RANGE_FACTOR = 1e3
#: Bounds of the yield exponent (fitted in its own units).
YIELD_EXPONENT_BOUNDS = (0.1, 4.0)
#: A parameter that selects an effect's form (its value above the switch) is kept above this many times the
#: switch in a fit: a local fit that reached the switch would change form, where nothing is differentiable.
FORM_BOUND_FACTOR = 10.0

TRANSFORMS = ("linear", "log")


@dataclass(frozen=True)
class Parameter:
    """One named parameter of a fit.

    Attributes
    ----------
    name : str
        A :class:`DamperParameters` field, or the effect's parameter name.
    value : float
        Value in the parameter's own (physical) units.
    lower, upper : float
        Bounds in the optimiser's units (the transform's: log units for a ``log`` parameter), so a
        range given as a factor either side of a start is exact: ``ln(start) -/+ ln(factor)``.
    vary : bool
        Whether the optimiser moves it (False: a constant of the model).
    transform : {"linear", "log"}
        The optimiser's units: the value itself, or its natural logarithm.
    effect : str or None
        The effect it belongs to; None for the base model.
    step_floor : float
        The finite-difference step is ``relative_step * max(|x|, step_floor)``, ``x`` in the
        optimiser's units (so a parameter near zero still gets a step of its typical size).
    relative_step : float
    scan : tuple of float
        Start values tried before the fit (optimiser units; see :mod:`hybridsim.fitting.scan`).
    scan_partners : tuple of str
        Names of parameters of the same effect scanned with this one; ``scan`` then holds
        ``(this value, partners' values...)`` tuples.
    """

    name: str
    value: float
    lower: float = -math.inf
    upper: float = math.inf
    vary: bool = True
    transform: str = "linear"
    effect: str | None = None
    step_floor: float = 1.0
    relative_step: float = RELATIVE_FD_STEP
    scan: tuple = ()
    scan_partners: tuple = ()

    def __post_init__(self):
        if self.transform not in TRANSFORMS:
            raise ValueError(f"unknown transform {self.transform!r} (known: {', '.join(TRANSFORMS)})")

    @property
    def key(self):
        """``(effect or None, name)``: unique within a set."""
        return (self.effect, self.name)

    def to_internal(self, value):
        """A physical value in the optimiser's units."""
        return math.log(value) if self.transform == "log" else value

    def to_external(self, internal):
        """An optimiser value in physical units."""
        return math.exp(internal) if self.transform == "log" else float(internal)

    def external_stderr(self, internal_stderr):
        """A standard error in the optimiser's units, propagated to physical units at :attr:`value`."""
        return internal_stderr * self.value if self.transform == "log" else internal_stderr


class Parameters:
    """An ordered set of :class:`Parameter`, keyed by :attr:`Parameter.key`; immutable.

    The optimiser's vector holds the varying parameters, in set order, in their transformed units.
    """

    def __init__(self, parameters):
        self._parameters = tuple(parameters)
        keys = [p.key for p in self._parameters]
        if len(set(keys)) != len(keys):
            raise ValueError("parameter keys repeat")
        self.varying = tuple(p for p in self._parameters if p.vary)

    def __iter__(self):
        return iter(self._parameters)

    def __len__(self):
        return len(self._parameters)

    def __getitem__(self, key):
        for parameter in self._parameters:
            if parameter.key == key:
                return parameter
        raise KeyError(key)

    def vector(self):
        """The varying parameters' values in optimiser units, shape (n_varying,)."""
        return np.array([p.to_internal(p.value) for p in self.varying])

    def bounds(self):
        """``(lower, upper)`` of the varying parameters in optimiser units, each shape (n_varying,)."""
        return np.array([p.lower for p in self.varying]), np.array([p.upper for p in self.varying])

    def steps(self, vector):
        """Finite-difference steps at ``vector`` (optimiser units), shape (n_varying,)."""
        return np.array([p.relative_step * max(abs(x), p.step_floor) for p, x in zip(self.varying, vector)])

    def indices(self, *, base=None, scanned=None):
        """Positions in the vector of the varying parameters that are (not) base-model / (not) scanned."""
        return [j for j, p in enumerate(self.varying)
                if (base is None or (p.effect is None) == base) and (scanned is None or bool(p.scan) == scanned)]

    def with_vector(self, vector):
        """The set with the varying parameters at ``vector`` (optimiser units)."""
        values = iter(vector)
        return Parameters(replace(p, value=p.to_external(next(values))) if p.vary else p for p in self._parameters)

    def stderr(self, internal_stderr):
        """``{key: standard error}`` of the varying parameters in physical units."""
        return {p.key: p.external_stderr(e) for p, e in zip(self.varying, internal_stderr)}


def default_free(fit_set_levels, *, field_on=True):
    """The base parameters a calibration frees by default (names of :data:`LUMPED_KEYS`).

    Damping and stiffness; the yield coefficient when any fit recording has a non-zero control
    (``field_on``: a constant level or a switching one), and the yield exponent when the
    constant-control recordings hold two or more distinct non-zero levels (``fit_set_levels``).
    At zero field the yield force is zero whatever its coefficient, so a set of passive tests
    cannot determine it: the config's value is kept rather than fitted to noise.
    """
    free = ["damping_N_s_m", "stiffness_N_m"]
    if field_on:
        free.insert(1, "yield_force_coeff_N")
    if len(fit_set_levels) >= 2:
        free.append("yield_exponent")
    return free


def check_free(free):
    """``free`` as a list; InputError for a name not in :data:`LUMPED_KEYS`."""
    free = list(free)
    for name in free:
        if name not in LUMPED_KEYS:
            raise InputError(f"unknown free parameter {name!r} (known: {', '.join(LUMPED_KEYS)})", key="free")
    return free


def base_parameter(damper, name):
    """The fit parameter of base-model field ``name`` started at ``damper``'s value."""
    value = getattr(damper, name)
    if name == "yield_exponent":
        return Parameter(name, value, *YIELD_EXPONENT_BOUNDS)
    log_value, log_range = math.log(value), math.log(LOG_RANGE_FACTOR)
    return Parameter(name, value, log_value - log_range, log_value + log_range, transform="log")


def effect_parameters(effect, values, *, forms_open=False):
    """The fit parameters of ``effect`` (an :class:`hybridsim.effects.Effect`) at ``values`` (complete).

    Those :meth:`hybridsim.effects.Effect.free_parameters` names vary: a sparse effect's only where
    non-zero, and not those of a form ``values`` do not select unless ``forms_open`` (a scan's set).
    Unless ``forms_open``, a parameter that selects a form (:attr:`hybridsim.effects.Parameter.form_switch`)
    and is above its switch keeps :data:`FORM_BOUND_FACTOR` times the switch: the fit stays in the form
    its scan chose.
    """
    free = effect.free_parameters(values, forms_open=forms_open)
    return [Parameter(p.name, values[p.name], _form_lower(p, values[p.name], forms_open), p.upper, vary=p.name in free,
                      effect=effect.name,
                      step_floor=abs(p.start) or p.typical_size, relative_step=EFFECT_RELATIVE_FD_STEP, scan=tuple(p.scan),
                      scan_partners=tuple(p.scan_partners))
            for p in effect.parameters]


def model_parameters(damper, free, active, *, forms_open=False):
    """The calibration's parameter set: the free base parameters, then every parameter of each active effect.

    Parameters
    ----------
    damper : DamperParameters
        The start of the base model.
    free : sequence of str
        Base parameters to vary (:data:`LUMPED_KEYS` names).
    active : dict
        ``{effect name: {parameter: value}}``, complete; an effect parameter varies when
        its :attr:`hybridsim.effects.Parameter.fit` says so and the form its values select uses it.
    forms_open : bool
        Vary the parameters of every form too (the scan's set, which chooses the form:
        :func:`held_to_form` then gives the fit's).

    Returns
    -------
    Parameters
    """
    parameters = [base_parameter(damper, name) for name in free]
    for name, values in active.items():
        parameters += effect_parameters(registry.get(name), values, forms_open=forms_open)
    return Parameters(parameters)


def _form_lower(parameter, value, forms_open):
    """The fit's lower bound of effect ``parameter`` at ``value`` (see :func:`effect_parameters`)."""
    if forms_open or parameter.form_switch is None or parameter.selects_other_form(value):
        return parameter.lower
    return max(parameter.lower, FORM_BOUND_FACTOR * parameter.form_switch)


def held_to_form(parameters):
    """A scan's set (forms open) as the local fit's: the forms its values chose, kept to.

    Parameters
    ----------
    parameters : Parameters
        Built with ``forms_open=True`` and moved to the scan's start.

    Returns
    -------
    held : Parameters
        The same parameters at the same values, each effect's as :func:`effect_parameters` gives them
        at those values: what a chosen form does not use held, a form's switch bounded away from it.
    kept : list of int
        Positions in ``parameters``' vector of the parameters still varying in ``held``'s.
    """
    values = {}
    for p in parameters:
        if p.effect is not None:
            values.setdefault(p.effect, {})[p.name] = p.value
    rebuilt = {q.key: q for effect, effect_values in values.items()
               for q in effect_parameters(registry.get(effect), effect_values)}
    held = Parameters(rebuilt[p.key] if p.effect is not None else p for p in parameters)
    varying = {p.key for p in held.varying}
    kept = [j for j, p in enumerate(parameters.varying) if p.key in varying]
    return held, kept


def model_of(parameters, damper):
    """The model a parameter set describes: ``(damper, {effect: {parameter: value}})``.

    ``damper`` gives the base fields the set does not hold.
    """
    changes = {}
    effects = {}
    for p in parameters:
        if p.effect is None:
            changes[p.name] = p.value
        else:
            effects.setdefault(p.effect, {})[p.name] = float(p.value)
    return damper.replace(**changes), effects
