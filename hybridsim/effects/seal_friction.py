"""seal_friction: dry friction of seals and bellows in parallel with the damper, with a Stribeck breakaway."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="seal_friction",
    physics=(
        "Seals, bellows and guides rub on the moving piston rod: a dry friction force that opposes "
        "the piston velocity and does not care about the field.  It acts in parallel with the fluid "
        "path, on the piston itself, and is regularised over a small velocity so that the force "
        "passes smoothly through zero at piston reversal.  A real seal breaks away at more than it "
        "slides at (the Stribeck effect): the excess of the breakaway over the sliding (Coulomb) "
        "force fades as exp(-|v| / v_s) with the sliding speed.  With no excess it is the Coulomb "
        "friction of a lubricated seal at speed."
    ),
    signature=("a force jump at every piston reversal, of the same size at 0 kV/mm as at full field; "
               "with a breakaway excess, a peak just after the reversal that fades as the piston speeds up"),
    parameters=(
        Parameter("friction_force_N", "N", 0.0, 5000.0, 20.0, "Coulomb (sliding) friction force",
                  scan=(5.0, 20.0, 50.0, 100.0, 200.0, 500.0)),
        Parameter("regularising_speed_m_s", "m/s", 1e-4, 1e-1, 2e-3, "speed over which the friction force builds up", fit=False),
        # zero by default, so a config that gives the Coulomb force alone keeps its meaning
        Parameter("breakaway_force_N", "N", 0.0, 5000.0, 0.0, "excess of the breakaway (static) friction over the sliding friction",
                  typical_size=10.0),
        Parameter("stribeck_speed_m_s", "m/s", 1e-3, 1e-1, 1e-2, "sliding speed over which the breakaway excess fades (1/e)"),
    ),
    route="kernel",
    slots={"parallel.coulomb_force_N": "friction_force_N", "parallel.coulomb_speed_m_s": "regularising_speed_m_s",
           "parallel.breakaway_force_N": "breakaway_force_N", "parallel.stribeck_speed_m_s": "stribeck_speed_m_s"},
    generator={"friction_force_N": 60.0, "breakaway_force_N": 0.0},
)
