"""The phenomenological MR-damper models engineers fit today, integrated in numba (the "peers").

* Bouc-Wen (Spencer et al. 1997, their simple model):
  ``F = c0 v + k0 x + alpha z``,
  ``z' = -gamma |v| z |z|^(n-1) - beta v |z|^n + A v``.
* Spencer's modified Bouc-Wen (the same paper): an internal displacement ``y``,
  ``y' = (alpha z + c0 v + k0 (x - y)) / (c0 + c1)``,
  ``z' = -gamma |v - y'| z |z|^(n-1) - beta (v - y') |z|^n + A (v - y')``,
  ``F = c1 y' + k1 x``.

``alpha``, ``c0`` and ``c1`` are linear in the control ``u`` (``alpha = alpha_a + alpha_b u``
and so on), and ``u`` follows the command through the first-order filter
``u' = eta (command - u)`` (``eta <= 0``: no filter, ``u`` is the command).  The
displacement offset ``x0`` of the papers is a constant force, left to the load-cell offset
the fit eliminates per recording.

Between two samples the piston displacement and velocity are interpolated linearly and the
command is held (right-continuous).  The states ``(z, y, u)`` are advanced by classical RK4
on sub-steps sized from the states' own stiffness: the Bouc-Wen state is stiff near the
literature's parameter values (``h lambda`` about 4 at a 1 ms sample interval, beyond RK4's
stability boundary of 2.78), so each interval is cut into ``ceil(h lambda / SUBSTEP_RATE)``
pieces, with ``lambda`` bounded from the Jacobian of the rates at the interval's start.
"""

from __future__ import annotations

import math

from numba import njit

from hybridsim.kernels import layout
from hybridsim.kernels.jit import inline_kernel, kernel, loop_kernel

PEER_BOUC_WEN = 0
PEER_SPENCER = 1

# parameter vector layout (float64[N_PEER_PARAMETERS]); the Bouc-Wen model ignores c1 and k1
P_ALPHA_A = 0
P_ALPHA_B = 1
P_C0_A = 2
P_C0_B = 3
P_C1_A = 4
P_C1_B = 5
P_K0 = 6
P_K1 = 7
P_GAMMA = 8
P_BETA = 9
P_A = 10
P_N = 11
P_ETA = 12
N_PEER_PARAMETERS = 13

# statuses (the codes of hybridsim.kernels.layout, messages in hybridsim.simulation.status)
PEER_SUCCESS = layout.SUCCESS
PEER_NONFINITE = layout.NONFINITE
PEER_TOO_STIFF = layout.TOO_STIFF

#: Sub-step size in units of the inverse stiffness: h lambda <= 0.5 keeps RK4 well inside its
#: stability region (|h lambda| <= 2.78 on the negative real axis) and accurate.
SUBSTEP_RATE = 0.5
#: More sub-steps than this in one sample interval is reported as PEER_TOO_STIFF.
MAX_SUBSTEPS = 200000


@inline_kernel
def _power(magnitude, exponent):
    """``magnitude ** exponent`` for ``magnitude >= 0`` (exact and cheap for the usual n = 1, 2)."""
    if exponent == 2.0:
        return magnitude * magnitude
    if exponent == 1.0:
        return magnitude
    return magnitude**exponent


@inline_kernel
def _rates(model, z, y, u, x, v, command, parameters):
    """``(z', y', u')`` and the force at one instant."""
    alpha = parameters[P_ALPHA_A] + parameters[P_ALPHA_B] * u
    c0 = parameters[P_C0_A] + parameters[P_C0_B] * u
    n = parameters[P_N]
    eta = parameters[P_ETA]
    u_rate = eta * (command - u) if eta > 0.0 else 0.0
    if model == PEER_BOUC_WEN:
        relative = v
        y_rate = 0.0
    else:
        c1 = parameters[P_C1_A] + parameters[P_C1_B] * u
        y_rate = (alpha * z + c0 * v + parameters[P_K0] * (x - y)) / (c0 + c1)
        relative = v - y_rate
    magnitude = abs(z)
    z_rate = (-parameters[P_GAMMA] * abs(relative) * z * _power(magnitude, n - 1.0)
              - parameters[P_BETA] * relative * _power(magnitude, n) + parameters[P_A] * relative)
    if model == PEER_BOUC_WEN:
        force = c0 * v + parameters[P_K0] * x + alpha * z
    else:
        force = (parameters[P_C1_A] + parameters[P_C1_B] * u) * y_rate + parameters[P_K1] * x
    return z_rate, y_rate, u_rate, force


@inline_kernel
def _stiffness_bound(model, z, u, speed, parameters):
    """An upper estimate of the rates' Jacobian norm, 1/s (sizes the sub-steps)."""
    n = parameters[P_N]
    # |d z'/d z| <= n (gamma + |beta|) |z|^(n-1) |v| on either branch (beta may be negative)
    hysteretic = abs(parameters[P_GAMMA]) + abs(parameters[P_BETA])
    magnitude = abs(z)
    rate = n * hysteretic * _power(magnitude, n - 1.0) * speed
    if model == PEER_SPENCER:
        alpha = abs(parameters[P_ALPHA_A] + parameters[P_ALPHA_B] * u)
        damping = abs(parameters[P_C0_A] + parameters[P_C0_B] * u + parameters[P_C1_A] + parameters[P_C1_B] * u)
        # z drives y' through alpha / (c0 + c1), and y' feeds back into z' through the relative velocity
        rate += (abs(parameters[P_A]) + hysteretic * _power(magnitude, n)) * alpha / damping
        rate += abs(parameters[P_K0]) / damping
    if parameters[P_ETA] > 0.0:
        rate += parameters[P_ETA]
    return rate


@loop_kernel
def run_peer(model, t, x, v, command, parameters, force_out):
    """Integrate a peer model over a recording's samples; the force at every sample.

    Parameters
    ----------
    model : int
        PEER_BOUC_WEN or PEER_SPENCER.
    t, x, v, command : float64[n]
        Sample times (s), piston displacement (m) and velocity (m/s), and the control
        command (the recording's control unit) at each sample.
    parameters : float64[N_PEER_PARAMETERS]
        The P_* layout, SI units (N/m, N s/m, 1/m^n, 1/s).
    force_out : float64[n]
        Filled with the model force, N.

    Returns
    -------
    status : int
        PEER_SUCCESS, PEER_NONFINITE or PEER_TOO_STIFF.
    substeps : int
        Sub-steps taken in all.
    """
    n_samples = t.shape[0]
    filtered = parameters[P_ETA] > 0.0
    z = 0.0
    y = x[0]
    u = command[0]
    substeps = 0
    _, _, _, force = _rates(model, z, y, u, x[0], v[0], command[0], parameters)
    force_out[0] = force
    for k in range(n_samples - 1):
        interval = t[k + 1] - t[k]
        speed = max(abs(v[k]), abs(v[k + 1]))
        bound = _stiffness_bound(model, z, u, speed, parameters)
        # z is bounded by (A / (gamma + beta))^(1/n) once it saturates: use that bound too, since z
        # can grow towards it within the interval
        hysteretic = parameters[P_GAMMA] + parameters[P_BETA]
        if hysteretic > 0.0:
            ceiling = _power(abs(parameters[P_A]) / hysteretic, 1.0 / parameters[P_N])
            bound = max(bound, _stiffness_bound(model, ceiling, u, speed, parameters))
        wanted = interval * bound / SUBSTEP_RATE
        if not wanted <= MAX_SUBSTEPS:  # compared as a float: an int of a huge (or NaN) count overflows
            return PEER_TOO_STIFF, substeps
        pieces = max(int(math.ceil(wanted)), 1)
        h = interval / pieces
        slope_x = (x[k + 1] - x[k]) / interval
        slope_v = (v[k + 1] - v[k]) / interval
        held = command[k]
        if not filtered:
            u = held
        for piece in range(pieces):
            s0 = piece * h
            s1 = s0 + 0.5 * h
            s2 = s0 + h
            x0 = x[k] + slope_x * s0
            v0 = v[k] + slope_v * s0
            x1 = x[k] + slope_x * s1
            v1 = v[k] + slope_v * s1
            x2 = x[k] + slope_x * s2
            v2 = v[k] + slope_v * s2
            kz1, ky1, ku1, _ = _rates(model, z, y, u, x0, v0, held, parameters)
            kz2, ky2, ku2, _ = _rates(model, z + 0.5 * h * kz1, y + 0.5 * h * ky1, u + 0.5 * h * ku1, x1, v1, held, parameters)
            kz3, ky3, ku3, _ = _rates(model, z + 0.5 * h * kz2, y + 0.5 * h * ky2, u + 0.5 * h * ku2, x1, v1, held, parameters)
            kz4, ky4, ku4, _ = _rates(model, z + h * kz3, y + h * ky3, u + h * ku3, x2, v2, held, parameters)
            z += h * (kz1 + 2.0 * kz2 + 2.0 * kz3 + kz4) / 6.0
            y += h * (ky1 + 2.0 * ky2 + 2.0 * ky3 + ky4) / 6.0
            u += h * (ku1 + 2.0 * ku2 + 2.0 * ku3 + ku4) / 6.0
        substeps += pieces
        # the command is right-continuous: the sample at a switch already carries the new command
        if not filtered:
            u = command[k + 1]
        _, _, _, force = _rates(model, z, y, u, x[k + 1], v[k + 1], command[k + 1], parameters)
        if not (math.isfinite(force) and abs(z) < 1e30 and abs(y) < 1e30):
            return PEER_NONFINITE, substeps
        force_out[k + 1] = force
    return PEER_SUCCESS, substeps


@njit(cache=True, nogil=True, error_model="numpy")
def run_peer_batch(first_task, end_task, model, t, x, v, command, starts, vectors, force_out, status):
    """:func:`run_peer` for the pairs ``first_task <= task < end_task`` of a parameter vector and a recording.

    A fit's finite-difference Jacobian is one vector per free parameter on every recording: the
    Python layer (:func:`hybridsim.simulation.threads.run_in_ranges`) runs ranges of those pairs on
    all threads at once (the GIL released).  Each pair is the serial kernel on its own slice, so
    every force is bit-identical to a single run.

    Parameters
    ----------
    first_task, end_task : int
        Task ``vector * n_recordings + recording``; only those tasks' outputs are written.
    model : int
    t, x, v, command : float64[n_total]
        The recordings' samples, concatenated.
    starts : int64[n_recordings + 1]
        Recording ``r`` is ``[starts[r], starts[r + 1])``.
    vectors : float64[n_vectors, N_PEER_PARAMETERS]
    force_out : float64[n_vectors, n_total]
        Filled with each vector's forces.
    status : int64[n_vectors, n_recordings]
        Each run's status.
    """
    n_recordings = starts.shape[0] - 1
    for task in range(first_task, end_task):
        vector = task // n_recordings
        recording = task % n_recordings
        first, last = starts[recording], starts[recording + 1]
        code, _ = run_peer(model, t[first:last], x[first:last], v[first:last], command[first:last], vectors[vector],
                           force_out[vector, first:last])
        status[vector, recording] = code
