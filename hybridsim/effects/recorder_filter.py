"""recorder_filter: the recorder's moving average on its channels (measurement, not damper)."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="recorder_filter",
    physics=(
        "Not the damper but the measurement: the recorder (or whoever prepared the files) smoothed its "
        "channels with a moving average, so the recorded force is the damper's force averaged over a "
        "window, F_recorded(t) = mean of F over [t - L/2, t + L/2].  The window is a fraction w of the "
        "motion period, L = w T, as the measured UTFSM MR set's header states (w = 1/10).  The recorded "
        "displacement went through the same filter and drives the model as it is; a causal filter's "
        "delay is common to both channels and does not move one against the other."
    ),
    signature="rounded force corners and lowered peaks at unlocks and reversals, growing with the force's curvature",
    parameters=(
        Parameter("window_periods", "1", 0.0, 0.5, 0.02, "moving-average window as a fraction of the motion period",
                  scan=(0.01, 0.02, 0.05, 0.08, 0.1, 0.12, 0.15, 0.2, 0.3)),
    ),
    route="channel",
    channel_filter="window_periods",
    generator={"window_periods": 0.1},
)
