"""Technique 1: the lock-logic hybrid integrator (numba kernel).

State: damper displacement ``x1``, damper velocity ``v1`` and the mode
(LOCKED = 0, FLOW_FORWARD = +1, FLOW_BACKWARD = -1).

* LOCKED: ``x1`` is frozen; the spring is in its stiff branch (``2 k``).  The
  damper unlocks when ``|kappa(x - x1)| > F_y``, located inside the step by
  root finding on the prescribed motion.
* FLOW (direction ``s``): the algebraic loop ``chi(v1) = kappa(x - x1)`` with
  the trapezoidal rule ``x1' = v1``.  In flow the spring is on its ``k`` branch,
  so over a step of length ``h`` the spring force is linear in the unknown
  end velocity: ``F = K0 - K1 v``, ``K1 = k h / 2``.  Putting ``v = (K0 - F) / K1``
  into the Bingham cubic (seed eq. 1) leaves one scalar cubic in ``F``, solved
  by safeguarded Newton -- the forward damper function, never its inverse.
  Flow reversal (the step's end velocity reaching zero, i.e. ``s K0 = F_y``) is
  located inside the step on the same trapezoidal substep; the damper locks
  there and the rest of the step is taken locked.
* Field switches are stops: the step is cut to land on them.  The algebraic
  state is re-solved with the new yield force (lock, unlock, or a new flow
  velocity), since ``kappa`` itself depends on ``F_y``.

The trapezoidal rule is A-stable and second order; with event location the
force, loop area and event times converge at second order (tests fit it).

Loop area: ``W = integral F dx`` and the damper's dissipation
``D = integral chi(v1) v1 dt`` are accumulated per substep by the trapezoidal
rule, the same order as the integrator, and stored at the loop-area window.
"""

from __future__ import annotations

import math

from hybridsim.kernels.jit import inline_kernel, kernel

from hybridsim.kernels.motion import MOTION_SINE, motion_state, sine_advance, sine_state
from hybridsim.kernels.valve import damper_force, damper_force_slope, spring_force

# output channels (columns of ``out``)
OUT_T = 0
OUT_X = 1
OUT_V = 2
OUT_A = 3
OUT_X1 = 4
OUT_V1 = 5
OUT_FORCE = 6
OUT_YIELD_FORCE = 7
OUT_MODE = 8
OUT_WORK = 9
OUT_DISSIPATION = 10
N_OUT = 11

# stop codes (bit mask)
STOP_SAMPLE = 1
STOP_FIELD = 2
STOP_WINDOW_START = 4
STOP_WINDOW_END = 8

# summary slots
SUM_WORK_START = 0
SUM_WORK_END = 1
SUM_DISSIPATION_START = 2
SUM_DISSIPATION_END = 3
SUM_NEWTON_ITERATIONS = 4
SUM_FLOW_SOLVES = 5
SUM_PEAK_FORCE = 6
N_SUMMARY = 7

# statuses (see hybridsim.simulation.status)
SUCCESS = 0
CHATTERING = 1
NONFINITE = 2
SOLVE_FAILED = 3
EVENT_LOCATION_FAILED = 4

LOCKED = 0
CAUSE_UNLOCK = 0
CAUSE_FLOW_REVERSAL = 1
CAUSE_FIELD_STEP = 2

EVENT_UNLOCK = 0
EVENT_REVERSAL = 1

# event log columns
EVENT_T = 0
EVENT_X1 = 1
EVENT_FROM = 2
EVENT_TO = 3
EVENT_CAUSE = 4
N_EVENT = 5

MAX_NEWTON = 60
#: A stop within this fraction of a step of a grid point ends that step (which grows or shrinks by
#: as much) instead of leaving a sliver: a recording's clock, its interval estimated from the time
#: column, drifts from the grid by ~1e-12 s over seconds, and a sliver step h << dt makes the flow
#: update v = (driving - G) / K1 with K1 = k h / 2 lose all precision -- jitter of 1e-4 N that
#: swamps finite-difference Jacobians.  Steps stay exact (they end on the stop); nothing is snapped.
STOP_SNAP = 1e-6
#: A step whose length is within this fraction of dt is a regular (full) step.
REGULAR_TOLERANCE = 1e-9
MAX_BISECTIONS = 200


@kernel
def flow_velocity_for_force(magnitude, yield_force, damping, hedstrom_loss, transition_speed):
    """Speed ``v >= 0`` with ``chi(v) = magnitude``, by bracketed Newton on the forward function.

    Used only where the algebraic state restarts (start, field switches).
    """
    if magnitude <= yield_force:
        return 0.0
    if yield_force <= 0.0:
        return magnitude / damping
    low = 0.0
    high = magnitude / damping
    v = 0.5 * high
    for _ in range(MAX_BISECTIONS):
        residual = damper_force(v, yield_force, damping, hedstrom_loss, transition_speed) - magnitude
        if residual > 0.0:
            high = v
        else:
            low = v
        slope = damper_force_slope(v, yield_force, damping, hedstrom_loss, transition_speed)
        v_next = v - residual / slope if slope > 0.0 else 0.5 * (low + high)
        if not (low < v_next < high):
            v_next = 0.5 * (low + high)
        if abs(v_next - v) <= 2e-16 * v_next or high - low <= 2e-16 * high:
            return v_next
        v = v_next
    return v


@kernel
def solve_flow_step(driving, stiffness_half_step, inverse_k1, beta, yield_force, inverse_yield, damping,
                    hedstrom_loss, transition_speed, guess):
    """Solve one trapezoidal flow step: ``G + K1 v = driving`` with ``G = chi(v)``.

    ``driving = s K0 > F_y`` (force units, flow direction ``s`` factored out);
    ``inverse_k1 = 1 / K1``, ``beta = c / K1`` and ``inverse_yield = 1 / F_y``
    are passed in so a full step divides only once (they are loop invariants).

    Returns
    -------
    magnitude : float
        ``G = |F|`` at the step end, N.
    speed : float
        ``|v1|`` at the step end, m/s.
    excess : float
        ``G / F_y - 1`` (the next step's Newton guess).
    iterations : int
        Newton iterations, or -1 if it failed.
    """
    k1 = stiffness_half_step
    if yield_force <= 0.0:
        speed = driving / (damping + k1)
        return driving - k1 * speed, speed, 0.0, 0
    if hedstrom_loss > 0.0:
        # chi(v) + K1 v = driving, chi increasing: bracketed Newton in v
        low = 0.0
        high = driving / k1
        # start from the force the predictor expects (G = F_y (1 + guess), v = (driving - G) / K1):
        # a cold start in mid-bracket took ~10x the iterations, each a nested cubic solve
        v = yield_force * (driving * inverse_yield - 1.0 - guess) * inverse_k1
        if not (low < v < high):
            v = high * 0.5
        for it in range(MAX_BISECTIONS):
            chi = damper_force(v, yield_force, damping, hedstrom_loss, transition_speed)
            residual = chi + k1 * v - driving
            if residual > 0.0:
                high = v
            else:
                low = v
            slope = damper_force_slope(v, yield_force, damping, hedstrom_loss, transition_speed) + k1
            v_next = v - residual / slope
            if not (low < v_next < high):
                v_next = 0.5 * (low + high)
            # converged when the step is below rounding of v or of the residual (~eps * driving / slope):
            # asking for 4e-16 v alone left Newton dithering on rounding noise and bisecting to the end
            if abs(v_next - v) <= 4e-16 * v_next + 4e-16 * driving / slope or high - low <= 4e-16 * high:
                magnitude = damper_force(v_next, yield_force, damping, hedstrom_loss, transition_speed)
                return magnitude, v_next, magnitude / yield_force - 1.0, it + 1
            v = v_next
        return 0.0, 0.0, 0.0, -1
    # Ideal Bingham plastic.  With v = (driving - G) / K1 the cubic
    # G^3 - (c v + 1.5 F_y) G^2 + 0.5 F_y^3 = 0 becomes, in y = G / F_y - 1 and
    # e = driving / F_y - 1, beta = c / K1:
    #   Q(y) = (1 + beta) y (1 + y)^2 - y (1 + y/2) - beta e (1 + y)^2,
    # Q(0) = -beta e < 0 < Q(e) = e^2 (1.5 + e): one root in (0, e).
    e = driving * inverse_yield - 1.0
    low = 0.0
    high = e
    y = guess
    if not (low < y < high):
        y = 0.5 * e
    for it in range(MAX_NEWTON + MAX_BISECTIONS):
        w = 1.0 + y
        g = beta * (1.0 + 3.0 * y - 2.0 * e) + 3.0 * y
        q = ((1.0 + beta) * y - beta * e) * w * w - y * (1.0 + 0.5 * y)
        if q > 0.0:
            high = y
        elif q < 0.0:
            low = y
        else:
            return yield_force * w, yield_force * (e - y) * inverse_k1, y, it
        slope = w * g
        if slope > 0.0 and it < MAX_NEWTON:
            curvature = g + 3.0 * (1.0 + beta) * w  # Q''
            step = q / slope
            if curvature * step * step > 4e-16 * slope * (1.0 + y):
                # Newton alone would need another iteration: take Halley's third-order step instead
                denominator = 1.0 - 0.5 * step * curvature / slope
                if denominator > 0.5:
                    step = step / denominator
                    y_next = y - step
                    ratio = curvature * step / slope
                    converged = ratio * ratio * abs(step) <= 4e-16 * (1.0 + y_next)
                else:
                    y_next = y - step
                    converged = False
            else:
                # Newton's error after this step is about C step^2 with C = Q'' / (2 Q'): below rounding
                y_next = y - step
                converged = True
            if low <= y_next <= high:
                if converged:
                    return yield_force * (1.0 + y_next), yield_force * (e - y_next) * inverse_k1, y_next, it + 1
            else:
                y_next = 0.5 * (low + high)
        else:
            y_next = 0.5 * (low + high)
        if high - low <= 2e-16 * (1.0 + high):
            return yield_force * (1.0 + y_next), yield_force * (e - y_next) * inverse_k1, y_next, it + 1
        y = y_next
    return 0.0, 0.0, 0.0, -1


@inline_kernel
def _event_residual(kind, t, t0, direction, x1, v1, stiffness, yield_force, motion_code, params, tt, xx, vv, aa):
    """Signed distance to an event, N: zero where ``|kappa| = F_y`` on the substep.

    EVENT_UNLOCK: ``s 2k (x - x1) - F_y`` (negative while locked).
    EVENT_REVERSAL: ``s K0(t) - F_y`` for a trapezoidal substep from ``t0``
    ending at zero velocity (positive while flowing).
    """
    x, _, _ = motion_state(t, motion_code, params, tt, xx, vv, aa)
    if kind == EVENT_UNLOCK:
        return direction * 2.0 * stiffness * (x - x1) - yield_force
    return direction * stiffness * (x - x1 - 0.5 * (t - t0) * v1) - 0.5 * yield_force


@kernel
def locate_event(kind, a, b, fa, fb, t0, direction, x1, v1, stiffness, yield_force, motion_code, params, tt, xx, vv, aa):
    """Root of :func:`_event_residual` in ``[a, b]`` with ``fa``, ``fb`` of opposite signs.

    Illinois (modified regula falsi), falling back to bisection.  Returns the
    bracket end on the far side of the event (``b``-side sign), so the new
    mode starts consistently, or NaN when it fails.
    """
    side = 0
    for _ in range(MAX_BISECTIONS):
        if b - a <= 4e-16 * max(abs(a), abs(b), 1e-300):
            return b
        if fa != fb:
            t = (a * fb - b * fa) / (fb - fa)
        else:
            t = 0.5 * (a + b)
        if not (a < t < b):
            t = 0.5 * (a + b)
        f = _event_residual(kind, t, t0, direction, x1, v1, stiffness, yield_force, motion_code, params, tt, xx, vv, aa)
        if f == 0.0:
            return t
        if (f > 0.0) == (fa > 0.0):
            a = t
            fa = f
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b = t
            fb = f
            if side == 1:
                fa *= 0.5
            side = 1
    return math.nan


@inline_kernel
def _log_event(n_events, t, x1, mode_from, mode_to, cause, events):
    """Append (t, x1, from, to, cause) as a row of ``events``; rows past its length are counted only."""
    if n_events < events.shape[0]:
        events[n_events, EVENT_T] = t
        events[n_events, EVENT_X1] = x1
        events[n_events, EVENT_FROM] = mode_from
        events[n_events, EVENT_TO] = mode_to
        events[n_events, EVENT_CAUSE] = cause
    return n_events + 1


@inline_kernel
def next_step_end(t_start, dt, grid_index, target, snap):
    """End of the next step -- the next grid point, or the next stop if it comes first -- and the grid index.

    Grid points are ``t_start + i dt`` (multiplied, not accumulated, so they do not drift); a
    stop within ``snap`` of a grid point is that grid point.
    """
    grid_next = t_start + (grid_index + 1) * dt
    if target <= grid_next + snap:
        if target >= grid_next - snap:
            return target, grid_index + 1
        return target, grid_index
    return grid_next, grid_index + 1


@inline_kernel
def record_sample(out, n_samples, t, x, v, a, x1, v1, force, yield_force, mode, work, dissipation):
    """Write one output row (the OUT_* channels) if ``out`` has room; return the new sample count."""
    if n_samples < out.shape[0]:
        out[n_samples, OUT_T] = t
        out[n_samples, OUT_X] = x
        out[n_samples, OUT_V] = v
        out[n_samples, OUT_A] = a
        out[n_samples, OUT_X1] = x1
        out[n_samples, OUT_V1] = v1
        out[n_samples, OUT_FORCE] = force
        out[n_samples, OUT_YIELD_FORCE] = yield_force
        out[n_samples, OUT_MODE] = mode
        out[n_samples, OUT_WORK] = work
        out[n_samples, OUT_DISSIPATION] = dissipation
    return n_samples + 1


@kernel
def run_lock_logic(
    t_start,
    dt,
    motion_code,
    params,
    tt,
    xx,
    vv,
    aa,
    stop_t,
    stop_code,
    stop_yield_force,
    yield_force_initial,
    damping,
    stiffness,
    mass,
    hedstrom_loss,
    transition_speed,
    x1_initial,
    max_switches_per_step,
    locate_events,
    out,
    events,
    summary,
):
    """Integrate the seed model with lock logic from ``t_start`` to ``stop_t[-1]``.

    Parameters
    ----------
    t_start, dt : float
        Start time and fixed step, s.
    motion_code, params, tt, xx, vv, aa
        The prescribed motion (see :func:`motion_state`).
    stop_t : float64[n_stops]
        Sorted times the integrator lands on exactly (samples, field switches,
        loop-area window, end), s; the last is the end time.
    stop_code : int64[n_stops]
        Bit mask of STOP_* per stop.
    stop_yield_force : float64[n_stops]
        Yield force from a STOP_FIELD stop on, N.
    yield_force_initial, damping, stiffness, mass : float
        ``F_y`` at the start (N), ``c`` (N s/m), ``k`` (N/m), ``m`` (kg).
    hedstrom_loss, transition_speed : float
        Dynamic-Hedstrom ``d`` and ``u_c`` (m/s); ``d = 0`` ideal.
    x1_initial : float
        Damper displacement at the start, m.
    max_switches_per_step : int
        Mode changes allowed inside one step before CHATTERING is reported.
    locate_events : int
        1 to locate unlock and flow reversal inside the step (the product);
        0 to switch only at step ends (for convergence studies only).
    out : float64[n_samples, N_OUT]
        Filled at the STOP_SAMPLE stops, in order.
    events : float64[capacity, N_EVENT]
        Event log, one row per mode change (columns EVENT_*); rows past the
        capacity are counted, not written.
    summary : float64[N_SUMMARY]
        Work/dissipation at the window ends, Newton statistics, peak force.

    Returns
    -------
    status : int
    n_events : int
    n_steps : int
        Substeps taken (fixed steps, plus the extra pieces cut by stops).
    time : float
        Time reached (the end, or where the status arose), s.
    """
    k = stiffness
    fy = yield_force_initial
    x1 = x1_initial
    t = t_start
    x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
    force_spring = spring_force(x - x1, fy, k)
    if abs(force_spring) > fy or (fy <= 0.0 and force_spring != 0.0):
        mode = 1 if force_spring > 0.0 else -1
        v1 = mode * flow_velocity_for_force(abs(force_spring), fy, damping, hedstrom_loss, transition_speed)
    else:
        mode = LOCKED
        v1 = 0.0
    excess_guess = 0.0
    # the last three flow solutions (y = |F| / F_y - 1) of full steps: a quadratic predictor
    history = 0
    y_1 = 0.0
    y_2 = 0.0
    y_3 = 0.0
    is_sine = motion_code == MOTION_SINE
    cos_step = math.cos(params[1] * dt) if is_sine else 1.0
    sin_step = math.sin(params[1] * dt) if is_sine else 0.0
    sin_phase = math.sin(params[1] * t + params[2]) if is_sine else 0.0
    cos_phase = math.cos(params[1] * t + params[2]) if is_sine else 1.0
    rotations = 0
    x_a, v_a, a_a = x, v, a
    force_a = spring_force(x_a - x1, fy, k) + mass * a_a
    k1_full = 0.5 * k * dt
    inverse_k1_full = 1.0 / k1_full
    beta_full = damping * inverse_k1_full
    inverse_fy = 1.0 / fy if fy > 0.0 else 0.0
    work = 0.0
    dissipation = 0.0
    n_events = 0
    n_steps = 0
    n_samples = 0
    newton_total = 0
    flow_solves = 0
    peak = 0.0
    n_stops = stop_t.shape[0]
    next_stop = 0
    grid_index = 0
    snap = STOP_SNAP * dt
    regular_tolerance = REGULAR_TOLERANCE * dt

    while True:
        # ---- everything that happens at this instant: field switch first (right-continuous), then records
        while next_stop < n_stops and stop_t[next_stop] <= t + snap:
            code = stop_code[next_stop]
            if code & STOP_FIELD:
                fy_new = stop_yield_force[next_stop]
                x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
                force_spring = spring_force(x - x1, fy_new, k)
                if mode == LOCKED:
                    if abs(force_spring) > fy_new:
                        new_mode = 1 if force_spring > 0.0 else -1
                        v1 = new_mode * flow_velocity_for_force(
                            abs(force_spring), fy_new, damping, hedstrom_loss, transition_speed
                        )
                        n_events = _log_event(n_events, t, x1, mode, new_mode, CAUSE_FIELD_STEP, events)
                        mode = new_mode
                        excess_guess = 0.0
                        history = 0
                else:
                    if mode * force_spring > fy_new:
                        v1 = mode * flow_velocity_for_force(
                            mode * force_spring, fy_new, damping, hedstrom_loss, transition_speed
                        )
                        excess_guess = 0.0
                        history = 0
                    else:
                        n_events = _log_event(n_events, t, x1, mode, LOCKED, CAUSE_FIELD_STEP, events)
                        mode = LOCKED
                        v1 = 0.0
                fy = fy_new
                inverse_fy = 1.0 / fy if fy > 0.0 else 0.0
                force_a = spring_force(x - x1, fy, k) + mass * a
            if code & STOP_WINDOW_START:
                summary[SUM_WORK_START] = work
                summary[SUM_DISSIPATION_START] = dissipation
            if code & STOP_WINDOW_END:
                summary[SUM_WORK_END] = work
                summary[SUM_DISSIPATION_END] = dissipation
            if code & STOP_SAMPLE:
                x, v, a = motion_state(t, motion_code, params, tt, xx, vv, aa)
                force_spring = spring_force(x - x1, fy, k)
                n_samples = record_sample(out, n_samples, t, x, v, a, x1, v1, force_spring + mass * a, fy, mode, work, dissipation)
            next_stop += 1
        if next_stop >= n_stops:
            break

        # ---- the next step: to the next grid point, or to the next stop if that comes first
        t_end, grid_index = next_step_end(t_start, dt, grid_index, stop_t[next_stop], snap)
        n_steps += 1
        full_step = abs(t_end - t - dt) <= regular_tolerance

        # ---- one step, possibly cut into pieces by events
        switches = 0
        t_piece = t
        if is_sine:
            sin_phase, cos_phase, rotations = sine_advance(
                sin_phase, cos_phase, t_end, rotations, full_step, cos_step, sin_step, params
            )
            x_b, v_b, a_b = sine_state(sin_phase, cos_phase, params)
        else:
            x_b, v_b, a_b = motion_state(t_end, motion_code, params, tt, xx, vv, aa)
        while t_piece < t_end:
            if mode == LOCKED:
                corner = 0.5 * fy / k
                d_end = x_b - x1
                t_event = t_end
                direction = 0
                if fy <= 0.0:
                    if d_end != 0.0:
                        t_event = t_piece
                        direction = 1 if d_end > 0.0 else -1
                elif abs(d_end) > corner:
                    direction = 1 if d_end > 0.0 else -1
                    if locate_events == 0:
                        # switch at the step end: the whole step is taken locked
                        force_b = spring_force(x_b - x1, fy, k) + mass * a_b
                        work += 0.5 * (force_a * v_a + force_b * v_b) * (t_end - t_piece)
                        t_piece = t_end
                        force_a = force_b
                        x_a, v_a, a_a = x_b, v_b, a_b
                        n_events = _log_event(n_events, t_piece, x1, LOCKED, direction, CAUSE_UNLOCK, events)
                        mode = direction
                        v1 = 0.0
                        excess_guess = 0.0
                        history = 0
                        break
                    f_low = _event_residual(EVENT_UNLOCK, t_piece, t_piece, direction, x1, 0.0, k, fy, motion_code, params, tt, xx, vv, aa)
                    if f_low >= 0.0:
                        t_event = t_piece
                    else:
                        f_high = direction * 2.0 * k * d_end - fy
                        t_event = locate_event(EVENT_UNLOCK, t_piece, t_end, f_low, f_high, t_piece, direction, x1, 0.0, k, fy, motion_code, params, tt, xx, vv, aa)
                        if not (t_event == t_event):
                            return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                if direction == 0:
                    # locked through the rest of the step
                    force_b = spring_force(x_b - x1, fy, k) + mass * a_b
                    work += 0.5 * (force_a * v_a + force_b * v_b) * (t_end - t_piece)
                    t_piece = t_end
                    force_a = force_b
                    x_a, v_a, a_a = x_b, v_b, a_b
                else:
                    if t_event > t_piece:
                        x_e, v_e, a_e = motion_state(t_event, motion_code, params, tt, xx, vv, aa)
                        force_e = spring_force(x_e - x1, fy, k) + mass * a_e
                        work += 0.5 * (force_a * v_a + force_e * v_e) * (t_event - t_piece)
                        t_piece = t_event
                        x_a, v_a, a_a, force_a = x_e, v_e, a_e, force_e
                    n_events = _log_event(n_events, t_piece, x1, LOCKED, direction, CAUSE_UNLOCK, events)
                    mode = direction
                    v1 = 0.0
                    excess_guess = 0.0
                    history = 0
                    switches += 1
            else:
                h = t_end - t_piece
                regular = full_step and t_piece == t
                # a whole step, possibly stretched onto a stop: it continues the predictor's sequence
                sequential = t_piece == t and abs(h - dt) <= snap
                if regular:
                    k1, inverse_k1, beta = k1_full, inverse_k1_full, beta_full
                else:
                    k1 = 0.5 * k * h
                    inverse_k1 = 1.0 / k1
                    beta = damping * inverse_k1
                driving = mode * (k * (x_b - x1 - 0.5 * h * v1)) + 0.5 * fy
                if driving > fy:
                    if sequential and history >= 3:
                        excess_guess = 3.0 * (y_1 - y_2) + y_3
                    elif sequential and history == 2:
                        excess_guess = 2.0 * y_1 - y_2
                    magnitude, speed, excess_guess, iterations = solve_flow_step(
                        driving, k1, inverse_k1, beta, fy, inverse_fy, damping, hedstrom_loss, transition_speed, excess_guess
                    )
                    if sequential:
                        y_3, y_2, y_1 = y_2, y_1, excess_guess
                        history += 1
                    else:
                        history = 0
                    if iterations < 0:
                        return SOLVE_FAILED, n_events, n_steps, t_piece
                    newton_total += iterations
                    flow_solves += 1
                    v1_b = mode * speed
                    x1_b = x1 + 0.5 * h * (v1 + v1_b)
                    force_spring_b = mode * magnitude
                    force_b = force_spring_b + mass * a_b
                    work += 0.5 * (force_a * v_a + force_b * v_b) * h
                    dissipation += 0.5 * ((force_a - mass * a_a) * v1 + force_spring_b * v1_b) * h
                    x1 = x1_b
                    v1 = v1_b
                    t_piece = t_end
                    force_a = force_b
                    x_a, v_a, a_a = x_b, v_b, a_b
                else:
                    # flow reversal inside this piece
                    f_low = _event_residual(EVENT_REVERSAL, t_piece, t_piece, mode, x1, v1, k, fy, motion_code, params, tt, xx, vv, aa)
                    f_high = driving - fy
                    if locate_events == 0:
                        t_event = t_end
                    elif f_low <= 0.0:
                        t_event = t_piece
                    else:
                        t_event = locate_event(EVENT_REVERSAL, t_piece, t_end, f_low, f_high, t_piece, mode, x1, v1, k, fy, motion_code, params, tt, xx, vv, aa)
                        if not (t_event == t_event):
                            return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                    h = t_event - t_piece
                    x_e, v_e, a_e = motion_state(t_event, motion_code, params, tt, xx, vv, aa)
                    x1_e = x1 + 0.5 * h * v1
                    force_spring_e = mode * fy
                    force_e = force_spring_e + mass * a_e
                    work += 0.5 * (force_a * v_a + force_e * v_e) * h
                    dissipation += 0.5 * (force_a - mass * a_a) * v1 * h
                    x1 = x1_e
                    v1 = 0.0
                    t_piece = t_event
                    x_a, v_a, a_a = x_e, v_e, a_e
                    # the spring force at lock, from the state (equals s F_y up to rounding)
                    force_a = spring_force(x_a - x1, fy, k) + mass * a_a
                    n_events = _log_event(n_events, t_piece, x1, mode, LOCKED, CAUSE_FLOW_REVERSAL, events)
                    mode = LOCKED
                    history = 0
                    switches += 1
            if switches > max_switches_per_step:
                summary[SUM_NEWTON_ITERATIONS] = newton_total
                summary[SUM_FLOW_SOLVES] = flow_solves
                return CHATTERING, n_events, n_steps, t_piece
        t = t_end
        if abs(force_a) > peak:
            peak = abs(force_a)
        if not (x1 == x1 and v1 == v1 and abs(x1) < 1e30 and abs(v1) < 1e30 and force_a == force_a):
            return NONFINITE, n_events, n_steps, t

    summary[SUM_NEWTON_ITERATIONS] = newton_total
    summary[SUM_FLOW_SOLVES] = flow_solves
    summary[SUM_PEAK_FORCE] = peak
    return SUCCESS, n_events, n_steps, t
