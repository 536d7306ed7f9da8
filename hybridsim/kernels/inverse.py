"""Technique 2: the inverse damper function, ``x1' = chi^-1(kappa(x - x1), E)`` (numba kernel).

An ordinary ODE with a continuous right-hand side and no algebraic loop (seed
eq. 7), integrated by the classical fixed-step Runge-Kutta method (RK4).  The
right-hand side has a kink where ``|kappa| = F_y`` (zero gradient of chi^-1 on
one side, finite on the other), so steps that straddle an event lose one order:
about third order overall.  The mode is read off the solution (locked where
chi^-1 = 0); mode changes are logged at times located on the step's cubic
Hermite interpolant.

Work ``W = integral F dx`` and dissipation ``D = integral kappa x1' dt`` are
integrated as two extra ODE components by the same RK4 stages.

chi^-1 is evaluated one of three ways (``inverse_code``):
INVERSE_EXACT (Buckingham-Reiner), INVERSE_TABLE (the seed's lookup table:
velocities at equally spaced forces for equally spaced fields, bilinear
interpolation, linear extrapolation beyond the last force), INVERSE_NEWTON
(dynamic-Hedstrom law, bracketed Newton on chi).
"""

from __future__ import annotations

import math

import numpy as np

from hybridsim.kernels.jit import called_kernel, inline_kernel, llvm_inline_kernel, kernel

from hybridsim.kernels import layout, roots
from hybridsim.kernels.layout import EVENT_LOCATION_FAILED, NONFINITE, SUCCESS
from hybridsim.kernels.motion import MOTION_SINE, RESYNC_STEPS, motion_state_called, sampled_state, sine_state
from hybridsim.kernels.steps import log_event, next_step_end, record_sample, record_window, stop_cursor
from hybridsim.kernels.valve import damper_velocity_exact, damper_velocity_newton, spring_force

INVERSE_EXACT = 0
INVERSE_TABLE = 1
INVERSE_NEWTON = 2


@inline_kernel
def table_velocity(force, control, control_step, force_step, table):
    """Lookup-table chi^-1: bilinear in (control, |F|), odd in F.

    ``table[j, i]`` is the velocity at control ``j * control_step`` and force
    ``i * force_step``.  Beyond the last force the last interval is extended
    linearly (the seed's extrapolation); beyond the last control the last row
    is used (the Python layer refuses such controls).

    Returns
    -------
    velocity : float
    extrapolated : int
        1 when ``|F|`` lay beyond the table.
    """
    n_control = table.shape[0]
    n_force = table.shape[1]
    magnitude = abs(force)
    position = magnitude / force_step
    i = int(position)
    extrapolated = 0
    if i >= n_force - 1:
        i = n_force - 2
        extrapolated = 1 if position > n_force - 1 else 0
    fraction_f = position - i
    c = abs(control) / control_step
    j = int(c)
    if j >= n_control - 1:
        j = n_control - 2
    fraction_c = c - j
    if fraction_c > 1.0:
        fraction_c = 1.0
    low = table[j, i] + fraction_f * (table[j, i + 1] - table[j, i])
    high = table[j + 1, i] + fraction_f * (table[j + 1, i + 1] - table[j + 1, i])
    return math.copysign(low + fraction_c * (high - low), force), extrapolated


@inline_kernel
def inverse_damper(force, yield_force, control, damping, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table):
    """chi^-1 by the chosen route; returns (velocity, extrapolated flag)."""
    if inverse_code == INVERSE_TABLE:
        return table_velocity(force, control, control_step, force_step, table)
    if inverse_code == INVERSE_NEWTON:
        return damper_velocity_newton(force, yield_force, damping, hedstrom_loss, transition_speed), 0
    return damper_velocity_exact(force, yield_force, damping), 0


@kernel
def inverse_damper_called(force, yield_force, control, damping, hedstrom_loss, transition_speed, inverse_code,
                          control_step, force_step, table):  # fmt: skip
    """:func:`inverse_damper` compiled once and called: for the rare evaluations (samples, mode changes).

    Each inlined copy of it (the table's lookup, the three routes) is compiled again in the step loop.
    """
    return inverse_damper(force, yield_force, control, damping, hedstrom_loss, transition_speed, inverse_code,
                          control_step, force_step, table)


@called_kernel
def _mode_of(spring, yield_force):
    if spring > yield_force:
        return 1
    if spring < -yield_force:
        return -1
    return 0


@kernel
def _locate_band(a, b, t0, h, direction, corner, x1a, x1b, v1a, v1b, slots, motion_code, params, tt, xx, vv, aa):
    """Time in [a, b] where the step's interpolated extension crosses ``direction * corner``."""
    args = roots.pack(direction, t0, h, corner, x1a, x1b, v1a, v1b)
    kind = roots.ROOT_HERMITE_BAND
    # the band's residual called, not roots.residual inlined: that dispatch inlines every kind's
    # residual (the flow force's, the inertia's) at each site, compiled here for one kind
    fa = roots.event_residual(kind, a, args, motion_code, params, tt, xx, vv, aa)
    fb = roots.event_residual(kind, b, args, motion_code, params, tt, xx, vv, aa)
    if fa == 0.0:
        return a
    if fb == 0.0 or (fa > 0.0) == (fb > 0.0):
        # no sign change on the interpolant (the crossing lies within its error): take the end
        return b
    t, iterations = roots.illinois(kind, a, b, fa, fb, args, motion_code, params, tt, xx, vv, aa, slots,
                                   4e-16, 0.0, 200, 200, roots.ANSWER_MIDPOINT)
    return t if iterations >= 0 else math.nan


@llvm_inline_kernel
def _rates(x, v, a, x1, fy, control, damping, stiffness, mass, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table):
    """(x1', W', D', extrapolated) for piston state (x, v, a) and damper displacement x1."""
    spring = spring_force(x - x1, fy, stiffness)
    v1, extrapolated = inverse_damper(spring, fy, control, damping, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
    return v1, (spring + mass * a) * v, spring * v1, extrapolated


@called_kernel
def _half_step_phases(sin_phase, cos_phase, t, t_end, rotate, cos_half, sin_half, params):
    """(sin, cos) of the sinusoid's phase at mid-step and at ``t_end``: by rotation through the half
    step's angle on full steps (``rotate``), else evaluated directly."""
    if rotate:
        sin_mid = sin_phase * cos_half + cos_phase * sin_half
        cos_mid = cos_phase * cos_half - sin_phase * sin_half
        return sin_mid, cos_mid, sin_mid * cos_half + cos_mid * sin_half, cos_mid * cos_half - sin_mid * sin_half
    phase = params[1] * (t + 0.5 * (t_end - t)) + params[2]
    phase_end = params[1] * t_end + params[2]
    return math.sin(phase), math.cos(phase), math.sin(phase_end), math.cos(phase_end)


@kernel
def run_inverse(
    t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, stop_control, yield_force_initial, control_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    inverse_code, control_step, force_step, table, x1_initial,
    out, events, summary,
):  # fmt: skip
    """Integrate ``x1' = chi^-1(kappa(x - x1))`` by RK4 from ``t_start`` to ``stop_t[-1]``.

    Arguments as :func:`hybridsim.kernels.lock.run_lock_logic` (without ``slots``), plus
    ``stop_control``/``control_initial`` (control values, for the table), the
    chi^-1 route ``inverse_code`` and the table (``control_step``,
    ``force_step``, ``table[n_control, n_force]``; a dummy when unused).

    Returns
    -------
    status, n_events, n_steps, time
    """
    k = stiffness
    fy = yield_force_initial
    control = control_initial
    x1 = x1_initial
    t = t_start
    work = dissipation = peak = 0.0  # J, J, N
    n_events = n_steps = n_samples = extrapolations = 0
    n_stops, next_stop, grid_index, snap, regular_tolerance = stop_cursor(stop_t, dt)
    x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
    mode = _mode_of(spring_force(x - x1, fy, k), fy)
    x_s, v_s, a_s = x, v, a  # piston state at the current step start, carried over
    is_sine = motion_code == MOTION_SINE
    cos_half = math.cos(0.5 * params[1] * dt) if is_sine else 1.0
    sin_half = math.sin(0.5 * params[1] * dt) if is_sine else 0.0
    sin_phase = math.sin(params[1] * t + params[2]) if is_sine else 0.0
    cos_phase = math.cos(params[1] * t + params[2]) if is_sine else 1.0
    rotations = 0
    slots = np.zeros(layout.N_SLOTS)  # technique 2 has no hooks; the root finder's signature carries them

    while True:
        while next_stop < n_stops and stop_t[next_stop] <= t + snap:
            code = stop_code[next_stop]
            if code & layout.STOP_FIELD:
                fy = stop_yield_force[next_stop]
                control = stop_control[next_stop]
                x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
                new_mode = _mode_of(spring_force(x - x1, fy, k), fy)
                if new_mode != mode:
                    n_events = log_event(n_events, t, x1, mode, new_mode, layout.CAUSE_FIELD_STEP, events)
                    mode = new_mode
            record_window(code, summary, work, dissipation)
            if code & layout.STOP_SAMPLE:
                x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
                spring = spring_force(x - x1, fy, k)
                v1, _ = inverse_damper_called(spring, fy, control, damping, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
                n_samples = record_sample(out, n_samples, t, x, v, a, x1, v1, spring + mass * a, fy, mode, work, dissipation)
            next_stop += 1
        if next_stop >= n_stops:
            break

        t_end, grid_index = next_step_end(t_start, dt, grid_index, stop_t[next_stop], snap)
        n_steps += 1
        h = t_end - t

        # piston motion at t + h/2 and t + h: by rotation on full steps of a sinusoid
        if is_sine:
            rotate = abs(h - dt) <= regular_tolerance and rotations < RESYNC_STEPS
            sin_mid, cos_mid, sin_end, cos_end = _half_step_phases(sin_phase, cos_phase, t, t_end, rotate, cos_half, sin_half, params)
            rotations = rotations + 1 if rotate else 0
            x_m, v_m, a_m = sine_state(sin_mid, cos_mid, params)
            x_e, v_e, a_e = sine_state(sin_end, cos_end, params)
        else:
            x_m, v_m, a_m = sampled_state(t + 0.5 * h, tt, xx, vv, aa)
            x_e, v_e, a_e = sampled_state(t_end, tt, xx, vv, aa)
        r1, w1, d1, e1 = _rates(x_s, v_s, a_s, x1, fy, control, damping, k, mass, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
        r2, w2, d2, e2 = _rates(x_m, v_m, a_m, x1 + 0.5 * h * r1, fy, control, damping, k, mass, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
        r3, w3, d3, e3 = _rates(x_m, v_m, a_m, x1 + 0.5 * h * r2, fy, control, damping, k, mass, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
        r4, w4, d4, e4 = _rates(x_e, v_e, a_e, x1 + h * r3, fy, control, damping, k, mass, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
        extrapolations += e1 + e2 + e3 + e4
        x1_new = x1 + h * (r1 + 2.0 * r2 + 2.0 * r3 + r4) / 6.0
        work += h * (w1 + 2.0 * w2 + 2.0 * w3 + w4) / 6.0
        dissipation += h * (d1 + 2.0 * d2 + 2.0 * d3 + d4) / 6.0

        spring_end = spring_force(x_e - x1_new, fy, k)
        new_mode = _mode_of(spring_end, fy)
        if abs(spring_end + mass * a_e) > peak:
            peak = abs(spring_end + mass * a_e)
        if new_mode != mode:
            v1_end, _ = inverse_damper_called(spring_end, fy, control, damping, hedstrom_loss, transition_speed, inverse_code, control_step, force_step, table)
            corner = 0.5 * fy / k
            t_from = t
            if mode != 0:
                t_event = _locate_band(t, t_end, t, h, mode, corner, x1, x1_new, r1, v1_end, slots, motion_code, params, tt, xx, vv, aa)
                if not (t_event == t_event):
                    return EVENT_LOCATION_FAILED, n_events, n_steps, t
                n_events = log_event(n_events, t_event, roots.hermite(t_event - t, h, x1, x1_new, r1, v1_end), mode, 0, layout.CAUSE_FLOW_REVERSAL, events)
                t_from = t_event
            if new_mode != 0:
                t_event = _locate_band(t_from, t_end, t, h, new_mode, corner, x1, x1_new, r1, v1_end, slots, motion_code, params, tt, xx, vv, aa)
                if not (t_event == t_event):
                    return EVENT_LOCATION_FAILED, n_events, n_steps, t
                n_events = log_event(n_events, t_event, roots.hermite(t_event - t, h, x1, x1_new, r1, v1_end), 0, new_mode, layout.CAUSE_UNLOCK, events)
            mode = new_mode
        x1 = x1_new
        t = t_end
        x_s, v_s, a_s = x_e, v_e, a_e
        if is_sine:
            sin_phase, cos_phase = sin_end, cos_end
        if not (x1 == x1 and abs(x1) < 1e30 and work == work):
            return NONFINITE, n_events, n_steps, t

    summary[layout.SUM_TABLE_EXTRAPOLATIONS] = extrapolations
    summary[layout.SUM_PEAK_FORCE] = peak
    return SUCCESS, n_events, n_steps, t
