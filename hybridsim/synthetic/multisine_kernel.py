"""The true damper driven by a multisine displacement: fixed-step RK4 on the massless seed model (numba).

The physics is the generator's own (:mod:`hybridsim.synthetic.truth_kernel`: the
bilinear two-column spring and the Buckingham-Reiner inverse of the Bingham slit,
reused from there), with the yield force following its command through a
slew-limited first-order lag, ``F_y' = clip((F_cmd - F_y) / tau, -S, S)``.  Only
the motion differs: the rod moves as a sum of sines (band-limited white noise),
``x(t) = sum_k A_k sin(omega_k t + phi_k)``, evaluated by rotating each
component's phasor by half a step (two complex products per component and step
instead of a sine and a cosine at every RK4 stage).  It shares no code with the
package's kernels or effect catalogue.

The kernel never raises; it returns ``truth_kernel.STATUS_*``.
"""

from __future__ import annotations

import math

from numba import njit

from hybridsim.synthetic.truth_kernel import P_STIFFNESS, STATUS_NONFINITE, STATUS_OK, damper_inverse, spring_force

_jit = njit(cache=True, error_model="numpy")

# state: damper displacement x1 (m), lagged yield force F_y (N)
S_X1 = 0
S_YIELD = 1

# per-step constants (``constants`` array)
C_DAMPING = 0          # c, N s/m
C_LAG_TIME = 1         # tau, s (0: the yield force follows its command at once)
C_LAG_SLEW = 2         # S, N/s
N_CONSTANTS = 3


@_jit
def _motion(amplitudes, omegas, sines, cosines):
    """Rod displacement (m), velocity (m/s) from each component's current phasor."""
    x = 0.0
    v = 0.0
    for k in range(amplitudes.size):
        x += amplitudes[k] * sines[k]
        v += amplitudes[k] * omegas[k] * cosines[k]
    return x, v


@_jit
def _rotate(sines, cosines, rotation_sin, rotation_cos):
    """Advance every phasor by its half-step angle."""
    for k in range(sines.size):
        s = sines[k]
        c = cosines[k]
        sines[k] = s * rotation_cos[k] + c * rotation_sin[k]
        cosines[k] = c * rotation_cos[k] - s * rotation_sin[k]


@_jit
def _slopes(x, x1, yield_force, command, spring, constants, derivative):
    """Fill ``derivative`` (x1', F_y'); return the spring force, N."""
    effective = yield_force if constants[C_LAG_TIME] > 0.0 else command
    if effective < 0.0:
        effective = 0.0
    force = spring_force(x - x1, effective, spring)
    derivative[S_X1] = damper_inverse(force, effective, constants[C_DAMPING], 0.0, 1.0)
    if constants[C_LAG_TIME] > 0.0:
        rate = (command - yield_force) / constants[C_LAG_TIME]
        derivative[S_YIELD] = min(max(rate, -constants[C_LAG_SLEW]), constants[C_LAG_SLEW])
    else:
        derivative[S_YIELD] = 0.0
    return force


@_jit
def run_multisine_truth(sample_times, yield_commands, amplitudes, omegas, phases, spring, constants, substeps,
                        state, out_force, out_x, out_yield, work):
    """Integrate from the first sample to the last by RK4, ``substeps`` equal steps per sample interval.

    Parameters
    ----------
    sample_times : ndarray, shape (n,)
        Uniform sample times, s.
    yield_commands : ndarray, shape (n,)
        Commanded yield force held from each sample to the next, N (switches on the sample clock).
    amplitudes, omegas, phases : ndarray, shape (K,)
        The motion's components: m, rad/s, rad.
    spring : ndarray, shape (truth_kernel.N_PARAMS,)
        The spring's parameters in the truth kernel's slots (``P_STIFFNESS``; no gas).
    constants : ndarray, shape (N_CONSTANTS,)
    substeps : int
    state : ndarray, shape (2,)
        (x1, F_y) at the first sample; overwritten with the final state.
    out_force, out_x, out_yield : ndarray, shape (n,)
        Filled with the spring force (N), the rod displacement (m) and the yield force (N) at the samples.
    work : ndarray, shape (10, K)
        Scratch: phasors, half-step rotations, stage slopes and the trial state (nothing allocated in the loop).

    Returns
    -------
    int
        ``STATUS_OK`` or ``STATUS_NONFINITE``.
    """
    n = sample_times.size
    sines = work[0]
    cosines = work[1]
    rotation_sin = work[2]
    rotation_cos = work[3]
    slopes = work[4:8, :2]
    trial = work[8, :2]
    h = (sample_times[n - 1] - sample_times[0]) / (n - 1) / substeps if n > 1 else 0.0
    for k in range(amplitudes.size):
        rotation_sin[k] = math.sin(0.5 * omegas[k] * h)
        rotation_cos[k] = math.cos(0.5 * omegas[k] * h)
    for i in range(n):
        for k in range(amplitudes.size):  # re-anchored at every sample: no drift of the recurrence
            angle = omegas[k] * sample_times[i] + phases[k]
            sines[k] = math.sin(angle)
            cosines[k] = math.cos(angle)
        x, _ = _motion(amplitudes, omegas, sines, cosines)
        command = yield_commands[i]
        out_force[i] = _slopes(x, state[S_X1], state[S_YIELD], command, spring, constants, slopes[0])
        out_x[i] = x
        out_yield[i] = state[S_YIELD] if constants[C_LAG_TIME] > 0.0 else command
        if not (math.isfinite(out_force[i]) and math.isfinite(state[S_X1])):
            return STATUS_NONFINITE
        if i == n - 1:
            break
        for _ in range(substeps):
            _slopes(x, state[S_X1], state[S_YIELD], command, spring, constants, slopes[0])
            _rotate(sines, cosines, rotation_sin, rotation_cos)
            x_half, _ = _motion(amplitudes, omegas, sines, cosines)
            for stage in range(1, 4):
                fraction = 0.5 if stage < 3 else 1.0
                if stage == 3:
                    _rotate(sines, cosines, rotation_sin, rotation_cos)
                    x_stage, _ = _motion(amplitudes, omegas, sines, cosines)
                else:
                    x_stage = x_half
                for m in range(2):
                    trial[m] = state[m] + fraction * h * slopes[stage - 1, m]
                _slopes(x_stage, trial[S_X1], trial[S_YIELD], command, spring, constants, slopes[stage])
            for m in range(2):
                state[m] += h / 6.0 * (slopes[0, m] + 2.0 * slopes[1, m] + 2.0 * slopes[2, m] + slopes[3, m])
            x = x_stage
    return STATUS_OK


__all__ = ["run_multisine_truth", "N_CONSTANTS", "C_DAMPING", "C_LAG_TIME", "C_LAG_SLEW", "P_STIFFNESS"]
