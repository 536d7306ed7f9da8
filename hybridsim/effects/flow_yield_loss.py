"""flow_yield_loss: the seed's dynamic Hedstrom number -- yield lost as flow breaks the chains."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="flow_yield_loss",
    physics=(
        "Once the fluid flows, shear breaks the particle chains and the fluid departs from the ideal "
        "Bingham plastic (seed section 4): the dynamic Hedstrom number pi3 (1 - d + d / (1 + pi2 / pi2_c)) "
        "loses the fraction d of the yield as the Reynolds number pi2 passes pi2_c.  In piston terms "
        "the yield force falls from F_y towards (1 - d) F_y as the speed passes u_c."
    ),
    signature="post-yield force below the model at high velocity, more so at high field; nothing at zero field",
    parameters=(
        Parameter("yield_loss_fraction", "1", 0.0, 0.9, 0.02, "fraction d of the yield lost at high Reynolds number",
                  scan=(0.02, 0.05, 0.1, 0.2, 0.3, 0.5)),
        Parameter("transition_speed_m_s", "m/s", 1e-3, 10.0, 0.05, "piston speed u_c at the transition Reynolds number"),
    ),
    route="valve",
    valve={"hedstrom_loss": "yield_loss_fraction", "hedstrom_transition_speed_m_s": "transition_speed_m_s"},
    # u_c high enough that chi stays increasing (a unique inverse) for every drawn base at 4 kV/mm:
    # at 0.05 m/s a loss above ~0.2 makes the force fall with speed, which simulate() refuses
    generator={"yield_loss_fraction": 0.25, "transition_speed_m_s": 0.15},
)
