"""Simulation jobs: validate the inputs and build the stop list every method runs from.

:func:`prepare` turns a model, a motion and a field schedule into a :class:`Job`
in kernel units: the step, the sample times, the loop-area window and the one
sorted stop list (samples, field switches, window ends, the end) the kernels
land on.  :func:`skewed_times` gives the model times of a delayed force channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridsim.errors import InputError
from hybridsim.kernels import layout
from hybridsim.kernels.motion import merge_stops
from hybridsim.model.config import RigConfig
from hybridsim.model.inputs import FieldSchedule, SampledMotion, SineMotion
from hybridsim.model.params import DamperParameters

#: The methods a job can be prepared for (the runners are :data:`hybridsim.simulation.methods.METHODS`).
METHOD_NAMES = ("lock", "inverse", "reference")
#: RK4's stability boundary on the negative real axis is |h lambda| = 2.785; the
#: fastest rate of technique 2's ODE is k / c (far from yield).  We refuse beyond 2.5.
RK4_STABILITY_LIMIT = 2.5
#: Fewest steps per motion period a fixed-step method may take.
MIN_STEPS_PER_PERIOD = 50
#: Most output samples a run at a sample rate keeps (each a row of ``layout.N_OUT`` floats): a
#: ten-minute test at 30 kHz is 1.8e7; a rate typed in error (1e9 Hz) would fill the memory first.
MAX_OUTPUT_SAMPLES = 50_000_000
#: Times closer than this fraction of the step are one time: the kernels merge such stops, so
#: sample times must be further apart, and model times of a delayed channel are merged first.
SAMPLE_TOLERANCE = 1e-9


def damper_of(model):
    if isinstance(model, RigConfig):
        return model.damper()
    if isinstance(model, DamperParameters):
        return model
    raise TypeError(f"expected a RigConfig or DamperParameters, got {type(model).__name__}")


def schedule_of(field_input):
    if isinstance(field_input, FieldSchedule):
        return field_input
    if isinstance(field_input, (int, float)):
        return FieldSchedule.constant(float(field_input))
    raise TypeError(f"field must be a number or a FieldSchedule, got {type(field_input).__name__}")


@dataclass(slots=True)
class Job:
    """A validated simulation job in kernel units: the inputs every method runs from."""

    damper: DamperParameters
    motion: object
    schedule: FieldSchedule
    t_start: float
    t_end: float
    dt: float
    sample_times: np.ndarray
    window: tuple
    stop_t: np.ndarray
    stop_code: np.ndarray
    stop_yield_force: np.ndarray
    stop_control: np.ndarray
    yield_force_initial: float
    control_initial: float
    stop_damping: np.ndarray
    damping_initial: float
    x1_initial: float
    warnings: tuple


def check_unique_inverse(damper, control_peak):
    """Refuse a dynamic-Hedstrom valve whose force falls with speed somewhere up to ``control_peak``.

    The seed model is massless between the spring and the valve: ``v1 = chi^-1(F)`` needs chi
    strictly increasing.  A falling stretch gives two or three speeds for one force, and a solver
    would pick one by accident of its starting guess.
    """
    from hybridsim.model.valve import damper_function_is_increasing

    if damper.hedstrom_loss > 0.0 and not damper_function_is_increasing(damper, control_peak):
        raise InputError(
            f"the dynamic-Hedstrom loss {damper.hedstrom_loss:g} at transition speed "
            f"{damper.hedstrom_transition_speed_m_s:g} m/s makes the damper force fall with velocity at control "
            f"{control_peak:g} (c = {damper.damping_N_s_m:.4g} N s/m): the inverse damper function is not unique; "
            "lower the loss or raise the transition speed",
            key="hedstrom_loss",
        )


def prepare(model, motion, field_input, *, duration_s=None, t_start_s=0.0, dt_s=1e-5, sample_hz=1000.0,
            sample_times_s=None, loop_window_s=None, x1_initial_m=0.0, method="lock"):
    """Validate the inputs and build the stop list shared by all methods: a :class:`Job`.

    Arguments as :func:`hybridsim.simulation.methods.simulate`.
    """
    damper = damper_of(model)
    schedule = schedule_of(field_input)
    if not isinstance(motion, (SineMotion, SampledMotion)):
        raise TypeError(f"motion must be SineMotion or SampledMotion, got {type(motion).__name__}")
    if method not in METHOD_NAMES:
        raise InputError(f"unknown method {method!r} (known: {', '.join(METHOD_NAMES)})", key="method")
    t_start = float(t_start_s)
    if duration_s is None:
        if isinstance(motion, SampledMotion):
            duration_s = float(motion.t_s[-1] - t_start)
        else:
            raise InputError("duration_s is required for a sinusoidal motion", key="duration_s")
    duration = float(duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration must be > 0, got {duration}", key="duration_s")
    dt = float(dt_s)
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError(f"the step must be > 0, got {dt}", key="dt")
    t_end = t_start + duration
    if dt > duration:
        raise InputError(f"the step {dt} s is longer than the duration {duration} s", key="dt")
    if isinstance(motion, SampledMotion):
        if t_start < motion.t_s[0] - 1e-12 or t_end > motion.t_s[-1] + 1e-9:
            raise InputError(
                f"the recorded motion covers {motion.t_s[0]}..{motion.t_s[-1]} s, not {t_start}..{t_end} s", key="duration_s"
            )
    warnings = []
    period = motion.period_s
    if period is not None and dt > period / MIN_STEPS_PER_PERIOD:
        raise InputError(
            f"step too large: dt = {dt:g} s takes fewer than {MIN_STEPS_PER_PERIOD} steps per motion period "
            f"({period:g} s); use dt <= {period / MIN_STEPS_PER_PERIOD:g} s",
            key="dt",
        )
    stiffness_ratio = damper.stiffness_N_m * dt / damper.damping_N_s_m
    if method == "inverse" and stiffness_ratio > RK4_STABILITY_LIMIT:
        raise InputError(
            f"step too large for stability: technique 2 (explicit RK4) needs k dt / c <= {RK4_STABILITY_LIMIT} "
            f"(here {stiffness_ratio:.3g}); use dt <= {RK4_STABILITY_LIMIT * damper.damping_N_s_m / damper.stiffness_N_m:.3g} s "
            "or the implicit technique 1 (method 'lock')",
            key="dt",
        )
    if method == "lock" and stiffness_ratio > 2.0:
        warnings.append(
            f"k dt / c = {stiffness_ratio:.3g} > 2: the trapezoidal update stays stable but no longer damps the "
            "fluid-column relaxation monotonically; expect numerical ringing after events"
        )
    schedule.check(t_start, key="field")
    values = schedule.values
    if schedule.max_abs_value > damper.control_max:
        bad = values[np.argmax(np.abs(values))]
        unit = damper.control_unit.replace("_per_", "/")
        raise InputError(
            f"control {bad:g} {unit} is beyond the fluid's rated range (|u| <= {damper.control_max:g} {unit}); "
            "the yield law is not valid there" + (" (ER fluids break down electrically near 10 kV/mm)"
                                                  if damper.control_unit == "kV_per_mm" else ""),
            key="field",
        )
    check_unique_inverse(damper, schedule.max_abs_value)
    if method != "lock" and damper.viscosity_field_gain != 0.0:
        raise InputError("a damping that follows the control (field_viscosity) is built into technique 1 only "
                         "(method 'lock')", key="method")
    switch_times, switch_values = _switches_through(schedule, t_start, t_end, SAMPLE_TOLERANCE * dt)
    if switch_times.size and schedule.min_guarded_interval_s < 4.0 * dt:
        # real switches only: a ramp's stairs (guarded False) lie on the recording's sample clock and
        # are a ramp followed, not steps the integrator must resolve one by one
        real_switches = schedule.guarded_switch_times(t_start, t_end + SAMPLE_TOLERANCE * dt)
        gaps = np.diff(np.concatenate([[t_start], real_switches]))
        if gaps.size and gaps.min() < 4.0 * dt and gaps.min() > 0:
            raise InputError(
                f"field switches {gaps.min():g} s apart are shorter than 4 steps of {dt:g} s", key="dt"
            )

    sample_times = _sample_times(sample_times_s, sample_hz, t_start, t_end, duration, dt)
    window = _loop_window(loop_window_s, period, t_start, t_end, duration, warnings)

    # stops: samples, field switches, window ends, end time -- merged where they coincide
    stop_t, stop_code, stop_control, stop_yield_force = merge_stops(
        sample_times, switch_times, switch_values, window[0], window[1], t_end, SAMPLE_TOLERANCE * dt,
        damper.yield_force_coeff_N, damper.yield_exponent,
        layout.STOP_SAMPLE, layout.STOP_FIELD, layout.STOP_WINDOW_START, layout.STOP_WINDOW_END,
    )
    control_initial = float(schedule.value_at(t_start))
    yield_force_initial = damper.yield_force_coeff_N * abs(control_initial) ** damper.yield_exponent
    if damper.yield_saturation_per_unit > 0.0:  # the valve route of yield_saturation: the saturated law
        stop_yield_force = np.ascontiguousarray(damper.yield_force(stop_control), dtype=np.float64)
        yield_force_initial = float(damper.yield_force(control_initial))
    stop_damping, damping_initial = control_damping(damper, stop_control, control_initial)
    return Job(damper, motion, schedule, t_start, t_end, dt, sample_times, window, stop_t, stop_code, stop_yield_force,
               stop_control, yield_force_initial, control_initial, stop_damping, damping_initial,
               float(x1_initial_m), tuple(warnings))


def _sample_times(sample_times_s, sample_hz, t_start, t_end, duration, dt):
    """The output sample times (s): ``sample_times_s`` checked, or ``sample_hz`` from ``t_start``."""
    if sample_times_s is None:
        if not (math.isfinite(sample_hz) and sample_hz > 0):
            raise InputError(f"sample rate must be > 0, got {sample_hz}", key="sample_hz")
        span = duration * sample_hz  # compared as a float: 1e308 Hz is inf here, which math.floor cannot take
        if not span < MAX_OUTPUT_SAMPLES:
            raise InputError(f"{duration:g} s at {sample_hz:g} Hz is {span + 1:.3g} output samples, more than the "
                             f"{MAX_OUTPUT_SAMPLES:.0e} a run keeps in memory", key="sample_hz")
        n = int(math.floor(span + 1e-9)) + 1
        return t_start + np.arange(n, dtype=np.float64) / float(sample_hz)
    sample_times = np.ascontiguousarray(sample_times_s, dtype=np.float64)
    if sample_times.ndim != 1 or sample_times.size == 0 or (sample_times.size > 1 and np.any(np.diff(sample_times) <= SAMPLE_TOLERANCE * dt)):
        raise InputError(f"sample times must be a strictly increasing 1-D array, spaced more than {SAMPLE_TOLERANCE * dt:.3g} s",
                         key="sample_times_s")
    if float(sample_times[0]) < t_start - 1e-12 or float(sample_times[-1]) > t_end + 1e-12:
        raise InputError("sample times must lie within the simulated interval", key="sample_times_s")
    return sample_times


def _loop_window(loop_window_s, period, t_start, t_end, duration, warnings):
    """The loop-area window (s): the last motion period by default, else the whole run (said in ``warnings``)."""
    if loop_window_s is None:
        if period is not None and duration >= period * (1 - 1e-12):
            return (t_end - period, t_end)
        if period is not None:
            # a loop area is a closed cycle's; over less than one it is only the work done so far
            warnings.append(f"the run ({duration:g} s) is shorter than one motion period ({period:g} s): "
                            "the loop area is the work over the whole run, not a closed cycle's")
        return (t_start, t_end)
    window = (float(loop_window_s[0]), float(loop_window_s[1]))
    if not (t_start <= window[0] < window[1] <= t_end + 1e-12):
        raise InputError(f"loop window {window} must lie within {t_start}..{t_end} s", key="loop_window_s")
    return window


def control_damping(damper, stop_control, control_initial):
    """``(stop_damping, damping_initial)``: the damping at each stop's control and at the start, N s/m.

    The damping of the seed model everywhere, unless the post-yield viscosity follows
    the control (``field_viscosity``, :meth:`DamperParameters.damping_at`).
    """
    if damper.viscosity_field_gain == 0.0:
        return np.full(stop_control.shape, damper.damping_N_s_m), damper.damping_N_s_m
    return (np.ascontiguousarray(damper.damping_at(stop_control), dtype=np.float64),
            float(damper.damping_at(control_initial)))


def _switches_through(schedule, t_start, t_end, tolerance):
    """(times, values) of the switches after ``t_start`` up to and including ``t_end`` (s).

    The schedule is right-continuous, so a switch at the end time itself sets the
    value of the last sample.
    """
    times, values = schedule.switches_within(t_start, t_end)
    at_end = (schedule.times_s >= t_end) & (schedule.times_s <= t_end + tolerance)
    if schedule.times_s.size > 1 and np.any(at_end):
        times = np.append(times, t_end)
        values = np.append(values, schedule.values[at_end][-1])
    return times, values


def skewed_times(sample_times, delay, t_start, t_end, tolerance=0.0):
    """Model times ``t - delay`` for a delayed force channel, held inside the simulated interval.

    Times closer than ``tolerance`` (s) become one (the first): a recording's rounded
    time stamps shifted by the delay, and the copies clipped to an end of the
    interval, land within rounding of one another, and the kernels take stops that
    close as one (pass ``SAMPLE_TOLERANCE * dt``).

    Parameters
    ----------
    sample_times : ndarray, shape (n,)
        Sample times, s.
    delay : float
        Delay of the force channel, s.
    t_start, t_end : float
        The simulated interval, s.
    tolerance : float
        Merging distance, s.

    Returns
    -------
    times : ndarray
        Strictly increasing model times, spaced more than ``tolerance``.
    index : ndarray of int, shape (n,)
        Each sample's model time is ``times[index]``.
    """
    shifted = np.clip(np.asarray(sample_times, dtype=float) - delay, t_start, t_end)
    order = np.argsort(shifted, kind="stable")
    ordered = shifted[order]
    starts = np.empty(ordered.size, dtype=bool)
    starts[:1] = True
    starts[1:] = np.diff(ordered) > tolerance
    index = np.empty(ordered.size, dtype=np.int64)
    index[order] = np.cumsum(starts) - 1
    return ordered[starts], index
