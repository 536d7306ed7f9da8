"""SciPy reference solution: the accuracy yardstick for both techniques (never the fast path).

The model is integrated piece by piece: within each piece the mode is fixed
and the right-hand side smooth, so a high-order adaptive method (DOP853 at
``rtol = 1e-11`` by default) is accurate to near rounding.  Pieces end at
field switches (known times) and at mode changes, found by ``solve_ivp``'s
terminal events: in LOCKED the unlock ``|x - x1| = F_y / (2k)``, in FLOW the
flow reversal (the spring force falling back to ``F_y``).  ``max_step`` is
bounded by 1/200 of the motion period: without it the solver strides over the
locked start (where the right-hand side is zero) and misses the unlock.

State ``[x1, W, D]``: damper displacement, work ``integral F dx`` and the
damper's dissipation.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from hybridsim.kernels import layout
from hybridsim.kernels import valve as valve
from hybridsim.kernels.motion import motion_state
from hybridsim.simulation import status as codes
from hybridsim.simulation.result import Event, wrap


def _sign(value):
    return 1 if value > 0 else (-1 if value < 0 else 0)


def run_reference(job, *, rtol=1e-11, method="DOP853"):
    """Integrate a prepared job (:func:`hybridsim.simulation.job.prepare`) with SciPy.

    Returns
    -------
    SimulationResult
        ``method="reference"``; ``steps`` counts SciPy's accepted steps.
    """
    damper = job.damper
    k = damper.stiffness_N_m
    c = damper.damping_N_s_m
    m = damper.mass_kg
    loss = damper.hedstrom_loss
    speed_c = damper.hedstrom_transition_speed_m_s
    motion = job.motion
    period = motion.period_s or max((job.t_end - job.t_start) / 50.0, 1e-3)
    max_step = period / 200.0
    atol = np.array([1e-15, 1e-10, 1e-10])

    if hasattr(motion, "amplitude_m"):
        amplitude, omega = motion.amplitude_m, 2.0 * math.pi * motion.frequency_Hz
        phase0, offset = motion.phase_rad, motion.offset_m

        def motion_at(t):
            s_, c_ = math.sin(omega * t + phase0), math.cos(omega * t + phase0)
            return offset + amplitude * s_, amplitude * omega * c_, -amplitude * omega * omega * s_
    else:
        arguments = motion.kernel_arguments()

        def motion_at(t):
            return motion_state(float(t), *arguments)

    def inverse(force, fy):
        if loss > 0.0:
            return valve.damper_velocity_newton(force, fy, c, loss, speed_c)
        return valve.damper_velocity_exact(force, fy, c)

    # field segments: [start, switch_1, ..., end]
    field_stops = job.stop_code & layout.STOP_FIELD != 0
    seg_times = np.concatenate([[job.t_start], job.stop_t[field_stops], [job.t_end]])
    seg_fy = np.concatenate([[job.yield_force_initial], job.stop_yield_force[field_stops]])

    pieces = []  # (t0, t1, dense solution or constant state, mode, fy)
    events = []
    y = np.array([job.x1_initial, 0.0, 0.0])
    n_steps = 0
    started = time.perf_counter()
    mode = None
    for segment in range(seg_fy.size):
        a_seg, b_seg, fy = float(seg_times[segment]), float(seg_times[segment + 1]), float(seg_fy[segment])
        corner = 0.5 * fy / k
        x, v, _ = motion_at(a_seg)
        spring = valve.spring_force(x - y[0], fy, k)
        new_mode = _sign(spring) if abs(spring) > fy else 0
        if mode is not None and new_mode != mode:
            events.append(Event(a_seg, mode, new_mode, "field_step", float(y[0])))
        mode = new_mode
        if a_seg >= b_seg:
            # a switch at the end time itself: the last instant has the new value (right-continuous)
            pieces.append((a_seg, b_seg, lambda _, state=y.copy(): state, mode, fy))
            continue
        t = a_seg
        guard = 0
        while t < b_seg:
            guard += 1
            if guard > 100000:
                raise RuntimeError("reference solver: too many mode changes")
            if mode == 0 and fy <= 0.0:
                x, v, _ = motion_at(t)
                # zero-width band: at d = 0 the extension moves with the piston (x1' = 0)
                direction = _sign(v) or _sign(x - y[0])
                if direction == 0:
                    direction = 1
                events.append(Event(t, 0, direction, "unlock", float(y[0])))
                mode = direction
                continue
            if mode == 0:
                x1_locked = y[0]

                def rhs(t_, state, x1_locked=x1_locked):
                    x_, v_, a_ = motion_at(t_)
                    return [0.0, (2.0 * k * (x_ - x1_locked) + m * a_) * v_, 0.0]

                def unlock_up(t_, state, x1_locked=x1_locked):
                    return motion_at(t_)[0] - x1_locked - corner

                def unlock_down(t_, state, x1_locked=x1_locked):
                    return -(motion_at(t_)[0] - x1_locked) - corner

                for event in (unlock_up, unlock_down):
                    event.terminal = True
                    event.direction = 1
                sol = solve_ivp(rhs, (t, b_seg), y, method=method, rtol=rtol, atol=atol, max_step=max_step,
                                events=(unlock_up, unlock_down), dense_output=True)
                n_steps += sol.t.size - 1
                if sol.status == -1:
                    raise RuntimeError(f"reference solver failed: {sol.message}")
                pieces.append((t, float(sol.t[-1]), sol.sol, 0, fy))
                y = sol.y[:, -1].copy()
                t = float(sol.t[-1])
                if sol.status == 1:
                    direction = 1 if sol.t_events[0].size else -1
                    events.append(Event(t, 0, direction, "unlock", float(y[0])))
                    mode = direction
            else:
                s = mode

                def rhs(t_, state, s=s, fy=fy):
                    x_, v_, a_ = motion_at(t_)
                    spring_ = valve.spring_force(x_ - state[0], fy, k)
                    v1 = inverse(spring_, fy)
                    return [v1, (spring_ + m * a_) * v_, spring_ * v1]

                def reversal(t_, state, s=s):
                    return s * (motion_at(t_)[0] - state[0]) - corner

                reversal.terminal = True
                reversal.direction = -1
                sol = solve_ivp(rhs, (t, b_seg), y, method=method, rtol=rtol, atol=atol, max_step=max_step,
                                events=(reversal,), dense_output=True)
                n_steps += sol.t.size - 1
                if sol.status == -1:
                    raise RuntimeError(f"reference solver failed: {sol.message}")
                pieces.append((t, float(sol.t[-1]), sol.sol, s, fy))
                y = sol.y[:, -1].copy()
                t = float(sol.t[-1])
                if sol.status == 1:
                    events.append(Event(t, s, 0, "flow_reversal", float(y[0])))
                    mode = 0
    elapsed = time.perf_counter() - started

    def piece_at(t):
        for piece in pieces:
            if piece[0] <= t < piece[1]:
                return piece
        for piece in reversed(pieces):
            if piece[0] <= t <= piece[1] + 1e-12:
                return piece
        return pieces[-1]

    out = np.zeros((job.sample_times.size, layout.N_OUT))
    for i, ts in enumerate(job.sample_times):
        t0, t1, dense, mode_i, fy = piece_at(ts)
        state = dense(min(max(ts, t0), t1))
        x, v, a = motion_at(ts)
        spring = valve.spring_force(x - state[0], fy, k)
        out[i] = [ts, x, v, a, state[0], inverse(spring, fy) if mode_i else 0.0, spring + m * a, fy, mode_i, state[1], state[2]]

    def state_at(t):
        t0, t1, dense, _, _ = piece_at(t)
        return dense(min(max(t, t0), t1))

    w0, w1 = state_at(job.window[0]), state_at(job.window[1])
    # at the very end use the last state (exact end of the last piece)
    if abs(job.window[1] - job.t_end) < 1e-12:
        w1 = y
    return wrap(job, "reference", out, events, codes.SUCCESS, codes.MESSAGES[codes.SUCCESS],
                 float(w1[1] - w0[1]), float(w1[2] - w0[2]), n_steps, elapsed,
                 float(np.max(np.abs(out[:, layout.OUT_FORCE]))), float("nan"), list(job.warnings))
