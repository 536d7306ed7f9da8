"""yield_saturation: the magnetic circuit saturates, and the yield force with it."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="yield_saturation",
    physics=(
        "An MR damper's yield stress follows the flux density in its gap, and the flux does not rise with "
        "the coil current for ever: the steel of the magnetic circuit (and then the fluid's particles) "
        "saturates.  The yield law therefore sees an effective control u_eff = |u| / (1 + (r |u|)^s)^(1/s), "
        "r = 1 / u_sat, before its power law: F_y = coeff u_eff^exponent.  Well below u_sat this is the "
        "seed's law (coeff and exponent keep their meaning); well above it the yield force levels off at "
        "coeff u_sat^exponent.  The knee's sharpness s = 2 is fixed (a smooth B-H knee; a handful of "
        "control levels cannot pin it down beside u_sat)."
    ),
    signature="the yield force of the highest control levels below the power law through the lower ones",
    parameters=(
        Parameter("saturation_per_unit", "1/(control unit)", 0.0, 10.0, 0.02,
                  "inverse saturation control r = 1/u_sat (per kV/mm, per A or per V)",
                  scan=(0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)),
        Parameter("sharpness", "1", 1.0, 8.0, 2.0, "sharpness s of the saturation knee", fit=False),
    ),
    route="valve",
    valve={"yield_saturation_per_unit": "saturation_per_unit", "yield_saturation_sharpness": "sharpness"},
    # at 4 kV/mm F_y falls to 0.80 of the power law, at 2 kV/mm to 0.94
    generator={"saturation_per_unit": 0.15},
)
