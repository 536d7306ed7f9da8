"""entrained_air: gas in the fluid columns -- a pressure-dependent bulk modulus, a stiffening spring."""

from hybridsim.effects._base import Effect, Parameter

POLYTROPIC_INDEX = 1.4  # adiabatic: the compression of a stroke is fast against heat exchange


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
    route="kernel",
    slots={
        "spring.gas_fraction": "gas_fraction",
        "spring.gas_pressure_Pa": "context.bladder_pressure_Pa",
        "spring.area_m2": "context.area_m2",
        "spring.column_m3": "context.column_m3",
        "spring.polytropic_index": POLYTROPIC_INDEX,
    },
    generator={"gas_fraction": 2e-4},
)
