"""thermal_drift: the fluid warms with the dissipated energy and its viscosity falls."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="thermal_drift",
    physics=(
        "All the energy the damper dissipates heats the fluid in and near the valve.  A temperature "
        "rise theta obeys C theta' = P - G theta (heat capacity C, cooling conductance G to the bath), "
        "and the viscosity -- hence the damping c -- falls as exp(-b theta).  Within a test lasting "
        "seconds the rise is nearly linear in the dissipated energy, so the size of the effect is the "
        "temperature coefficient b at the given heat capacity."
    ),
    signature="the post-yield slope (and zero-field force) drifting down from cycle to cycle within a test",
    parameters=(
        Parameter("viscosity_temperature_coeff_per_K", "1/K", 0.0, 2.0, 0.005, "relative fall of viscosity per kelvin",
                  scan=(0.005, 0.02, 0.05, 0.1, 0.2, 0.5)),
        Parameter("heat_capacity_J_per_K", "J/K", 10.0, 1e6, 200.0, "heat capacity of the fluid in and near the valve that warms", fit=False),
        Parameter("cooling_conductance_W_per_K", "W/K", 0.0, 1e4, 2.0, "heat conductance to the cooling bath", fit=False),
    ),
    route="kernel",
    slots={
        "slow.thermal_coeff_per_K": "viscosity_temperature_coeff_per_K",
        "slow.heat_capacity_J_per_K": "heat_capacity_J_per_K",
        "slow.cooling_W_per_K": "cooling_conductance_W_per_K",
    },
    generator={"viscosity_temperature_coeff_per_K": 0.08},
)
