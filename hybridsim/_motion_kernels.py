"""Numba evaluation of the prescribed piston motion inside the step loops."""

from __future__ import annotations

import math

from ._jit import inline_kernel, kernel

MOTION_SINE = 0
MOTION_SAMPLED = 1


@inline_kernel
def _find_interval(table_t, t):
    """Index ``i`` with ``table_t[i] <= t < table_t[i + 1]`` (clamped to the table)."""
    n = table_t.shape[0]
    if t <= table_t[0]:
        return 0
    if t >= table_t[n - 1]:
        return n - 2
    low, high = 0, n - 1
    while high - low > 1:
        mid = (low + high) >> 1
        if table_t[mid] <= t:
            low = mid
        else:
            high = mid
    return low


@inline_kernel
def motion_state(t, code, params, table_t, table_x, table_v, table_a):
    """Piston displacement (m), velocity (m/s) and acceleration (m/s^2) at time ``t``.

    ``code`` MOTION_SINE: ``params = [X, omega, phase, offset]``.
    ``code`` MOTION_SAMPLED: cubic Hermite through ``(table_x, table_v)``,
    acceleration linear in ``table_a``.
    """
    if code == MOTION_SINE:
        amplitude = params[0]
        omega = params[1]
        phase = omega * t + params[2]
        s = math.sin(phase)
        c = math.cos(phase)
        return params[3] + amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s
    i = _find_interval(table_t, t)
    t0 = table_t[i]
    h = table_t[i + 1] - t0
    u = (t - t0) / h
    x0 = table_x[i]
    x1 = table_x[i + 1]
    m0 = table_v[i] * h
    m1 = table_v[i + 1] * h
    u2 = u * u
    u3 = u2 * u
    x = (2 * u3 - 3 * u2 + 1) * x0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * x1 + (u3 - u2) * m1
    v = ((6 * u2 - 6 * u) * x0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * x1 + (3 * u2 - 2 * u) * m1) / h
    a = table_a[i] + u * (table_a[i + 1] - table_a[i])
    return x, v, a


#: Full steps advanced by rotation before the sinusoid is re-evaluated directly.
RESYNC_STEPS = 1024


@inline_kernel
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


@inline_kernel
def sine_state(sin_phase, cos_phase, params):
    """x (m), v (m/s), a (m/s^2) of the sinusoid from the (sin, cos) of its phase."""
    amplitude = params[0]
    omega = params[1]
    return params[3] + amplitude * sin_phase, amplitude * omega * cos_phase, -amplitude * omega * omega * sin_phase
