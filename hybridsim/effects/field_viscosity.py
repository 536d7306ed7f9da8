"""field_viscosity: the post-yield viscosity rises with the control, c(u) = c (1 + a |u|^q).

A valve modification (``DamperParameters.damping_at``): the simulation job holds the damping per
stop beside the yield force per stop, and technique 1 takes both at each field switch.  With
``field_lag`` on as well, the damping steps at the switch while the yield force lags (the lag is
the yield stress's alone).
"""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="field_viscosity",
    physics=(
        "The seed's Bingham plastic has one plastic viscosity at every field.  In a real MR (or ER) fluid "
        "the particle chains that carry the yield stress also thicken the flowing fluid: the post-yield "
        "slope of force against velocity rises with the field, c(u) = c (1 + a |u|^q), with u the control "
        "(coil current, driver voltage or field).  The damping follows the control where the yield force "
        "does: it steps with the command at the field switches of the schedule, so the flow after a switch "
        "is re-solved with the new c and the new F_y together."
    ),
    signature="post-yield force/velocity slope rising with the control; the zero-field loops untouched",
    parameters=(
        Parameter("viscosity_gain", "(control unit)^-q", 0.0, 100.0, 0.02,
                  "relative rise a of the damping per control unit to the power q",
                  scan=(0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)),
        Parameter("viscosity_exponent", "1", 0.5, 3.0, 1.0, "exponent q of the damping's rise with the control"),
    ),
    route="valve",
    valve={"viscosity_field_gain": "viscosity_gain", "viscosity_field_exponent": "viscosity_exponent"},
    # on the generator's 0 / 2 / 4 kV/mm: c rises by 28 % at 2 kV/mm and by 80 % at 4 kV/mm
    generator={"viscosity_gain": 0.1, "viscosity_exponent": 1.5},
)
