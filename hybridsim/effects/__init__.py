"""The catalogue of candidate physics the seed model leaves out (``docs/design.md``, effect catalogue).

One module per effect, each defining ``EFFECT`` (parameters, route, kernel slots,
generator defaults, docs); the registration below is the only other place an
effect is named.  Every effect is built into the simulator (the hooks of
:mod:`hybridsim.kernels.hooks`), not regressed on a residual.

>>> from hybridsim import effects
>>> effects.names()
 ['fluid_inertia', 'seal_friction', 'entrained_air', 'thermal_drift', 'field_lag', 'flow_yield_loss', 'channel_skew',
  'field_viscosity', 'yield_saturation', 'recorder_filter', 'gas_spring', 'preyield_flow', 'preyield_hysteresis',
  'discovered']
>>> 'discovered' in effects.catalogue_names()
False
"""

from __future__ import annotations

from hybridsim.effects._base import (
    JOINT_MAX_SUBSTEPS,
    JOINT_STEP_LIMIT,
    JOINT_STEP_RATE,
    REGISTRY,
    Assembly,
    Effect,
    EffectContext,
    Parameter,
    assemble,
    catalogue_names,
    get,
    names,
    register,
)
from hybridsim.effects import channel_skew
from hybridsim.effects import discovered
from hybridsim.effects import entrained_air
from hybridsim.effects import field_lag
from hybridsim.effects import field_viscosity
from hybridsim.effects import flow_yield_loss
from hybridsim.effects import fluid_inertia
from hybridsim.effects import recorder_filter
from hybridsim.effects import gas_spring
from hybridsim.effects import preyield_flow
from hybridsim.effects import preyield_hysteresis
from hybridsim.effects import seal_friction
from hybridsim.effects import thermal_drift
from hybridsim.effects import yield_saturation

for _module in (fluid_inertia, seal_friction, entrained_air, thermal_drift, field_lag, flow_yield_loss, channel_skew,
                field_viscosity, yield_saturation, recorder_filter, gas_spring, preyield_flow, preyield_hysteresis):
    register(_module.EFFECT)
# the open vocabulary's term: registered, but not a catalogue candidate (Effect.catalogue)
register(discovered.EFFECT)

__all__ = ["JOINT_MAX_SUBSTEPS", "JOINT_STEP_LIMIT", "JOINT_STEP_RATE", "Assembly", "assemble", "Effect", "EffectContext", "Parameter", "REGISTRY", "catalogue_names", "get", "names",
           "register"]
