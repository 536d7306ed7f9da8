"""Shared pieces of the effect catalogue: parameters, effects, and the kernel's extension array."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridsim.kernels.extended import N_EXT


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
    """

    name: str
    unit: str
    lower: float
    upper: float
    start: float
    description: str
    fit: bool = True
    scan: tuple = ()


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


@dataclass(frozen=True)
class Effect:
    """A candidate physical extension of the seed model.

    Attributes
    ----------
    name : str
        Fixed vocabulary (DESIGN.md section 6).
    physics : str
        One paragraph: what is physically going on.
    signature : str
        Where its residual shows in a recording.
    parameters : tuple of Parameter
        The first is the effect's *size*: zero switches the effect off.
    """

    name: str
    physics: str
    signature: str
    parameters: tuple
    apply: object  # apply(values: dict, ext: ndarray, damper, context) -> damper

    @property
    def size(self):
        """The size parameter (zero: the seed model)."""
        return self.parameters[0]

    def defaults(self):
        """Start values of all parameters."""
        return {p.name: p.start for p in self.parameters}

    def complete(self, values):
        """``values`` with missing parameters at their start values (unknown names raise)."""
        known = {p.name for p in self.parameters}
        unknown = set(values) - known
        if unknown:
            raise KeyError(f"{self.name} has no parameter {sorted(unknown)[0]!r} (known: {', '.join(sorted(known))})")
        return {**self.defaults(), **values}


@dataclass(frozen=True)
class Assembly:
    """A base model with a set of active effects put together: what a simulation runs.

    Attributes
    ----------
    slots : ndarray, shape (N_EXT,)
        The technique-1 kernel's extension slots.
    damper : DamperParameters
        The base model with the valve modifications applied.
    channel_delay_s : float
        Delay of the recorded force channel behind the displacement channel, s
        (a measurement transform, applied by the simulation layer; 0 for none).
    """

    slots: np.ndarray
    damper: object
    channel_delay_s: float = 0.0


def assemble(active, damper, context=None):
    """Put the effects ``{name: {parameter: value}}`` onto ``damper``: an :class:`Assembly`."""
    slots, applied, delay = extension_array(active or {}, damper, context)
    return Assembly(slots=slots, damper=applied, channel_delay_s=float(delay))


def extension_array(active, damper, context=None):
    """Kernel inputs for a set of active effects.

    Parameters
    ----------
    active : dict
        ``{effect name: {parameter: value}}``.
    damper : DamperParameters
        The base model (``flow_yield_loss`` acts through it).
    context : EffectContext, optional

    Returns
    -------
    ext : ndarray, shape (N_EXT,)
    damper : DamperParameters
        With the dynamic-Hedstrom fields set when ``flow_yield_loss`` is active.
    delay_s : float
        Force-channel delay (``channel_skew``), applied by the Python layer.
    """
    from hybridsim.effects import REGISTRY

    context = context or EffectContext()
    ext = np.zeros(N_EXT)
    delay = 0.0
    for name, values in active.items():
        effect = REGISTRY[name]
        values = effect.complete(values)
        result = effect.apply(values, ext, damper, context)
        if name == "channel_skew":
            delay = result
        else:
            damper = result
    return ext, damper, delay
