"""The one bracketed root finder of the kernels: Illinois (modified regula falsi) with bisection.

Every event location (unlock, flow reversal, stick, technique 2's band
crossings) and every bracketed scalar solve of a step (the general flow step,
the inertial step) calls :func:`illinois`.  Numba has no closures, so the
function whose root is sought is chosen by an integer ``kind`` (``ROOT_*``) and
reads its constants from ``args``, a tuple of N_ARGS floats (layout per kind
below; unused entries zero) -- a value, not an array: nothing is allocated, and
the step loop keeps no scratch array alive (an array argument to these calls
cost the seed loop ~8 % per step even where no event occurred).
:func:`residual` is that dispatch; :func:`pack` builds ``args``.

Answers (``answer``): ANSWER_FAR_END returns the bracket end on the far side of
the root (so the new mode starts consistently), ANSWER_MIDPOINT the bracket's
midpoint, ANSWER_LAST the last point evaluated.  Each caller states its
tolerance ``relative * max(|a|, |b|) + absolute``.
"""

from __future__ import annotations

import math

from numba import types

from hybridsim.kernels.hooks import inertia_residual, spring_extension
from hybridsim.kernels.jit import called_kernel, inline_kernel, kernel, typed_kernel
from hybridsim.kernels.motion import motion_state
from hybridsim.kernels.valve import damper_force

ANSWER_FAR_END = 0
ANSWER_MIDPOINT = 1
ANSWER_LAST = 2

#: Seed unlock ``s 2k (x - x1) - F_y`` (N): args [s, x1, k, F_y].
ROOT_UNLOCK = 0
#: Seed flow reversal ``s k (x - x1 - (t - t0) v1 / 2) - F_y / 2`` (N): args [s, t0, x1, v1, k, F_y].
ROOT_REVERSAL = 1
#: Band edge ``s (x - x1 - (t - t0) v1 / 2) - corner - (t - t0) drift`` (m): args [s, t0, x1, v1, corner, drift]
#: (``drift`` 0 but for a creeping lock, where the band's edge moves with the trapezoidal step's x1).
ROOT_BAND = 2
#: Band edge on a step's cubic Hermite ``s (x - H(t - t0)) - corner`` (m): args [s, t0, h, corner, x1a, x1b, v1a, v1b].
ROOT_HERMITE_BAND = 3
#: General flow step ``chi(u(G)) - G`` in the force magnitude G (N):
#: args [s, x_end, x1, v1, h, F_y, c, k, d, u_c].
ROOT_FLOW_FORCE = 4
#: Inertial step residual in the end velocity (N s): args [v1, F_a, chi_a, x_end, x1, h, m_f, F_y, c, k, d, u_c].
ROOT_INERTIA_VELOCITY = 5
#: Stick time: ``s R(s 0+)`` on the substep from t0 ending at time t (N s):
#: args [s, t0, v1, F_a, chi_a, x1, m_f, F_y, c, k, d, u_c].
ROOT_INERTIA_STICK = 6
N_ARGS = 12

_FLOATS = types.Array(types.float64, 1, "C")
#: The one specialisation of :func:`illinois`: (kind, a, b, fa, fb, args, motion code, the motion's
#: five arrays, slots, relative, absolute, max iterations, secant iterations, answer) -> (root, iterations).
ILLINOIS_SIGNATURE = types.Tuple((types.float64, types.int64))(
    types.int64, types.float64, types.float64, types.float64, types.float64, types.UniTuple(types.float64, N_ARGS),
    types.int64, _FLOATS, _FLOATS, _FLOATS, _FLOATS, _FLOATS, _FLOATS, types.float64, types.float64,
    types.int64, types.int64, types.int64)


@inline_kernel
def pack(a0, a1=0.0, a2=0.0, a3=0.0, a4=0.0, a5=0.0, a6=0.0, a7=0.0, a8=0.0, a9=0.0, a10=0.0, a11=0.0):
    """The ``args`` tuple of a residual (floats; missing entries zero)."""
    return (float(a0), float(a1), float(a2), float(a3), float(a4), float(a5), float(a6), float(a7), float(a8),
            float(a9), float(a10), float(a11))


@inline_kernel
def hermite(tau, h, y0, y1, m0, m1):
    """Cubic Hermite through ``(0, y0, m0)`` and ``(h, y1, m1)`` at ``tau``."""
    u = tau / h
    u2 = u * u
    u3 = u2 * u
    return (2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * m0 + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * m1


@inline_kernel
def flow_speed(g, direction, x_end, x1, v1, h, yield_force, stiffness, slots):
    """Flow-direction speed at a trapezoidal step's end if the spring force magnitude there is ``g``."""
    x1_end = x_end - direction * spring_extension(g, yield_force, stiffness, slots)
    return direction * (2.0 * (x1_end - x1) / h - v1)


@called_kernel
def position_residual(kind, x, t, args):
    """The event residuals that depend on the piston position ``x`` at time ``t`` only."""
    if kind == ROOT_UNLOCK:
        return args[0] * 2.0 * args[2] * (x - args[1]) - args[3]
    if kind == ROOT_REVERSAL:
        return args[0] * args[4] * (x - args[2] - 0.5 * (t - args[1]) * args[3]) - 0.5 * args[5]
    if kind == ROOT_BAND:
        return args[0] * (x - args[2] - 0.5 * (t - args[1]) * args[3]) - args[4] - args[5] * (t - args[1])
    return args[0] * (x - hermite(t - args[1], args[2], args[4], args[5], args[6], args[7])) - args[3]


@kernel
def event_residual(kind, t, args, motion_code, params, tt, xx, vv, aa):
    """:func:`position_residual` at time ``t`` (s), where the step loop checks an event.

    Called, not inlined: an event check is rare, and each inlined copy (the motion's table search,
    every kind's residual) made the step loop's compilation longer.
    """
    x, _, _ = motion_state(t, motion_code, params, tt, xx, vv, aa)
    return position_residual(kind, x, t, args)


@inline_kernel
def residual(kind, z, args, motion_code, params, tt, xx, vv, aa, slots):
    """The function of kind ``kind`` at ``z`` (a time, a force or a velocity)."""
    if kind == ROOT_FLOW_FORCE:
        u = flow_speed(z, args[0], args[1], args[2], args[3], args[4], args[5], args[7], slots)
        return (damper_force(u, args[5], args[6], args[8], args[9]) if u > 0.0 else args[5]) - z
    if kind == ROOT_INERTIA_VELOCITY:
        return inertia_residual(z, args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8],
                                args[9], args[10], args[11], slots)
    x, _, _ = motion_state(z, motion_code, params, tt, xx, vv, aa)
    if kind == ROOT_INERTIA_STICK:
        direction = args[0]
        return direction * inertia_residual(direction * 1e-300, args[2], args[3], args[4], x, args[5], z - args[1],
                                            args[6], args[7], args[8], args[9], args[10], args[11], slots)
    return position_residual(kind, x, z, args)


@typed_kernel(ILLINOIS_SIGNATURE)
def illinois(kind, a, b, fa, fb, args, motion_code, params, tt, xx, vv, aa, slots,
             relative, absolute, max_iterations, secant_iterations, answer):  # fmt: skip
    """Root of the kind-``kind`` function in ``[a, b]`` where ``fa``, ``fb`` have opposite signs.

    Illinois steps (the end kept twice running has its value halved) for the
    first ``secant_iterations``, plain bisection after; a point outside the
    bracket is replaced by the midpoint.  Converged when the bracket is below
    ``relative * max(|a|, |b|) + absolute``, or on an exact zero (returned itself).

    Returns
    -------
    root : float
        By ``answer`` (module docstring); after ``max_iterations`` without
        convergence, the far end (ANSWER_FAR_END) or the midpoint.
    iterations : int
        Function evaluations, or -1 when it did not converge.
    """
    if answer != ANSWER_LAST and b - a <= relative * max(abs(a), abs(b), 1e-300) + absolute:
        return (b if answer == ANSWER_FAR_END else 0.5 * (a + b)), 0
    side = 0
    for iteration in range(max_iterations):
        if iteration < secant_iterations and fa != fb:
            z = (a * fb - b * fa) / (fb - fa)
        else:
            z = 0.5 * (a + b)
        if not (a < z < b):
            z = 0.5 * (a + b)
        f = residual(kind, z, args, motion_code, params, tt, xx, vv, aa, slots)
        if f == 0.0:
            return z, iteration + 1
        if (f > 0.0) == (fa > 0.0):
            a = z
            fa = f
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b = z
            fb = f
            if side == 1:
                fa *= 0.5
            side = 1
        if b - a <= relative * max(abs(a), abs(b), 1e-300) + absolute:
            if answer == ANSWER_FAR_END:
                return b, iteration + 1
            if answer == ANSWER_MIDPOINT:
                return 0.5 * (a + b), iteration + 1
            return z, iteration + 1
    return (b if answer == ANSWER_FAR_END else 0.5 * (a + b)), -1


@kernel
def locate_time(kind, a, b, fa, fb, args, motion_code, params, tt, xx, vv, aa, slots):
    """An event time in ``[a, b]`` (s) to rounding of the time (far-end answer); NaN if not found."""
    t, iterations = illinois(kind, a, b, fa, fb, args, motion_code, params, tt, xx, vv, aa, slots,
                             4e-16, 0.0, 200, 200, ANSWER_FAR_END)
    return t if iterations >= 0 else math.nan
