"""The lock-logic integrator with the candidate physics of the diagnosis switched on (numba).

One compiled structure; every extension's size is a runtime entry of ``ext``
(``EXT_*`` slots).  With every size zero the kernel hands over to the seed
kernel :func:`~hybridsim.kernels.lock.run_lock_logic`, so the seed model is
reproduced to the last bit.  Otherwise the general path below runs:

* ``fluid_inertia`` (``EXT_FLUID_MASS`` m_f > 0): the fluid in the valve is a
  mass between spring and damper, ``m_f v' = kappa(x - x1) - chi(v)``,
  ``x1' = v``: a second state and true stick-slip.  The fluid sticks when its
  velocity reaches zero with ``|kappa| <= F_y`` and slips again when
  ``|kappa| > F_y``.  Both events are located inside the step (the stick by
  root finding on the trapezoidal substep's end velocity).
* ``seal_friction`` (``EXT_SEAL_FORCE``, ``EXT_SEAL_SPEED``): a regularised
  Coulomb force ``F_c v / sqrt(v^2 + v_r^2)`` on the piston velocity, in
  parallel with the damper (an output force: the piston motion is prescribed).
* ``entrained_air`` (``EXT_GAS_FRACTION`` > 0): each column's compliance is the
  liquid's plus a polytropic gas's at the column pressure ``p0 + f / A``:
  ``d_col(f) = f (1 - phi) / k + phi V_c / (n A) ln(1 + f / (A p0))`` (explicit),
  so the spring stiffens with force.  The bilinear structure of eq. 6 stays:
  ``|d| = d_col(|F| / 2)`` while locked, ``|d| = d_col(|F| - F_y / 2)`` beyond.
* ``thermal_drift`` (``EXT_THERMAL_COEFF`` b > 0): a fluid temperature rise
  ``theta`` with ``C theta' = P - G theta`` (P the damper's dissipation) and
  ``c = c0 exp(-b theta)``.
* ``field_lag`` (``EXT_FIELD_LAG`` tau > 0): the yield force follows the
  commanded one through ``tau F_y' = F_y,cmd - F_y`` (exact exponential per step).
* ``flow_yield_loss``: the dynamic-Hedstrom arguments, as in the seed kernel.

Without fluid inertia a flow step solves one scalar equation in the force
magnitude ``G``: the extension ``d(G)`` is explicit, so ``x1`` and the end
velocity follow from the trapezoidal rule and the residual is
``chi(u(G)) - G`` (decreasing in ``G``; bracketed secant-bisection).  Events
in steps where the yield force or the damping changes use the step-end values
(first order in the event time where a lag or heating is active).
"""

from __future__ import annotations

import math

import numpy as np

from hybridsim.kernels.jit import inline_kernel, kernel
from hybridsim.kernels.lock import (
    STOP_SNAP,
    flow_velocity_for_force,
    CAUSE_FIELD_STEP,
    CAUSE_FLOW_REVERSAL,
    CAUSE_UNLOCK,
    CHATTERING,
    EVENT_LOCATION_FAILED,
    LOCKED,
    NONFINITE,
    OUT_A,
    OUT_DISSIPATION,
    OUT_FORCE,
    OUT_MODE,
    OUT_T,
    OUT_V,
    OUT_V1,
    OUT_WORK,
    OUT_X,
    OUT_X1,
    OUT_YIELD_FORCE,
    SOLVE_FAILED,
    STOP_FIELD,
    STOP_SAMPLE,
    STOP_WINDOW_END,
    STOP_WINDOW_START,
    SUCCESS,
    SUM_DISSIPATION_END,
    SUM_DISSIPATION_START,
    SUM_PEAK_FORCE,
    SUM_WORK_END,
    SUM_WORK_START,
    _log_event,
    next_step_end,
    record_sample,
    run_lock_logic,
)
from hybridsim.kernels.motion import motion_state
from hybridsim.kernels.valve import damper_force, damper_force_slope

EXT_FLUID_MASS = 0
EXT_SEAL_FORCE = 1
EXT_SEAL_SPEED = 2
EXT_GAS_FRACTION = 3
EXT_GAS_PRESSURE = 4
EXT_GAS_AREA = 5
EXT_GAS_COLUMN = 6
EXT_GAS_POLYTROPIC = 7
EXT_THERMAL_COEFF = 8
EXT_HEAT_CAPACITY = 9
EXT_COOLING = 10
EXT_FIELD_LAG = 11
N_EXT = 12

SUM_TEMPERATURE_RISE = 4  # summary slot: final fluid temperature rise, K (general path)

MAX_ITER = 200
#: A fluid speed below this (m/s) at a step end counts as stopped (the residual's jump at v = 0).
STOPPED_SPEED = 1e-14


# --- the spring, with or without entrained air -------------------------------------------------


@inline_kernel
def column_extension(f, stiffness, ext):
    """Extension (m) of one fluid column carrying force ``f >= 0``."""
    phi = ext[EXT_GAS_FRACTION]
    if phi <= 0.0:
        return f / stiffness
    area = ext[EXT_GAS_AREA]
    return f * (1.0 - phi) / stiffness + phi * ext[EXT_GAS_COLUMN] / (ext[EXT_GAS_POLYTROPIC] * area) * math.log1p(
        f / (area * ext[EXT_GAS_PRESSURE])
    )


@inline_kernel
def column_compliance(f, stiffness, ext):
    """d(extension)/d(force) of one column, m/N."""
    phi = ext[EXT_GAS_FRACTION]
    if phi <= 0.0:
        return 1.0 / stiffness
    area = ext[EXT_GAS_AREA]
    return (1.0 - phi) / stiffness + phi * ext[EXT_GAS_COLUMN] / (ext[EXT_GAS_POLYTROPIC] * area) / (
        area * ext[EXT_GAS_PRESSURE] + f
    )


@inline_kernel
def spring_extension(magnitude, yield_force, stiffness, ext):
    """|d| at spring force magnitude ``magnitude`` (the bilinear structure of eq. 6)."""
    if magnitude <= yield_force:
        return column_extension(0.5 * magnitude, stiffness, ext)
    return column_extension(magnitude - 0.5 * yield_force, stiffness, ext)


@inline_kernel
def spring_compliance(magnitude, yield_force, stiffness, ext):
    if magnitude <= yield_force:
        return 0.5 * column_compliance(0.5 * magnitude, stiffness, ext)
    return column_compliance(magnitude - 0.5 * yield_force, stiffness, ext)


@kernel
def spring_force_general(extension, yield_force, stiffness, ext):
    """kappa(d) with entrained air: invert :func:`spring_extension` (Newton, bracketed), N."""
    magnitude_d = abs(extension)
    if ext[EXT_GAS_FRACTION] <= 0.0:
        corner = 0.5 * yield_force / stiffness
        if magnitude_d <= corner:
            return 2.0 * stiffness * extension
        return stiffness * extension + math.copysign(0.5 * yield_force, extension)
    if magnitude_d == 0.0:
        return 0.0
    low = 0.0
    high = 2.0 * stiffness * magnitude_d + yield_force  # the gas only softens: the liquid bound is above
    g = min(high, 2.0 * stiffness * magnitude_d / (1.0 + 4.0 * ext[EXT_GAS_FRACTION]))
    for _ in range(MAX_ITER):
        r = spring_extension(g, yield_force, stiffness, ext) - magnitude_d
        if r > 0.0:
            high = g
        else:
            low = g
        step = r / spring_compliance(g, yield_force, stiffness, ext)
        g_next = g - step
        if not (low < g_next < high):
            g_next = 0.5 * (low + high)
        if abs(g_next - g) <= 1e-15 * g_next or high - low <= 1e-15 * high:
            return math.copysign(g_next, extension)
        g = g_next
    return math.copysign(g, extension)


# --- one flow step without fluid inertia ---------------------------------------------------------


@inline_kernel
def _speed_of(g, direction, x_end, x1, v1, h, yield_force, stiffness, ext):
    """Flow-direction speed at the step end if the spring force magnitude there is ``g``."""
    x1_end = x_end - direction * spring_extension(g, yield_force, stiffness, ext)
    return direction * (2.0 * (x1_end - x1) / h - v1)


@kernel
def solve_flow_general(direction, x_end, x1, v1, h, yield_force, damping, stiffness, loss, speed_c, ext):
    """Force magnitude ``G`` and end speed of a trapezoidal flow step (general spring and damper).

    Residual ``chi(u(G)) - G``, decreasing in ``G``; bracket ``[F_y, G_hi]`` where
    ``u(G_hi) = 0``.  Returns (G, u, iterations) or (nan, nan, -1) when the step
    has no flowing solution (``u(F_y) <= 0``: flow reversal inside the step).
    """
    u_low = _speed_of(yield_force, direction, x_end, x1, v1, h, yield_force, stiffness, ext)
    if u_low <= 0.0:
        return math.nan, math.nan, -1
    low = yield_force
    f_low = damper_force(u_low, yield_force, damping, loss, speed_c) - yield_force  # > 0
    # G_hi: where the speed falls to zero (chi(0+) = F_y < G_hi): expand until u < 0
    high = yield_force + max(yield_force, 1.0)
    for _ in range(MAX_ITER):
        if _speed_of(high, direction, x_end, x1, v1, h, yield_force, stiffness, ext) <= 0.0:
            break
        high = yield_force + 2.0 * (high - yield_force)
    f_high = -(high - yield_force)  # chi(u <= 0) treated as F_y: residual <= F_y - high < 0
    g = low
    side = 0
    for it in range(MAX_ITER):
        g = (low * f_high - high * f_low) / (f_high - f_low) if it < 60 else 0.5 * (low + high)
        if not (low < g < high):
            g = 0.5 * (low + high)
        u = _speed_of(g, direction, x_end, x1, v1, h, yield_force, stiffness, ext)
        r = (damper_force(u, yield_force, damping, loss, speed_c) if u > 0.0 else yield_force) - g
        if r > 0.0:
            low, f_low = g, r
            if side == 1:
                f_high *= 0.5
            side = 1
        else:
            high, f_high = g, r
            if side == -1:
                f_low *= 0.5
            side = -1
        if high - low <= 2e-15 * high or r == 0.0:
            u = _speed_of(g, direction, x_end, x1, v1, h, yield_force, stiffness, ext)
            return g, max(u, 0.0), it + 1
    return math.nan, math.nan, -2


# --- one step with fluid inertia -----------------------------------------------------------------


@inline_kernel
def _inertia_residual(v, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext):
    """Trapezoidal residual of ``m_f v' = kappa - chi(v)`` for end velocity ``v``."""
    x1_end = x1 + 0.5 * h * (v1 + v)
    spring_end = spring_force_general(x_end - x1_end, yield_force, stiffness, ext)
    return fluid_mass * (v - v1) - 0.5 * h * (force_a - chi_a + spring_end - damper_force(v, yield_force, damping, loss, speed_c))


@kernel
def solve_inertia_step(v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext):
    """End velocity of a slipping trapezoidal step (increasing residual; bracketed secant-bisection)."""
    scale = abs(v1) + 0.5 * h * (abs(force_a) + abs(chi_a) + yield_force) / fluid_mass + 1e-9
    low = v1 - scale
    high = v1 + scale
    f_low = _inertia_residual(low, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext)
    for _ in range(60):
        if f_low < 0.0:
            break
        low -= 2.0 * scale
        scale *= 2.0
        f_low = _inertia_residual(low, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext)
    f_high = _inertia_residual(high, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext)
    for _ in range(60):
        if f_high > 0.0:
            break
        high += 2.0 * scale
        scale *= 2.0
        f_high = _inertia_residual(high, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext)
    side = 0
    v = 0.5 * (low + high)
    for it in range(2 * MAX_ITER):
        # Illinois secant steps while they make progress, then plain bisection: 340 halvings close any
        # bracket, so the loop ends converged (a non-finite state is caught by the caller)
        if it < 60 and f_high != f_low:
            v = (low * f_high - high * f_low) / (f_high - f_low)
        else:
            v = 0.5 * (low + high)
        if not (low < v < high):
            v = 0.5 * (low + high)
        r = _inertia_residual(v, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, ext)
        if r > 0.0:
            high, f_high = v, r
            if side == -1:
                f_low *= 0.5
            side = -1
        else:
            low, f_low = v, r
            if side == 1:
                f_high *= 0.5
            side = 1
        # the residual jumps at v = 0 (chi changes sign): an absolute floor lets the bracket close there
        if high - low <= 4e-16 * max(abs(high), abs(low)) + STOPPED_SPEED or r == 0.0:
            return v, it + 1
    return 0.5 * (low + high), 2 * MAX_ITER


# --- the integrator ------------------------------------------------------------------------------


@inline_kernel
def _seal(v, ext):
    force = ext[EXT_SEAL_FORCE]
    if force <= 0.0:
        return 0.0
    speed = ext[EXT_SEAL_SPEED]
    return force * v / math.sqrt(v * v + speed * speed)


@kernel
def run_extended(
    t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, yield_force_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    x1_initial, max_switches_per_step, locate_events, ext,
    out, events, summary,
):  # fmt: skip
    """Technique 1 with the extensions in ``ext`` (see the module docstring).

    Arguments and returns as :func:`~hybridsim.kernels.lock.run_lock_logic`, plus
    ``ext`` (float64[N_EXT]).  With every extension at zero it *is* that kernel.
    """
    fluid_mass = ext[EXT_FLUID_MASS]
    thermal = ext[EXT_THERMAL_COEFF]
    lag = ext[EXT_FIELD_LAG]
    general = fluid_mass > 0.0 or ext[EXT_GAS_FRACTION] > 0.0 or thermal > 0.0 or lag > 0.0
    if not general:
        status, n_events, n_steps, t_reached = run_lock_logic(
            t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, stop_yield_force,
            yield_force_initial, damping, stiffness, mass, hedstrom_loss, transition_speed, x1_initial,
            max_switches_per_step, locate_events, out, events, summary,
        )  # fmt: skip
        if ext[EXT_SEAL_FORCE] > 0.0:
            # the seal force is in parallel with the damper on the prescribed piston velocity
            for i in range(out.shape[0]):
                out[i, OUT_FORCE] += _seal(out[i, OUT_V], ext)
            _add_seal_work(t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, ext, out, summary)
        return status, n_events, n_steps, t_reached

    k = stiffness
    fy_command = yield_force_initial
    fy = yield_force_initial
    c0 = damping
    c = damping
    theta = 0.0
    x1 = x1_initial
    t = t_start
    x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
    spring = spring_force_general(x - x1, fy, k, ext)
    v1 = 0.0
    if abs(spring) > fy or (fy <= 0.0 and spring != 0.0):
        mode = 1 if spring > 0.0 else -1
        if fluid_mass <= 0.0:
            # without fluid inertia the velocity is algebraic: it starts consistent with the force
            v1 = mode * flow_velocity_for_force(abs(spring), fy, c, hedstrom_loss, transition_speed)
    else:
        mode = LOCKED
    work = 0.0
    dissipation = 0.0
    n_events = 0
    n_steps = 0
    n_samples = 0
    peak = 0.0
    n_stops = stop_t.shape[0]
    next_stop = 0
    grid_index = 0
    snap = STOP_SNAP * dt
    while True:
        while next_stop < n_stops and stop_t[next_stop] <= t + snap:
            code = stop_code[next_stop]
            if code & STOP_FIELD:
                fy_command = stop_yield_force[next_stop]
                if lag <= 0.0:
                    fy = fy_command
                    x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
                    spring = spring_force_general(x - x1, fy, k, ext)
                    if mode == LOCKED:
                        if abs(spring) > fy:
                            new_mode = 1 if spring > 0.0 else -1
                            n_events = _log_event(n_events, t, x1, mode, new_mode, CAUSE_FIELD_STEP, events)
                            mode = new_mode
                    elif fluid_mass <= 0.0 and mode * spring <= fy:
                        n_events = _log_event(n_events, t, x1, mode, LOCKED, CAUSE_FIELD_STEP, events)
                        mode = LOCKED
                        v1 = 0.0
                    if mode != LOCKED and fluid_mass <= 0.0:
                        # the yield force jumped, so the algebraic velocity jumps with it (as in the seed
                        # kernel); only a fluid mass keeps the velocity continuous through a field step
                        v1 = mode * flow_velocity_for_force(mode * spring, fy, c, hedstrom_loss, transition_speed)
            if code & STOP_WINDOW_START:
                summary[SUM_WORK_START] = work
                summary[SUM_DISSIPATION_START] = dissipation
            if code & STOP_WINDOW_END:
                summary[SUM_WORK_END] = work
                summary[SUM_DISSIPATION_END] = dissipation
            if code & STOP_SAMPLE:
                x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
                spring = spring_force_general(x - x1, fy, k, ext)
                n_samples = record_sample(out, n_samples, t, x, v, a, x1, v1, spring + mass * a + _seal(v, ext), fy, mode, work, dissipation)
            next_stop += 1
        if next_stop >= n_stops:
            break
        t_end, grid_index = next_step_end(t_start, dt, grid_index, stop_t[next_stop], snap)
        n_steps += 1
        h_step = t_end - t
        # slow states at the step end: lagged yield force (exact exponential), damping from temperature
        if lag > 0.0:
            fy = fy_command + (fy - fy_command) * math.exp(-h_step / lag)
        if thermal > 0.0:
            c = c0 * math.exp(-thermal * theta)
        x_a, v_a, a_a = motion_state(t, motion_code, params, tt, xx, vv, aa)
        x_b, v_b, a_b = motion_state(t_end, motion_code, params, tt, xx, vv, aa)
        spring_a = spring_force_general(x_a - x1, fy, k, ext)
        force_a = spring_a + mass * a_a + _seal(v_a, ext)
        if (lag > 0.0 or thermal > 0.0) and mode != LOCKED and fluid_mass <= 0.0:
            # the yield force or the damping moved: the algebraic velocity follows the force under the
            # new values (a stale one is an O(dt) error per step -- a jump as the lag goes to zero)
            v1 = mode * flow_velocity_for_force(mode * spring_a, fy, c, hedstrom_loss, transition_speed)
        dissipation_before = dissipation
        t_piece = t
        switches = 0
        while t_piece < t_end:
            h = t_end - t_piece
            if mode == LOCKED:
                corner = spring_extension(fy, fy, k, ext)
                d_end = x_b - x1
                direction = 0
                t_event = t_end
                if fy <= 0.0:
                    if d_end != 0.0:
                        direction = 1 if d_end > 0.0 else -1
                        t_event = t_piece
                elif abs(d_end) > corner:
                    direction = 1 if d_end > 0.0 else -1
                    x_p, _, _ = motion_state(t_piece, motion_code, params, tt, xx, vv, aa)
                    f_low = direction * (x_p - x1) - corner
                    if f_low >= 0.0 or locate_events == 0:
                        t_event = t_piece if locate_events else t_end
                    else:
                        t_event = _locate_band(t_piece, t_end, f_low, direction * d_end - corner, direction, x1, 0.0,
                                               t_piece, corner, motion_code, params, tt, xx, vv, aa)
                        if not (t_event == t_event):
                            return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                x_e, v_e, a_e = motion_state(t_event, motion_code, params, tt, xx, vv, aa)
                force_e = spring_force_general(x_e - x1, fy, k, ext) + mass * a_e + _seal(v_e, ext)
                work += 0.5 * (force_a * v_a + force_e * v_e) * (t_event - t_piece)
                t_piece = t_event
                x_a, v_a, a_a, force_a = x_e, v_e, a_e, force_e
                if direction != 0:
                    n_events = _log_event(n_events, t_piece, x1, LOCKED, direction, CAUSE_UNLOCK, events)
                    mode = direction
                    v1 = 0.0
                    switches += 1
            elif fluid_mass <= 0.0:
                g, speed, iterations = solve_flow_general(mode, x_b, x1, v1, h, fy, c, k, hedstrom_loss, transition_speed, ext)
                if iterations == -2:
                    return SOLVE_FAILED, n_events, n_steps, t_piece
                if iterations > 0:
                    v1_b = mode * speed
                    x1_b = x1 + 0.5 * h * (v1 + v1_b)
                    spring_b = mode * g
                    force_b = spring_b + mass * a_b + _seal(v_b, ext)
                    work += 0.5 * (force_a * v_a + force_b * v_b) * h
                    dissipation += 0.5 * (spring_a * v1 + spring_b * v1_b) * h
                    x1, v1 = x1_b, v1_b
                    t_piece = t_end
                    force_a, spring_a = force_b, spring_b
                    x_a, v_a, a_a = x_b, v_b, a_b
                else:
                    corner = spring_extension(fy, fy, k, ext)
                    if locate_events == 0:
                        t_event = t_end
                    else:
                        x_p, _, _ = motion_state(t_piece, motion_code, params, tt, xx, vv, aa)
                        f_low = mode * (x_p - x1) - corner
                        f_high = mode * (x_b - x1 - 0.5 * h * v1) - corner
                        if f_low <= 0.0:
                            t_event = t_piece
                        else:
                            t_event = _locate_band(t_piece, t_end, f_low, f_high, mode, x1, v1, t_piece, corner,
                                                   motion_code, params, tt, xx, vv, aa)
                            if not (t_event == t_event):
                                return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                    h = t_event - t_piece
                    x_e, v_e, a_e = motion_state(t_event, motion_code, params, tt, xx, vv, aa)
                    x1 = x1 + 0.5 * h * v1
                    spring_e = spring_force_general(x_e - x1, fy, k, ext)
                    force_e = spring_e + mass * a_e + _seal(v_e, ext)
                    work += 0.5 * (force_a * v_a + force_e * v_e) * h
                    dissipation += 0.5 * spring_a * v1 * h
                    v1 = 0.0
                    t_piece = t_event
                    x_a, v_a, a_a, force_a, spring_a = x_e, v_e, a_e, force_e, spring_e
                    n_events = _log_event(n_events, t_piece, x1, mode, LOCKED, CAUSE_FLOW_REVERSAL, events)
                    mode = LOCKED
                    switches += 1
            else:
                # slipping fluid with inertia.  The trapezoidal residual R(v) increases with v, so the
                # step can end still slipping in direction s exactly when s R(s 0+) < 0; where that
                # quantity crosses zero inside the step the fluid sticks (a simple root, unlike the
                # fluid velocity itself, which touches zero tangentially as it follows chi^-1).
                chi_a = damper_force(v1, fy, c, hedstrom_loss, transition_speed) if v1 != 0.0 else mode * fy
                zero_plus = mode * 1e-300
                q_end = mode * _inertia_residual(zero_plus, v1, spring_a, chi_a, x_b, x1, h, fluid_mass, fy, c, k,
                                                 hedstrom_loss, transition_speed, ext)
                # from rest with the spring still above yield at the piece end, the fluid keeps slipping
                # (a rounding-level q_end >= 0 on a sliver of a step after an unlock is no stop)
                resting_push = v1 == 0.0 and mode * spring_force_general(x_b - x1, fy, k, ext) > fy
                if q_end < 0.0 or resting_push:
                    v_b1, iterations = solve_inertia_step(v1, spring_a, chi_a, x_b, x1, h, fluid_mass, fy, c, k,
                                                          hedstrom_loss, transition_speed, ext)
                    if iterations < 0:
                        return SOLVE_FAILED, n_events, n_steps, t_piece
                    if mode * v_b1 < 0.0:
                        v_b1 = 0.0  # the residual's jump at v = 0: the root sits at the jump itself
                    x1_b = x1 + 0.5 * h * (v1 + v_b1)
                    spring_b = spring_force_general(x_b - x1_b, fy, k, ext)
                    force_b = spring_b + mass * a_b + _seal(v_b, ext)
                    chi_b = damper_force(v_b1, fy, c, hedstrom_loss, transition_speed)
                    work += 0.5 * (force_a * v_a + force_b * v_b) * h
                    dissipation += 0.5 * (chi_a * v1 + chi_b * v_b1) * h
                    x1, v1 = x1_b, v_b1
                    t_piece = t_end
                    force_a, spring_a = force_b, spring_b
                    x_a, v_a, a_a = x_b, v_b, a_b
                else:
                    if locate_events == 0:
                        t_event = t_end
                    else:
                        low = t_piece
                        high = t_end
                        # s R at tau = 0 with end velocity s 0+; from rest it starts at 0- (the spring force
                        # is above yield there, so R is negative just after the piece start)
                        q_low = -fluid_mass * abs(v1) if v1 != 0.0 else -1e-300
                        q_high = q_end
                        side = 0
                        for _ in range(MAX_ITER):
                            tau = (low * q_high - high * q_low) / (q_high - q_low)
                            if not (low < tau < high):
                                tau = 0.5 * (low + high)
                            x_tau, _, _ = motion_state(tau, motion_code, params, tt, xx, vv, aa)
                            q_tau = mode * _inertia_residual(zero_plus, v1, spring_a, chi_a, x_tau, x1, tau - t_piece,
                                                             fluid_mass, fy, c, k, hedstrom_loss, transition_speed, ext)
                            if q_tau < 0.0:
                                low, q_low = tau, q_tau
                                if side == 1:
                                    q_high *= 0.5
                                side = 1
                            else:
                                high, q_high = tau, q_tau
                                if side == -1:
                                    q_low *= 0.5
                                side = -1
                            if high - low <= 4e-16 * max(abs(high), 1e-300) or q_tau == 0.0:
                                break
                        t_event = high
                    h = t_event - t_piece
                    x_e, v_e, a_e = motion_state(t_event, motion_code, params, tt, xx, vv, aa)
                    x1 = x1 + 0.5 * h * v1
                    spring_e = spring_force_general(x_e - x1, fy, k, ext)
                    force_e = spring_e + mass * a_e + _seal(v_e, ext)
                    work += 0.5 * (force_a * v_a + force_e * v_e) * h
                    dissipation += 0.5 * chi_a * v1 * h
                    t_piece = t_event
                    x_a, v_a, a_a, force_a, spring_a = x_e, v_e, a_e, force_e, spring_e
                    v1 = 0.0
                    if abs(spring_e) <= fy:
                        n_events = _log_event(n_events, t_piece, x1, mode, LOCKED, CAUSE_FLOW_REVERSAL, events)
                        mode = LOCKED
                    else:
                        new_mode = 1 if spring_e > 0.0 else -1
                        if new_mode != mode:
                            n_events = _log_event(n_events, t_piece, x1, mode, new_mode, CAUSE_FLOW_REVERSAL, events)
                        mode = new_mode
                    switches += 1
            if switches > max_switches_per_step:
                return CHATTERING, n_events, n_steps, t_piece
        if thermal > 0.0:
            heat = dissipation - dissipation_before
            theta += (heat - ext[EXT_COOLING] * theta * h_step) / ext[EXT_HEAT_CAPACITY]
        t = t_end
        if abs(force_a) > peak:
            peak = abs(force_a)
        if not (x1 == x1 and v1 == v1 and abs(x1) < 1e30 and abs(v1) < 1e30 and force_a == force_a):
            return NONFINITE, n_events, n_steps, t
    summary[SUM_PEAK_FORCE] = peak
    summary[SUM_TEMPERATURE_RISE] = theta
    return SUCCESS, n_events, n_steps, t


@kernel
def _locate_band(a, b, fa, fb, direction, x1, v1, t0, corner, motion_code, params, tt, xx, vv, aa):
    """Root of ``s (x(t) - x1 - (t - t0) v1 / 2) - corner`` in [a, b] (Illinois); the b-side end."""
    side = 0
    for _ in range(MAX_ITER):
        if b - a <= 4e-16 * max(abs(a), abs(b), 1e-300):
            return b
        t = (a * fb - b * fa) / (fb - fa) if fa != fb else 0.5 * (a + b)
        if not (a < t < b):
            t = 0.5 * (a + b)
        x, _, _ = motion_state(t, motion_code, params, tt, xx, vv, aa)
        f = direction * (x - x1 - 0.5 * (t - t0) * v1) - corner
        if f == 0.0:
            return t
        if (f > 0.0) == (fa > 0.0):
            a, fa = t, f
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = t, f
            if side == 1:
                fa *= 0.5
            side = 1
    return math.nan


@kernel
def _add_seal_work(t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, ext, out, summary):
    """Add the seal force's work ``integral F_seal dx`` to the work channel and the window summary.

    The seal force depends on the prescribed motion only, so its work is a
    quadrature of the motion on the same step grid (trapezoidal rule).
    """
    work = 0.0
    t = t_start
    next_stop = 0
    n_stops = stop_t.shape[0]
    n_samples = 0
    grid_index = 0
    snap = STOP_SNAP * dt
    _, v_a, _ = motion_state(t, motion_code, params, tt, xx, vv, aa)
    f_a = _seal(v_a, ext)
    while True:
        while next_stop < n_stops and stop_t[next_stop] <= t + snap:
            code = stop_code[next_stop]
            if code & STOP_WINDOW_START:
                summary[SUM_WORK_START] += work
            if code & STOP_WINDOW_END:
                summary[SUM_WORK_END] += work
            if code & STOP_SAMPLE:
                if n_samples < out.shape[0]:
                    out[n_samples, OUT_WORK] += work
                n_samples += 1
            next_stop += 1
        if next_stop >= n_stops:
            break
        t_end, grid_index = next_step_end(t_start, dt, grid_index, stop_t[next_stop], snap)
        _, v_b, _ = motion_state(t_end, motion_code, params, tt, xx, vv, aa)
        f_b = _seal(v_b, ext)
        work += 0.5 * (f_a * v_a + f_b * v_b) * (t_end - t)
        v_a, f_a = v_b, f_b
        t = t_end
