"""Shared pieces of the effect catalogue: parameters, effects, the registry and the assembly.

An effect reaches the model by one *route*: ``"kernel"`` (numbers in the
technique-1 kernel's extension slots, read by one of its hooks -- see
:mod:`hybridsim.kernels.hooks` and ``docs/design.md``, "Kernel hooks"),
``"valve"`` (fields of the damper parameters: the valve modification),
``"channel"`` (a measurement-channel transform the simulation layer applies), or
``"motion"`` (a force in parallel with the fluid path that reads only the prescribed
piston motion and the control, computed by the simulation layer on the sample times:
:mod:`hybridsim.simulation.hysteresis`).
Every effect says *declaratively* what it feeds: :func:`assemble` is the one
function that turns active effects into what a simulation runs, for all routes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hybridsim.kernels import layout
from hybridsim.kernels.hooks import joint_on

#: Radians of a fluid joint's ringing per step that a fit's step keeps to (the trapezoidal rule's
#: error at 0.15: about 0.1 % of the peak force, against an RK4 reference, docs/design.md).
JOINT_STEP_RATE = 0.15
#: Sub-steps a fit cuts its step into at most for a fluid joint's ringing.
JOINT_MAX_SUBSTEPS = 16
#: Radians of a fluid joint's ringing per step beyond which the kernel damps the ringing it cannot follow
#: (the theta method) and a simulation warns.
JOINT_STEP_LIMIT = 1.0


@dataclass(frozen=True)
class Parameter:
    """One parameter of an effect.

    Attributes
    ----------
    name : str
    unit : str
    lower, upper : float
        Bounds for a fit.
    start : float
        Where a fit starts it (a small but visible size for the size parameter).
    description : str
    fit : bool
        Whether a fit frees it (False: a fixed constant of the effect's model).
    scan : tuple of float
        Start values a fit tries first (the best becomes its start): a log-spaced
        sweep of the physically plausible range, so a local method need not find
        its way from ``start`` through an error that is flat (an effect too small
        to see) or piecewise (events moving by whole steps).
    typical_size : float
        A typical non-zero size in the parameter's units, which sets a fit's finite-difference
        step where ``start`` is zero (0: the step scales with ``start``).
    scan_partners : tuple of str
        Other parameters of the same effect scanned together with this one: each scan value is
        then a tuple ``(this value, partners' values...)``, so one scan compares forms that differ
        in several parameters at once (a fluid mass at the valve, or a mass behind a joint, which
        rings only where the joint is compliant: neither parameter shows alone).
    form_switch : float or None
        At or below this value the parameter selects the effect's other form (``fluid_inertia``'s
        share 0: the mass at the valve), in which it and :attr:`form_parameters` act on nothing.
        A fit whose scan chose that form holds them there: a finite difference from it would
        span two forms (no derivative), and parameters that act on nothing are no free
        parameters of an information criterion.  None: the effect has one form.
    form_parameters : tuple of str
        Other parameters of the same effect that act only in the form this one selects above
        :attr:`form_switch`.
    """

    name: str
    unit: str
    lower: float
    upper: float
    start: float
    description: str
    fit: bool = True
    scan: tuple = ()
    typical_size: float = 0.0
    scan_partners: tuple = ()
    form_switch: float | None = None
    form_parameters: tuple = ()

    def selects_other_form(self, value):
        """Whether ``value`` of this parameter selects its effect's other form (:attr:`form_switch`)."""
        return self.form_switch is not None and value <= self.form_switch


@dataclass(frozen=True)
class EffectContext:
    """Rig constants some effects need beyond the lumped model (SI units).

    Defaults are the nominal rig's: piston area, one column's volume, the
    bladder pressure (0.7 bar gauge, seed section 5) as an absolute pressure.
    """

    area_m2: float = 1.5e-3
    column_m3: float = 6.4e-4
    bladder_pressure_Pa: float = 1.713e5

    @classmethod
    def of(cls, config):
        if config is not None and config.form == "full":
            g = config.geometry
            return cls(area_m2=g.area_m2, column_m3=g.column_m3)
        return cls()


#: The source of a slot's value: a parameter name, ``"context.<attribute>"``, ``"damper.<field>"``
#: (of the base model, so the slot follows a refit of it), or a number.
_CONTEXT = "context."
_DAMPER = "damper."


@dataclass(frozen=True)
class Effect:
    """A candidate physical extension of the seed model: its parameters, route, slots, defaults and docs.

    Attributes
    ----------
    name : str
        Fixed vocabulary (``docs/design.md``, effect catalogue).
    physics : str
        One paragraph: what is physically going on.
    signature : str
        Where its residual shows in a recording.
    parameters : tuple of Parameter
        The first is the effect's *size*: zero switches the effect off.
    route : {"kernel", "valve", "channel", "motion"}
        How the effect reaches the model (module docstring).
    slots : dict
        Kernel route: ``{"hook.field": source}`` -- the slots it fills (names from
        :data:`hybridsim.kernels.layout.SLOT`; the registry resolves them to indices).
        A source is a parameter name, ``"context.<attribute>"`` of :class:`EffectContext`,
        or a number (a constant of the effect's model).
    valve : dict
        Valve route: ``{damper field: parameter name}`` replaced on the damper parameters.
    channel_delay : str
        Channel route: the parameter holding the force channel's delay, s.
    channel_filter : str
        Channel route: the parameter holding the recorder's moving-average window, in
        motion periods (:func:`hybridsim.simulation.channels.moving_average`).
    motion_force : dict
        Motion route: ``{"share": ..., "displacement": ..., "unloading": ..., "creep": ...}`` (parameter names),
        the parameters of the pre-yield hysteresis element (:mod:`hybridsim.simulation.hysteresis`).
    generator : dict
        Sizes ``hybridsim synth`` conceals (:mod:`hybridsim.synthetic.generator`).
    catalogue : bool
        A named candidate the diagnosis ranks and tries (False: an effect with no fixed
        form, brought in its own way -- the ``discovered`` term of the open vocabulary).
    sparse : bool
        A fit frees only the parameters given a non-zero value (the others stay zero): the
        discovered term's library, of which a fit frees the selected terms alone.
    ranked_forms : tuple of dict
        Other forms the diagnosis's ranking scores beside the one at the start values, each
        ``{parameter: value}`` at a typical size.  A form whose size-0 limit has no derivative
        (a fluid mass behind a joint: the joint vanishes with the mass, not continuously) is
        scored by the secant from the base model to that point.  The effect ranks by its best form.
    """

    name: str
    physics: str
    signature: str
    parameters: tuple
    route: str
    slots: dict = field(default_factory=dict)
    valve: dict = field(default_factory=dict)
    channel_delay: str = ""
    channel_filter: str = ""
    motion_force: dict = field(default_factory=dict)
    generator: dict = field(default_factory=dict)
    catalogue: bool = True
    sparse: bool = False
    ranked_forms: tuple = ()

    @property
    def size(self):
        """The size parameter (zero: the seed model)."""
        return self.parameters[0]

    @property
    def hooks(self):
        """The kernel hooks it feeds (the part before the dot of its slot names)."""
        return tuple(sorted({slot.split(".")[0] for slot in self.slots}))

    def defaults(self):
        """Start values of all parameters."""
        return {p.name: p.start for p in self.parameters}

    def complete(self, values):
        """``values`` with missing parameters at their start values (unknown names raise KeyError)."""
        known = {p.name for p in self.parameters}
        unknown = set(values) - known
        if unknown:
            raise KeyError(f"{self.name} has no parameter {sorted(unknown)[0]!r} (known: {', '.join(sorted(known))})")
        return {**self.defaults(), **values}

    def held_by_form(self, values):
        """Names of the parameters that act on nothing in the form ``values`` select (:attr:`Parameter.form_switch`)."""
        complete = self.complete(values)
        held = set()
        for parameter in self.parameters:
            if parameter.selects_other_form(complete[parameter.name]):
                held |= {parameter.name, *parameter.form_parameters}
        return tuple(p.name for p in self.parameters if p.name in held)

    def free_parameters(self, values, *, forms_open=False):
        """Names of the parameters a fit frees at ``values``, in the effect's order.

        Those a fit may move (:attr:`Parameter.fit`); of a sparse effect, the non-zero ones; and not
        those :meth:`held_by_form` names, unless ``forms_open`` (a scan, which chooses the form).
        """
        complete = self.complete(values)
        held = () if forms_open else self.held_by_form(complete)
        return tuple(p.name for p in self.parameters
                     if p.fit and not (self.sparse and complete[p.name] == 0.0) and p.name not in held)

    def check_values(self, values):
        """Refuse user-given ``values`` the physics rules out, by key; where user values come in only.

        A value that is not a finite number, or negative where the parameter cannot be (its fit
        bound is 0 or above), or zero where it must be positive (a speed, a length, a heat
        capacity: its fit bound is above 0; the size, the first parameter, may be 0, which
        switches the effect off), raises :class:`hybridsim.errors.InputError` naming
        ``effects.NAME.PARAMETER``: the kernels would otherwise run on it and return NaN or a force
        of 1e5 N with a clean status.  Values beyond the upper fit bound are the user's to choose.
        (Not in :meth:`complete`, which every fit point passes: a NaN the optimiser makes is a
        numerical failure, exit 1, not the user's input.)
        """
        from hybridsim.errors import InputError

        self.complete(values)  # unknown names first
        for parameter in self.parameters:
            if parameter.name not in values:
                continue
            key = f"effects.{self.name}.{parameter.name}"
            try:
                value = float(values[parameter.name])
            except (TypeError, ValueError):
                raise InputError(f"must be a number, got {values[parameter.name]!r}", key=key) from None
            if not np.isfinite(value):
                raise InputError(f"must be finite, got {value}", key=key)
            if parameter.lower > 0.0 and value <= 0.0 and not (value == 0.0 and parameter is self.parameters[0]):
                raise InputError(f"must be positive ({parameter.description}), got {value:g} {parameter.unit}", key=key)
            if parameter.lower >= 0.0 and value < 0.0:
                raise InputError(f"must not be negative ({parameter.description}), got {value:g} {parameter.unit}", key=key)

    def slot_values(self, values, context, damper=None):
        """``{slot index: value}`` for complete parameter ``values`` (``damper``: the base model)."""
        resolved = {}
        for slot, source in self.slots.items():
            if isinstance(source, str) and source.startswith(_CONTEXT):
                value = getattr(context, source[len(_CONTEXT):])
            elif isinstance(source, str) and source.startswith(_DAMPER):
                value = getattr(damper, source[len(_DAMPER):])
            elif isinstance(source, str):
                value = values[source]
            else:
                value = source
            resolved[layout.SLOT[slot]] = float(value)
        return resolved


@dataclass(frozen=True)
class Assembly:
    """A base model with a set of active effects put together: what a simulation runs.

    Attributes
    ----------
    slots : ndarray, shape (layout.N_SLOTS,)
        The technique-1 kernel's extension slots.
    damper : DamperParameters
        The base model with the valve modifications applied.
    channel_delay_s : float
        Delay of the recorded force channel behind the displacement channel, s
        (a measurement transform, applied by the simulation layer; 0 for none).
    channel_filter_periods : float
        Window of the recorder's centred moving average on its channels, in motion
        periods (applied by the simulation layer; 0 for none).
    hysteresis : tuple
        ``(share, yield displacement m, unloading ratio, creep rate 1/s)`` of the motion route's pre-yield
        hysteresis element (added by the simulation layer); empty for none.
    """

    slots: np.ndarray
    damper: object
    channel_delay_s: float = 0.0
    channel_filter_periods: float = 0.0
    hysteresis: tuple = ()

    @property
    def joint_ring_rate_rad_s(self):
        """Angular frequency (rad/s) of a fluid mass behind a compliant joint ringing against the joint and the
        locked columns, ``sqrt((k_j + 2 k_c) / m_f)`` with ``k_j = 2 k / s``, ``k_c = k / (1 - s)``; 0 without
        one (a fluid mass at the valve, or a massless joint, does not ring so)."""
        if not joint_on(self.slots):
            return 0.0
        mass = self.slots[layout.INERTIA_FLUID_MASS]
        share = self.slots[layout.INERTIA_JOINT_SHARE]
        stiffness = self.damper.stiffness_N_m
        return float(np.sqrt(2.0 * stiffness / (share * (1.0 - share) * mass)))

    def fit_step_s(self, dt_s):
        """The step a fit takes for this model where its recording asks for ``dt_s`` (s): ``dt_s`` cut into
        whole sub-steps until a joint's ringing has at most :data:`JOINT_STEP_RATE` rad per step (at most
        :data:`JOINT_MAX_SUBSTEPS` of them: a very light mass rings too fast to follow, and too weakly to matter)."""
        rate = self.joint_ring_rate_rad_s
        if rate * dt_s <= JOINT_STEP_RATE:
            return dt_s
        return dt_s / min(math.ceil(rate * dt_s / JOINT_STEP_RATE - 1e-9), JOINT_MAX_SUBSTEPS)


#: name -> Effect, in catalogue order (filled by :func:`register`).
REGISTRY = {}
_ROUTES = ("kernel", "valve", "channel", "motion")


def register(effect):
    """Add ``effect`` to the registry after checking its route and slot names; returns it.

    Raises
    ------
    ValueError
        For a taken name, an unknown route or slot, or a slot another effect owns
        (only :data:`hybridsim.kernels.layout.ADDITIVE_SLOTS` may be shared); a scan partner
        or form parameter the effect does not have.
    KeyError
        A ranked form naming a parameter the effect does not have.
    """
    if effect.name in REGISTRY:
        raise ValueError(f"an effect called {effect.name!r} is registered already")
    if effect.route not in _ROUTES:
        raise ValueError(f"{effect.name}: unknown route {effect.route!r} (known: {', '.join(_ROUTES)})")
    for slot in effect.slots:
        if slot not in layout.SLOT:
            raise ValueError(f"{effect.name}: no kernel slot {slot!r} (known: {', '.join(layout.SLOT)})")
        owner = next((other.name for other in REGISTRY.values() if slot in other.slots), None)
        if owner is not None and slot not in layout.ADDITIVE_SLOTS:
            raise ValueError(f"{effect.name}: slot {slot!r} belongs to {owner}")
    known = {parameter.name for parameter in effect.parameters}
    for parameter in effect.parameters:
        for partner in (*parameter.scan_partners, *parameter.form_parameters):
            if partner not in known:
                raise ValueError(f"{effect.name}.{parameter.name}: no parameter {partner!r} to scan or hold with it")
    for form in effect.ranked_forms:
        effect.complete(form)  # an unknown name raises here, not mid-diagnosis
    REGISTRY[effect.name] = effect
    return effect


def names():
    """The registered vocabulary, in catalogue order."""
    return list(REGISTRY)


def catalogue_names():
    """The named candidates the diagnosis ranks and tries (the vocabulary less the open-vocabulary term)."""
    return [name for name, effect in REGISTRY.items() if effect.catalogue]


def get(name):
    """The :class:`Effect` called ``name`` (KeyError names the vocabulary)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown effect {name!r} (known: {', '.join(REGISTRY)})") from None


def assemble(active, damper, context=None):
    """Put the effects ``{name: {parameter: value}}`` onto ``damper``: an :class:`Assembly`.

    Missing parameters take their start values.  Kernel-route effects fill their
    slots (additive slots sum), valve-route effects replace damper fields, and
    channel-route delays and filter windows add up; a motion-route effect gives the
    hysteresis element (one at most).
    """
    context = context or EffectContext()
    slots = np.zeros(layout.N_SLOTS)
    changes = {}
    delay = window = 0.0
    hysteresis = ()
    for name, values in (active or {}).items():
        effect = get(name)
        values = effect.complete(values)
        for index, value in effect.slot_values(values, context, damper).items():
            slots[index] += value
        for damper_field, parameter in effect.valve.items():
            changes[damper_field] = values[parameter]
        if effect.channel_delay:
            delay += float(values[effect.channel_delay])
        if effect.channel_filter:
            window += float(values[effect.channel_filter])
        if effect.motion_force:
            if hysteresis:
                raise ValueError(f"{name}: only one motion-route effect can be active")
            roles = effect.motion_force
            hysteresis = tuple(float(values[roles[role]]) for role in ("share", "displacement", "unloading", "creep"))
    if changes:
        damper = damper.replace(**changes)
    if hysteresis and hysteresis[0] == 0.0:
        hysteresis = ()  # a zero share is the model without the element, to the last bit
    return Assembly(slots=slots, damper=damper, channel_delay_s=delay, channel_filter_periods=window,
                    hysteresis=hysteresis)
