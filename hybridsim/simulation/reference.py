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
damper's dissipation.  The pieces' dense outputs are joined into one SciPy
``OdeSolution``, which gives the state at the sample times and the window ends.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hybridsim.kernels import layout
from hybridsim.kernels import valve as valve
from hybridsim.kernels.motion import motion_state
from hybridsim.simulation import status as codes
from hybridsim.simulation.result import Event, wrap

#: Absolute tolerances of the state [x1 (m), W (J), D (J)].
ATOL = np.array([1e-15, 1e-10, 1e-10])
#: Mode changes allowed before the reference gives up.
MAX_PIECES = 100000


def _sign(value):
    return 1 if value > 0 else (-1 if value < 0 else 0)


def _motion_function(motion):
    """``t -> (x, v, a)`` of the prescribed motion (m, m/s, m/s^2)."""
    if hasattr(motion, "amplitude_m"):
        amplitude, omega = motion.amplitude_m, 2.0 * math.pi * motion.frequency_Hz
        phase0, offset = motion.phase_rad, motion.offset_m

        def motion_at(t):
            s_, c_ = math.sin(omega * t + phase0), math.cos(omega * t + phase0)
            return offset + amplitude * s_, amplitude * omega * c_, -amplitude * omega * omega * s_

        return motion_at
    arguments = motion.kernel_arguments()
    return lambda t: motion_state(float(t), *arguments)


class _Model:
    """Right-hand sides and events of one mode at one yield force (SciPy callables)."""

    def __init__(self, damper, motion_at):
        self.k, self.c, self.m = damper.stiffness_N_m, damper.damping_N_s_m, damper.mass_kg
        self.loss, self.speed_c = damper.hedstrom_loss, damper.hedstrom_transition_speed_m_s
        self.motion_at = motion_at

    def inverse(self, force, fy):
        if self.loss > 0.0:
            return valve.damper_velocity_newton(force, fy, self.c, self.loss, self.speed_c)
        return valve.damper_velocity_exact(force, fy, self.c)

    def locked(self, x1_locked, corner):
        """(rhs, events) while locked at ``x1_locked``: unlock upwards or downwards."""
        k, m, motion_at = self.k, self.m, self.motion_at

        def rhs(t_, state):
            x_, v_, a_ = motion_at(t_)
            return [0.0, (2.0 * k * (x_ - x1_locked) + m * a_) * v_, 0.0]

        def unlock_up(t_, state):
            return motion_at(t_)[0] - x1_locked - corner

        def unlock_down(t_, state):
            return -(motion_at(t_)[0] - x1_locked) - corner

        for event in (unlock_up, unlock_down):
            event.terminal = True
            event.direction = 1
        return rhs, (unlock_up, unlock_down)

    def flowing(self, direction, fy, corner):
        """(rhs, events) while flowing in ``direction``: flow reversal."""
        k, m, motion_at, inverse = self.k, self.m, self.motion_at, self.inverse

        def rhs(t_, state):
            x_, v_, a_ = motion_at(t_)
            spring_ = valve.spring_force(x_ - state[0], fy, k)
            v1 = inverse(spring_, fy)
            return [v1, (spring_ + m * a_) * v_, spring_ * v1]

        def reversal(t_, state):
            return direction * (motion_at(t_)[0] - state[0]) - corner

        reversal.terminal = True
        reversal.direction = -1
        return rhs, (reversal,)


def run_reference(job, *, rtol=1e-11, method="DOP853"):
    """Integrate a prepared job (:func:`hybridsim.simulation.job.prepare`) with SciPy.

    Returns
    -------
    SimulationResult
        ``method="reference"``; ``steps`` counts SciPy's accepted steps.
    """
    # imported here, not with the package: scipy.integrate costs ~0.5 s, and only the reference needs it
    from scipy.integrate import OdeSolution, solve_ivp

    motion_at = _motion_function(job.motion)
    model = _Model(job.damper, motion_at)
    k = model.k
    period = job.motion.period_s or max((job.t_end - job.t_start) / 50.0, 1e-3)
    max_step = period / 200.0
    # field segments: [start, switch_1, ..., end]
    field_stops = job.stop_code & layout.STOP_FIELD != 0
    seg_times = np.concatenate([[job.t_start], job.stop_t[field_stops], [job.t_end]])
    seg_fy = np.concatenate([[job.yield_force_initial], job.stop_yield_force[field_stops]])

    starts, modes, yield_forces = [], [], []  # per piece (mode and F_y fixed in each)
    ts, interpolants = [np.array([job.t_start])], []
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
            starts.append(a_seg), modes.append(mode), yield_forces.append(fy)
            continue
        t = a_seg
        while t < b_seg:
            if len(starts) > MAX_PIECES:
                raise RuntimeError("reference solver: too many mode changes")
            if mode == 0 and fy <= 0.0:
                x, v, _ = motion_at(t)
                # zero-width band: at d = 0 the extension moves with the piston (x1' = 0)
                direction = _sign(v) or _sign(x - y[0]) or 1
                events.append(Event(t, 0, direction, "unlock", float(y[0])))
                mode = direction
                continue
            rhs, piece_events = model.locked(y[0], corner) if mode == 0 else model.flowing(mode, fy, corner)
            sol = solve_ivp(rhs, (t, b_seg), y, method=method, rtol=rtol, atol=ATOL, max_step=max_step,
                            events=piece_events, dense_output=True)
            if sol.status == -1:
                raise RuntimeError(f"reference solver failed: {sol.message}")
            n_steps += sol.t.size - 1
            starts.append(t), modes.append(mode), yield_forces.append(fy)
            ts.append(sol.sol.ts[1:])
            interpolants.extend(sol.sol.interpolants)
            y = sol.y[:, -1].copy()
            t = float(sol.t[-1])
            if sol.status == 1 and mode == 0:
                direction = 1 if sol.t_events[0].size else -1
                events.append(Event(t, 0, direction, "unlock", float(y[0])))
                mode = direction
            elif sol.status == 1:
                events.append(Event(t, mode, 0, "flow_reversal", float(y[0])))
                mode = 0
    elapsed = time.perf_counter() - started
    solution = OdeSolution(np.concatenate(ts), interpolants)
    out = _samples(job, model, solution, np.array(starts), np.array(modes), np.array(yield_forces))
    w0, w1 = solution(job.window[0]), solution(job.window[1])
    if abs(job.window[1] - job.t_end) < 1e-12:
        w1 = y  # at the very end, the last state itself
    return wrap(job, "reference", out, events, codes.SUCCESS, codes.MESSAGES[codes.SUCCESS],
                float(w1[1] - w0[1]), float(w1[2] - w0[2]), n_steps, elapsed,
                float(np.max(np.abs(out[:, layout.OUT_FORCE]))), float("nan"), list(job.warnings))


def _samples(job, model, solution, starts, modes, yield_forces):
    """The ``layout.OUT_*`` channels at the job's sample times (the piece of a boundary: the later)."""
    times = job.sample_times
    piece = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, starts.size - 1)
    state = solution(np.clip(times, job.t_start, solution.t_max))
    out = np.zeros((times.size, layout.N_OUT))
    for i, ts in enumerate(times):
        x, v, a = model.motion_at(ts)
        fy = yield_forces[piece[i]]
        spring = valve.spring_force(x - state[0, i], fy, model.k)
        velocity = model.inverse(spring, fy) if modes[piece[i]] else 0.0
        out[i] = [ts, x, v, a, state[0, i], velocity, spring + model.m * a, fy, modes[piece[i]], state[1, i], state[2, i]]
    return out
