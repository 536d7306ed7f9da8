"""Slow plain-Python twins of the numba kernels, written independently of them.

They share no code with :mod:`hybridsim`'s kernels: the forward damper
function here bisects the seed's cubic in its original (dimensional) form; the
inverse uses the printed ``(1 - 3 s + 4 s^3)`` form; the spring follows eq. 6
case by case.  Tests compare kernels against these.
"""

from __future__ import annotations

import math


def damper_force_twin(u, fy, c):
    """Largest root of ``F^3 - (c|u| + 1.5 F_y) F^2 + 0.5 F_y^3`` by bisection, signed."""
    if u == 0.0:
        return 0.0
    n = c * abs(u)
    if fy == 0.0:
        return math.copysign(n, u)

    def cubic(f):
        return f * f * (f - (n + 1.5 * fy)) + 0.5 * fy**3

    low, high = fy, n + 1.5 * fy  # cubic(F_y) = -n F_y^2 < 0, cubic(N + 1.5 F_y) = 0.5 F_y^3 > 0
    for _ in range(2000):
        mid = 0.5 * (low + high)
        if mid <= low or mid >= high:
            break
        if cubic(mid) > 0.0:
            high = mid
        else:
            low = mid
    return math.copysign(0.5 * (low + high), u)


def damper_velocity_twin(force, fy, c):
    """Buckingham-Reiner slit inverse in the printed form ``(|F|/c)(1 - 3s + 4s^3)``."""
    if abs(force) <= fy:
        return 0.0
    s = fy / (2.0 * abs(force))
    return math.copysign(abs(force) / c * (1.0 - 3.0 * s + 4.0 * s**3), force)


def spring_force_twin(d, fy, k):
    """Seed eq. 6, case by case."""
    if abs(d) <= fy / (2.0 * k):
        return 2.0 * k * d
    if d < -fy / (2.0 * k):
        return k * d - fy / 2.0
    return k * d + fy / 2.0
