"""fluid_inertia: the fluid in the valve has mass -- an extra degree of freedom and true stick-slip."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="fluid_inertia",
    physics=(
        "The seed lumps all the fluid's mass at the piston head, so the spring drives the valve "
        "directly and the damper locks the instant its flow stops.  The fluid in and near the valve "
        "has mass of its own (referred to the piston by (A / (b h))^2, kilograms for a slit valve): "
        "between the compressibility spring and the valve it adds a degree of freedom, so the spring "
        "and that mass ring when the valve sticks or slips -- true stick-slip, the seed's own suspect "
        "for the overshoots of its Fig. 20."
    ),
    signature="ringing of the force after field steps and unlocks (a few hundred Hz), at every field",
    parameters=(
        # the lower bound stays positive: as m_f -> 0 the inertial step becomes singular (the seed model is m_f = 0)
        Parameter("fluid_mass_kg", "kg", 1e-3, 20.0, 0.05, "fluid mass between spring and valve, referred to the piston",
                  scan=(0.05, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0)),
    ),
    route="kernel",
    slots={"inertia.fluid_mass_kg": "fluid_mass_kg"},
    generator={"fluid_mass_kg": 2.0},
)
