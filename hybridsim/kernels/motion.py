"""Numba evaluation of the prescribed piston motion inside the step loops."""

from __future__ import annotations

import math

import numpy as np

from hybridsim.kernels.jit import called_kernel, inline_kernel, kernel

MOTION_SINE = 0
MOTION_SAMPLED = 1
#: The motion over one step of a fluid mass behind a compliant joint, which the step loop writes into
#: ``params[JOINT_MOTION:]``: ``t_a, t_b, y_a, y_b, v_a, v_b, a`` (a cubic Hermite, the acceleration held).
#: In ``params``, not in the tables, so that a step's calls see the same arrays whatever the motion.
MOTION_JOINT = 2
JOINT_MOTION = 4
#: The length of ``params`` with room for a joint's step (the sinusoid's four, then the step's seven).
N_MOTION_PARAMS = JOINT_MOTION + 7


@kernel
def _find_interval(table_t, t):
    """Index ``i`` with ``table_t[i] <= t < table_t[i + 1]`` (clamped to the table).

    A recording's sample times are evenly spaced but for their rounding, so the bisection's
    bracket is first narrowed to the interval guessed from the mean spacing and its
    neighbours: where the guess is right or one off, no bisection step is left, where a
    bisection of a 10^4-sample table took 14 unpredictable branches (about 40 % of a fit's step
    on recorded motion).  An uneven table bisects what is left; the index is the same either way.
    Compiled once and called, not inlined: inlined in the step loops, this search made the
    seed's sinusoid path beside it 5-10 % slower per step (measured with ``kernel_ab.py``);
    called, 2-3 % (technique 2's 5-7 %), for a recorded-motion step 0.61x at a fit's step
    (docs/notes.md, round 24).
    """
    n = table_t.shape[0]
    if not t > table_t[0]:  # a NaN time too, as the bisection alone gave it (and int(NaN) is undefined)
        return 0
    if t >= table_t[n - 1]:
        return n - 2
    guess = int((t - table_t[0]) / (table_t[n - 1] - table_t[0]) * (n - 1))
    # in [0, n - 2] is enough: guess + 2 is read only once t >= table_t[guess + 1] (so guess + 1 < n - 1),
    # guess - 1 only once t < table_t[guess] (so guess > 0)
    guess = min(max(guess, 0), n - 2)
    low, high = 0, n - 1
    if table_t[guess] <= t:
        low = guess
        if table_t[guess + 1] > t:
            return guess
        if table_t[guess + 2] > t:
            return guess + 1
    else:
        high = guess
        if table_t[guess - 1] <= t:
            return guess - 1
    while high - low > 1:
        mid = (low + high) >> 1
        if table_t[mid] <= t:
            low = mid
        else:
            high = mid
    return low


@inline_kernel
def hermite(u, h, x0, x1, v0, v1):
    """The cubic Hermite through ``(x0, v0)`` and ``(x1, v1)`` over an interval of ``h`` s, at its fraction ``u``:
    displacement (m) and velocity (m/s)."""
    m0 = v0 * h
    m1 = v1 * h
    u2 = u * u
    u3 = u2 * u
    x = (2 * u3 - 3 * u2 + 1) * x0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * x1 + (u3 - u2) * m1
    v = ((6 * u2 - 6 * u) * x0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * x1 + (3 * u2 - 2 * u) * m1) / h
    return x, v


@inline_kernel
def sampled_state(t, table_t, table_x, table_v, table_a):
    """Recorded motion at ``t``: cubic Hermite through ``(table_x, table_v)``, acceleration linear in ``table_a``.

    Displacement (m), velocity (m/s), acceleration (m/s^2).  The step loops inline this, not
    :func:`motion_state`, where the sinusoid has its own rotation path: the sinusoid's branch is
    then not compiled into them a second time (smaller loops, for the seed path's step).
    """
    i = _find_interval(table_t, t)
    t0 = table_t[i]
    h = table_t[i + 1] - t0
    u = (t - t0) / h
    x, v = hermite(u, h, table_x[i], table_x[i + 1], table_v[i], table_v[i + 1])
    a = table_a[i] + u * (table_a[i + 1] - table_a[i])
    return x, v, a


@kernel
def joint_step_state(t, params):
    """The cubic Hermite of one step's motion in ``params[JOINT_MOTION:]`` at ``t`` (m, m/s, m/s^2)."""
    t0 = params[JOINT_MOTION]
    h = params[JOINT_MOTION + 1] - t0
    x, v = hermite((t - t0) / h, h, params[JOINT_MOTION + 2], params[JOINT_MOTION + 3], params[JOINT_MOTION + 4],
                   params[JOINT_MOTION + 5])
    return x, v, params[JOINT_MOTION + 6]


@inline_kernel
def motion_state(t, code, params, table_t, table_x, table_v, table_a):
    """Piston displacement (m), velocity (m/s) and acceleration (m/s^2) at time ``t``.

    ``code`` MOTION_SINE: ``params = [X, omega, phase, offset]``.
    ``code`` MOTION_SAMPLED: :func:`sampled_state`.
    ``code`` MOTION_JOINT: the step of a fluid joint's mass in ``params[JOINT_MOTION:]``.
    """
    if code == MOTION_JOINT:
        return joint_step_state(t, params)
    if code == MOTION_SINE:
        amplitude = params[0]
        omega = params[1]
        phase = omega * t + params[2]
        s = math.sin(phase)
        c = math.cos(phase)
        return params[3] + amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s
    return sampled_state(t, table_t, table_x, table_v, table_a)


@kernel
def motion_state_called(t, code, params, table_t, table_x, table_v, table_a):
    """:func:`motion_state` compiled once and called, not inlined: for a step loop's rare evaluations.

    The start, the stops and the events need the motion seldom; inlining :func:`motion_state`
    (and its table search) at each of those sites made the step loop's IR, and so its numba
    compilation, much larger for no speed.  The per-step evaluation stays inlined.
    """
    return motion_state(t, code, params, table_t, table_x, table_v, table_a)


#: Full steps advanced by rotation before the sinusoid is re-evaluated directly.
RESYNC_STEPS = 1024


@called_kernel
def sine_advance(sin_phase, cos_phase, t_new, rotations, full_step, cos_step, sin_step, params):
    """(sin, cos) of the sinusoid's phase at ``t_new`` and the updated rotation count.

    A full fixed step rotates the previous (sin, cos) by the step's angle -- no
    transcendental call; a cut step, or every RESYNC_STEPS rotations, evaluates
    directly so rounding cannot accumulate (drift stays below ~1e-13 of X).
    """
    if full_step and rotations < RESYNC_STEPS:
        return (sin_phase * cos_step + cos_phase * sin_step, cos_phase * cos_step - sin_phase * sin_step, rotations + 1)
    phase = params[1] * t_new + params[2]
    return math.sin(phase), math.cos(phase), 0


@called_kernel
def sine_state(sin_phase, cos_phase, params):
    """x (m), v (m/s), a (m/s^2) of the sinusoid from the (sin, cos) of its phase."""
    amplitude = params[0]
    omega = params[1]
    return params[3] + amplitude * sin_phase, amplitude * omega * cos_phase, -amplitude * omega * omega * sin_phase


@kernel
def merge_stops(sample_times, switch_times, switch_values, window_start, window_end, t_end, tolerance,
                yield_coeff, yield_exponent, sample_code, field_code, window_start_code, window_end_code):
    """Merge sorted sample times, field switches, the loop-area window and the end into one stop list.

    Stops closer than ``tolerance`` become one, their codes OR-ed and the
    switch's control value kept; each stop's yield force follows the yield law
    ``coeff |u|^exponent`` of its control value.

    Returns
    -------
    stop_t, stop_code, stop_control, stop_yield_force : arrays of the merged length
    """
    extra_t = np.empty(3)
    extra_code = np.zeros(3, dtype=np.int64)
    extra_t[0], extra_code[0] = window_start, window_start_code
    extra_t[1], extra_code[1] = window_end, window_end_code
    extra_t[2] = t_end
    if extra_t[2] < extra_t[1]:  # window ends are never after the end, but keep the list sorted
        extra_t[1], extra_t[2] = extra_t[2], extra_t[1]
        extra_code[1], extra_code[2] = extra_code[2], extra_code[1]
    n = sample_times.shape[0] + switch_times.shape[0] + 3
    stop_t = np.empty(n)
    stop_code = np.zeros(n, dtype=np.int64)
    stop_control = np.zeros(n)
    i = j = e = 0
    m = 0
    while i < sample_times.shape[0] or j < switch_times.shape[0] or e < 3:
        t = math.inf
        source = -1
        if i < sample_times.shape[0] and sample_times[i] < t:
            t = sample_times[i]
            source = 0
        if j < switch_times.shape[0] and switch_times[j] < t:
            t = switch_times[j]
            source = 1
        if e < 3 and extra_t[e] < t:
            t = extra_t[e]
            source = 2
        if m == 0 or t - stop_t[m - 1] > tolerance:
            stop_t[m] = t
            m += 1
        if source == 0:
            stop_code[m - 1] |= sample_code
            i += 1
        elif source == 1:
            stop_code[m - 1] |= field_code
            stop_control[m - 1] = switch_values[j]
            j += 1
        else:
            stop_code[m - 1] |= extra_code[e]
            e += 1
    stop_yield_force = np.empty(m)
    for k in range(m):
        stop_yield_force[k] = yield_coeff * abs(stop_control[k]) ** yield_exponent if stop_control[k] != 0.0 else 0.0
    return stop_t[:m], stop_code[:m], stop_control[:m], stop_yield_force
