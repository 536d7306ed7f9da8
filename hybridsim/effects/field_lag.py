"""field_lag: the yield stress follows the commanded field through a first-order lag."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="field_lag",
    physics=(
        "The particle chains of an ER fluid (and the magnetic circuit of an MR damper, with its eddy "
        "currents and coil inductance) take time to build and to break: after a step of the command "
        "the yield stress approaches its new value exponentially, tau F_y' = F_y,cmd - F_y, instead of "
        "jumping as the seed assumes.  A driver (a current amplifier against the coil's inductance, a "
        "high-voltage supply against the electrodes' capacitance) can change its output only so fast: "
        "after a large step the lag's rate saturates smoothly at what the driver can slew, "
        "F_y' = g / sqrt(1 + (g T / 1 kN)^2) with g = (F_y,cmd - F_y) / tau and T the time it takes to "
        "slew 1 kN of yield force (T = 0: no limit; with no lag, tau = 0, there is nothing to saturate "
        "and the slew is not applied)."
    ),
    signature="a monotone residual confined to the tens of milliseconds after each field step",
    parameters=(
        Parameter("time_constant_s", "s", 0.0, 0.2, 1e-3, "first-order time constant of the yield stress",
                  scan=(5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2)),
        # zero by default (no limit), so a config that gives the time constant alone keeps its meaning;
        # the force is flat in it near zero (the saturation is quadratic there), hence the scan
        Parameter("slew_time_s_per_kN", "s/kN", 0.0, 0.2, 0.0, "time the driver takes to slew 1 kN of yield force",
                  scan=(0.0, 1e-3, 3e-3, 1e-2), typical_size=3e-3),
    ),
    route="kernel",
    slots={"slow.field_lag_s": "time_constant_s", "slow.field_slew_time_s_per_kN": "slew_time_s_per_kN"},
    generator={"time_constant_s": 4e-3, "slew_time_s_per_kN": 0.0},
)
