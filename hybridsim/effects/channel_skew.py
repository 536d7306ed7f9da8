"""channel_skew: a time offset between the force and displacement channels of the recorder."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="channel_skew",
    physics=(
        "Not the damper but the measurement: the force and displacement channels are sampled, filtered "
        "or aligned with different delays, so the recorded force is the damper's force a little earlier "
        "or later than the recorded displacement says (F_recorded(t) = F(t - delay))."
    ),
    signature="a residual proportional to dF/dt: largest where the force changes fastest (unlocks, field steps)",
    parameters=(
        # a force jump (field step) moves by whole samples as the delay crosses each sample interval:
        # the error is piecewise in the delay, so a fit scans it first (0.25 ms steps over +-10 ms)
        Parameter("delay_s", "s", -0.02, 0.02, 1e-4, "delay of the force channel behind the displacement channel",
                  scan=tuple(i * 2.5e-4 for i in range(-40, 41))),
    ),
    route="channel",
    channel_delay="delay_s",
    generator={"delay_s": 1.5e-3},
)
