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


# --- integrator twins ----------------------------------------------------------------------------


def _sine(amplitude, frequency):
    omega = 2.0 * math.pi * frequency

    def motion(t):
        return (amplitude * math.sin(omega * t), amplitude * omega * math.cos(omega * t),
                -amplitude * omega**2 * math.sin(omega * t))

    return motion


def lock_logic_twin(c, k, m, fy, amplitude, frequency, dt, duration):
    """Technique 1 in plain Python: trapezoidal rule + lock logic, written from the equations.

    Flow steps solve ``chi(v) = kappa(x - x1 - h/2 (v_n + v))`` for ``v`` with
    :func:`scipy.optimize.brentq` (the kernel solves a cubic in the force by
    Newton); events by ``brentq`` on ``|kappa| - F_y`` along the substep.

    Returns (times, forces, work at the end, events) with forces at every step end.
    """
    from scipy.optimize import brentq

    motion = _sine(amplitude, frequency)
    corner = fy / (2.0 * k)
    x1, v1, mode = 0.0, 0.0, 0
    t = 0.0
    times, forces, events = [0.0], [0.0], []
    work = 0.0
    n = int(round(duration / dt))

    def force_at(tt, x1_):
        x, _, a = motion(tt)
        return spring_force_twin(x - x1_, fy, k) + m * a

    for i in range(n):
        t_end = (i + 1) * dt
        piece = t
        while piece < t_end - 1e-15:
            if mode == 0:
                d_end = motion(t_end)[0] - x1
                if fy == 0.0 and d_end != 0.0:
                    t_event, direction = piece, (1 if d_end > 0 else -1)
                elif fy > 0.0 and abs(d_end) > corner:
                    direction = 1 if d_end > 0 else -1
                    g = lambda tt: direction * (motion(tt)[0] - x1) - corner  # noqa: E731
                    t_event = piece if g(piece) >= 0 else brentq(g, piece, t_end, xtol=1e-16, rtol=8.9e-16)
                else:
                    work += 0.5 * (force_at(piece, x1) * motion(piece)[1] + force_at(t_end, x1) * motion(t_end)[1]) * (t_end - piece)
                    piece = t_end
                    continue
                work += 0.5 * (force_at(piece, x1) * motion(piece)[1] + force_at(t_event, x1) * motion(t_event)[1]) * (t_event - piece)
                events.append((t_event, 0, direction))
                piece, mode, v1 = t_event, direction, 0.0
            else:
                s = mode
                h = t_end - piece
                x_end = motion(t_end)[0]

                def residual(speed):  # chi(s speed) - kappa(...), in the flow direction
                    return damper_force_twin(speed, fy, c) - s * spring_force_twin(x_end - x1 - 0.5 * h * (v1 + s * speed), fy, k)

                if residual(0.0 + 1e-300) < 0.0:
                    high = 1.0
                    while residual(high) < 0.0:
                        high *= 2.0
                    speed = brentq(residual, 0.0, high, xtol=1e-18, rtol=8.9e-16)
                    x1_new = x1 + 0.5 * h * (v1 + s * speed)
                    work += 0.5 * (force_at(piece, x1) * motion(piece)[1] + force_at(t_end, x1_new) * motion(t_end)[1]) * h
                    x1, v1, piece = x1_new, s * speed, t_end
                else:
                    def reversal(tt):
                        return s * spring_force_twin(motion(tt)[0] - x1 - 0.5 * (tt - piece) * v1, fy, k) - fy

                    t_event = piece if reversal(piece) <= 0 else brentq(reversal, piece, t_end, xtol=1e-16, rtol=8.9e-16)
                    x1_new = x1 + 0.5 * (t_event - piece) * v1
                    work += 0.5 * (force_at(piece, x1) * motion(piece)[1] + force_at(t_event, x1_new) * motion(t_event)[1]) * (t_event - piece)
                    events.append((t_event, s, 0))
                    x1, v1, piece, mode = x1_new, 0.0, t_event, 0
        t = t_end
        times.append(t)
        forces.append(force_at(t, x1))
    return times, forces, work, events


def inverse_twin(c, k, m, fy, amplitude, frequency, dt, duration):
    """Technique 2 in plain Python: RK4 on x1' = chi^-1(kappa(x - x1)) with W' = F x'.

    Returns (times, forces, work at the end).
    """
    motion = _sine(amplitude, frequency)

    def rates(t, x1):
        x, v, a = motion(t)
        spring = spring_force_twin(x - x1, fy, k)
        return damper_velocity_twin(spring, fy, c), (spring + m * a) * v

    x1, work, t = 0.0, 0.0, 0.0
    times, forces = [0.0], [0.0]
    for i in range(int(round(duration / dt))):
        r1, w1 = rates(t, x1)
        r2, w2 = rates(t + dt / 2, x1 + dt / 2 * r1)
        r3, w3 = rates(t + dt / 2, x1 + dt / 2 * r2)
        r4, w4 = rates(t + dt, x1 + dt * r3)
        x1 += dt * (r1 + 2 * r2 + 2 * r3 + r4) / 6
        work += dt * (w1 + 2 * w2 + 2 * w3 + w4) / 6
        t = (i + 1) * dt
        x, _, a = motion(t)
        times.append(t)
        forces.append(spring_force_twin(x - x1, fy, k) + m * a)
    return times, forces, work
