"""The catalogue of candidate physics the seed model leaves out (DESIGN.md section 6).

One module per effect, each defining ``EFFECT``; the registry below is the only
other place an effect is named.  Every effect is built into the simulator
(:mod:`hybridsim.kernels.extended`), not regressed on a residual.

>>> from hybridsim import effects
>>> effects.names()
['fluid_inertia', 'seal_friction', 'entrained_air', 'thermal_drift', 'field_lag', 'flow_yield_loss', 'channel_skew']
"""

from __future__ import annotations

from hybridsim.effects._base import Assembly, Effect, EffectContext, Parameter, assemble, extension_array
from hybridsim.effects import channel_skew
from hybridsim.effects import entrained_air
from hybridsim.effects import field_lag
from hybridsim.effects import flow_yield_loss
from hybridsim.effects import fluid_inertia
from hybridsim.effects import seal_friction
from hybridsim.effects import thermal_drift

REGISTRY = {
    module.EFFECT.name: module.EFFECT
    for module in (fluid_inertia, seal_friction, entrained_air, thermal_drift, field_lag, flow_yield_loss, channel_skew)
}


def names():
    """The fixed vocabulary, in catalogue order."""
    return list(REGISTRY)


def get(name):
    """The :class:`Effect` called ``name`` (KeyError names the vocabulary)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown effect {name!r} (known: {', '.join(REGISTRY)})") from None


__all__ = ["Assembly", "assemble", "Effect", "EffectContext", "Parameter", "REGISTRY", "extension_array", "get", "names"]
