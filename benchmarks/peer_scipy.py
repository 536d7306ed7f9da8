"""The peer: the damper job written with SciPy's solve_ivp the way a user would without hybridsim.

Plain-Python right-hand side of the inverse-function ODE (seed eq. 7, the
continuous formulation) with the work integral as a second state, events for
the mode changes (|kappa| = F_y), integrated piecewise between field switches.
``max_step`` is bounded (period / 50): without it LSODA strides over the locked
start, where the right-hand side is zero, and returns a wrong loop area.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def peer_loop_area(damper, amplitude, frequency, switch_times, switch_fields, duration, *, method, rtol):
    """Loop area over the last motion cycle, J (and the number of RHS evaluations)."""
    c, k, m = damper.damping_N_s_m, damper.stiffness_N_m, damper.mass_kg
    omega = 2 * math.pi * frequency

    def rhs(t, y, fy):
        x = amplitude * math.sin(omega * t)
        v = amplitude * omega * math.cos(omega * t)
        a = -amplitude * omega * omega * math.sin(omega * t)
        d = x - y[0]
        spring = 2 * k * d if abs(d) <= fy / (2 * k) else k * d + math.copysign(fy / 2, d)
        if abs(spring) <= fy:
            u = 0.0
        else:
            s = fy / (2 * abs(spring))
            u = math.copysign(abs(spring) / c * (1 - 3 * s + 4 * s**3), spring)
        return [u, (spring + m * a) * v]

    def mode_change(t, y, fy):
        x = amplitude * math.sin(omega * t)
        return abs(x - y[0]) - fy / (2 * k)

    edges = list(switch_times) + [duration]
    t0, y, nfev = 0.0, np.array([0.0, 0.0]), 0
    window_start = duration - 1.0 / frequency
    work_at = {}
    for i, fy in enumerate(float(damper.yield_force(e)) for e in switch_fields):
        t1 = edges[i + 1]
        sol = solve_ivp(rhs, (t0, t1), y, method=method, rtol=rtol, atol=[1e-9 * amplitude, 1e-6],
                        args=(fy,), events=mode_change, dense_output=True, max_step=1.0 / (50 * frequency))
        nfev += sol.nfev
        if t0 <= window_start <= t1:
            work_at["start"] = float(sol.sol(window_start)[1])
        t0, y = t1, sol.y[:, -1]
    return float(y[1] - work_at["start"]), nfev
