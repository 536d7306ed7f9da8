"""field_lag: the yield stress follows the commanded field through a first-order lag."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="field_lag",
    physics=(
        "The particle chains of an ER fluid (and the magnetic circuit of an MR damper, with its eddy "
        "currents and coil inductance) take time to build and to break: after a step of the command "
        "the yield stress approaches its new value exponentially, tau F_y' = F_y,cmd - F_y, instead of "
        "jumping as the seed assumes."
    ),
    signature="a monotone residual confined to the tens of milliseconds after each field step",
    parameters=(
        Parameter("time_constant_s", "s", 0.0, 0.2, 1e-3, "first-order time constant of the yield stress",
                  scan=(5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2)),
    ),
    route="kernel",
    slots={"slow.field_lag_s": "time_constant_s"},
    generator={"time_constant_s": 4e-3},
)
