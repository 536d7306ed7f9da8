"""seal_friction: Coulomb friction of seals and bellows in parallel with the damper."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="seal_friction",
    physics=(
        "Seals, bellows and guides rub on the moving piston rod: a dry friction force of nearly "
        "constant size that opposes the piston velocity and does not care about the field.  It acts "
        "in parallel with the fluid path, on the piston itself, and is regularised over a small "
        "velocity so that the force passes smoothly through zero at piston reversal."
    ),
    signature="a force jump at every piston reversal, of the same size at 0 kV/mm as at full field",
    parameters=(
        Parameter("friction_force_N", "N", 0.0, 5000.0, 20.0, "Coulomb friction force",
                  scan=(5.0, 20.0, 50.0, 100.0, 200.0, 500.0)),
        Parameter("regularising_speed_m_s", "m/s", 1e-4, 1e-1, 2e-3, "speed over which the friction force builds up", fit=False),
    ),
    route="kernel",
    slots={"parallel.coulomb_force_N": "friction_force_N", "parallel.coulomb_speed_m_s": "regularising_speed_m_s"},
    generator={"friction_force_N": 60.0},
)
