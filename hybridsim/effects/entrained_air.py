"""entrained_air: gas in the fluid columns -- a pressure-dependent bulk modulus, a stiffening spring."""

from hybridsim.kernels.extended import EXT_GAS_AREA, EXT_GAS_COLUMN, EXT_GAS_FRACTION, EXT_GAS_POLYTROPIC, EXT_GAS_PRESSURE
from hybridsim.effects._base import Effect, Parameter

POLYTROPIC_INDEX = 1.4  # adiabatic: the compression of a stroke is fast against heat exchange


def _apply(values, ext, damper, context):
    ext[EXT_GAS_FRACTION] = values["gas_fraction"]
    ext[EXT_GAS_PRESSURE] = context.bladder_pressure_Pa
    ext[EXT_GAS_AREA] = context.area_m2
    ext[EXT_GAS_COLUMN] = context.column_m3
    ext[EXT_GAS_POLYTROPIC] = POLYTROPIC_INDEX
    return damper


EFFECT = Effect(
    name="entrained_air",
    physics=(
        "Air entrained in the fluid (the seed: 'there may also be entrapped air in the system') makes "
        "each column's compliance the liquid's plus that of a gas at the column pressure.  The gas "
        "compliance phi V_c / (n p) falls as the pressure p = p0 + F / A rises, so the spring is soft "
        "at low force and stiffens towards the liquid's stiffness at high force (polytropic index "
        "1.4, bladder pressure p0 = 0.7 bar gauge)."
    ),
    signature="curved pre-yield force/displacement branches; apparent stiffness rising with force level (seed Fig. 16)",
    parameters=(
        Parameter("gas_fraction", "1", 0.0, 0.05, 1e-4, "gas volume fraction at the bladder pressure",
                  scan=(2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)),
    ),
    apply=_apply,
)
