"""The synthetic generator's own physics: fixed-step RK4 on the massless seed model in inverse form (numba).

This module is the "true damper" of :mod:`hybridsim.synthetic.truth`.  It shares
no code with the package's kernels, effect catalogue or valve functions on
purpose: a bug shared by the generator and the diagnosis would cancel out and
the proof would prove nothing.  (For the same reason it does not use the
package's jit decorator module; the options below are the same.)

The model (docs/design.md sections 2-3), with the concealed effects as runtime
parameters (``P_*`` slots; a zero size switches an effect off):

    x1' = chi^-1(kappa(x_p - x1; F_y); F_y, c)

* ``x_p`` the piston, equal to the prescribed rod motion ``x`` or, with free
  play of total gap ``g``, its play operator (the piston stays while
  ``|x - x_p| < g / 2``, then follows).  Between two breakpoints the rod moves
  monotonically (the Python layer puts a breakpoint at every rod reversal), and
  there the play operator is exact: ``x_p(t) = clip(x_p(t0), x - g/2, x + g/2)``.
* ``kappa`` the bilinear spring ``2 k d`` for ``|d| <= F_y / (2 k)``, else
  ``k d + sign(d) F_y / 2``; with entrained air each fluid column's extension
  under force ``f`` is the liquid's plus an exactly polytropic gas's,
  ``e(f) = f (1 - phi) / k + phi V_c / A (1 - (p0 / (p0 + f / A))^(1/n))``,
  and the same two-column structure gives ``|d| = e(|F| / 2)`` while both
  columns carry load and ``|d| = e(|F| - F_y / 2)`` beyond; ``e`` is inverted
  by a safeguarded Newton iteration.
* ``chi^-1`` the Buckingham-Reiner inverse of the ideal Bingham slit,
  ``u = sign(F) (|F| / c) (1 - 2 s)^2 (1 + s)``, ``s = F_y / (2 |F|)``, zero for
  ``|F| <= F_y``; with the exponential flow-yield loss
  ``F_y,eff(u) = F_y (1 - d (1 - exp(-|u| / u_c)))`` it is implicit, and the
  forward cubic ``F^3 - (c |u| + 1.5 F_y,eff) F^2 + 0.5 F_y,eff^3 = 0`` (linear
  in ``c |u|`` for a given ``F_y,eff``) is solved for ``|u|`` by safeguarded
  Newton iteration on the bracket ``[0, |F| / c]``.
* field lag with a slew-rate limit: ``F_y' = clip((F_cmd - F_y) / tau, -S, S)``.
* fluid mass split in two (``P_SPLIT_MASS > 0``): the port mass moves with the
  piston (it is the base's ``m``); a valve mass ``m_v`` at ``y`` is joined to the
  piston by a linear compliance ``k_j`` with a small loss ``c_j`` and drives the
  column spring: ``m_v y'' = k_j (x_p - y) + c_j (v_p - y') - kappa(y - x1)``,
  and the spring's stretch is ``y - x1`` instead of ``x_p - x1``.  The rod then
  carries the joint force ``k_j (x_p - y) + c_j (v_p - y')`` (``O_JOINT``).
* two-node thermal path: ``C_f theta_f' = P - G_fh (theta_f - theta_h)``,
  ``C_h theta_h' = G_fh (theta_f - theta_h) - G_ha theta_h``,
  ``c = c0 exp(-b theta_f)``, ``P = kappa x1'`` the damper's dissipation.

Friction forces and the channel delay act on the output only (the piston
motion is prescribed), so the Python layer adds them.

The kernel never raises; it returns a status (``STATUS_*``).
"""

from __future__ import annotations

import math

from numba import njit

_jit = njit(cache=True, error_model="numpy")
_inline = njit(cache=True, error_model="numpy", inline="always")

# --- parameter slots ------------------------------------------------------------------------------
P_AMPLITUDE = 0        # rod motion x = X sin(omega t + phase) + offset: X, m
P_OMEGA = 1            # rad/s
P_PHASE = 2            # rad
P_OFFSET = 3           # m
P_DAMPING = 4          # c0, N s/m
P_STIFFNESS = 5        # k, N/m (one fluid column)
P_MASS = 6             # m, kg (fluid lumped at the piston head)
P_GAP = 7              # free play, total gap g, m (0: rigid linkage)
P_LAG_TIME = 8         # tau, s (0: no lag)
P_LAG_SLEW = 9         # S, N/s
P_AIR_FRACTION = 10    # phi, 1 (0: no gas)
P_AIR_EXPONENT = 11    # n, 1
P_AIR_PRESSURE = 12    # p0 (absolute), Pa
P_AIR_AREA = 13        # A, m^2
P_AIR_COLUMN = 14      # V_c, m^3
P_THERMAL_COEFF = 15   # b, 1/K (0: no heating)
P_FLUID_CAPACITY = 16  # C_f, J/K
P_HOUSING_CAPACITY = 17  # C_h, J/K
P_FLUID_HOUSING = 18   # G_fh, W/K
P_HOUSING_AMBIENT = 19  # G_ha, W/K
P_LOSS_FRACTION = 20   # d, 1 (0: ideal Bingham)
P_LOSS_SPEED = 21      # u_c, m/s
P_SPLIT_MASS = 22      # m_v, kg (0: the fluid mass all at the piston head)
P_SPLIT_STIFFNESS = 23  # k_j, N/m
P_SPLIT_DAMPING = 24   # c_j, N s/m
N_PARAMS = 25

# --- state -----------------------------------------------------------------------------------------
S_X1 = 0               # damper displacement, m
S_YIELD = 1            # lagged yield force, N (only integrated with a lag)
S_FLUID_TEMP = 2       # fluid temperature rise, K
S_HOUSING_TEMP = 3     # housing temperature rise, K
S_VALVE_POS = 4        # valve mass position y, m (only integrated with a split mass)
S_VALVE_VEL = 5        # valve mass velocity y', m/s
N_STATE = 6

# --- outputs per breakpoint ------------------------------------------------------------------------
O_X = 0
O_V = 1
O_A = 2
O_XP = 3
O_VP = 4
O_AP = 5
O_X1 = 6
O_V1 = 7
O_SPRING = 8
O_YIELD = 9
O_FLUID_TEMP = 10
O_HOUSING_TEMP = 11
O_DAMPING = 12
O_JOINT = 13           # force the rod carries into the fluid: the spring's, or the split mass's joint force
N_OUT = 14

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_SOLVE_FAILED = 2

MAX_ITERATIONS = 100


# --- the valve ---------------------------------------------------------------------------------------


@_inline
def bingham_inverse(force, yield_force, damping):
    """Buckingham-Reiner explicit inverse of the ideal Bingham slit: damper velocity (m/s) at ``force`` (N)."""
    magnitude = abs(force)
    if magnitude <= yield_force:
        return 0.0
    s = yield_force / (2.0 * magnitude)
    speed = magnitude / damping * (1.0 - 2.0 * s) ** 2 * (1.0 + s)
    return speed if force > 0.0 else -speed


@_inline
def effective_yield(speed, yield_force, loss_fraction, loss_speed):
    """Yield force after flow-induced loss at damper speed ``speed >= 0`` (N)."""
    return yield_force * (1.0 - loss_fraction * (1.0 - math.exp(-speed / loss_speed)))


@_jit
def cubic_residual(force, speed, yield_force, damping, loss_fraction, loss_speed):
    """``F^3 - (c u + 1.5 F_ye) F^2 + 0.5 F_ye^3`` at ``F >= 0``, ``u >= 0`` (N^3): zero on chi."""
    yield_effective = effective_yield(speed, yield_force, loss_fraction, loss_speed) if loss_fraction > 0.0 else yield_force
    return force**3 - (damping * speed + 1.5 * yield_effective) * force**2 + 0.5 * yield_effective**3


@_jit
def lossy_inverse(force, yield_force, damping, loss_fraction, loss_speed):
    """chi^-1 with the exponential flow-yield loss: damper velocity (m/s); NaN if the solve fails.

    For a given ``F_ye`` the cubic is linear in ``c u``:
    ``c u = F - 1.5 F_ye + 0.5 F_ye^3 / F^2 =: G(u)``, so the root of
    ``h(u) = c u - G(u)`` is wanted.  ``h(0) = -(F - F_y)^2 (F + F_y / 2) / F^2 < 0``
    and ``G <= F`` gives ``h(F / c) >= 0``: a bracket.  With chi increasing
    (checked in the Python layer) the root is unique.
    """
    magnitude = abs(force)
    if magnitude <= yield_force:
        return 0.0
    low = 0.0
    high = magnitude / damping
    # start at the ideal-Bingham speed: the loss only lowers the yield, so this is below the root
    speed = bingham_inverse(magnitude, yield_force, damping)
    inverse_square = 1.0 / (magnitude * magnitude)
    for _ in range(MAX_ITERATIONS):
        decay = math.exp(-speed / loss_speed)
        yield_effective = yield_force * (1.0 - loss_fraction * (1.0 - decay))
        g = magnitude - 1.5 * yield_effective + 0.5 * yield_effective**3 * inverse_square
        h = damping * speed - g
        if h > 0.0:
            high = speed
        else:
            low = speed
        slope_yield = -yield_force * loss_fraction * decay / loss_speed
        slope = damping - (-1.5 + 1.5 * yield_effective**2 * inverse_square) * slope_yield
        step = h / slope
        candidate = speed - step
        if not (low < candidate < high):
            candidate = 0.5 * (low + high)
        converged = abs(candidate - speed) <= 1e-15 * (1.0 + speed) or high - low <= 1e-15 * (1.0 + speed)
        speed = candidate
        if converged:
            return speed if force > 0.0 else -speed
    return math.nan


@_inline
def damper_inverse(force, yield_force, damping, loss_fraction, loss_speed):
    if loss_fraction > 0.0:
        return lossy_inverse(force, yield_force, damping, loss_fraction, loss_speed)
    return bingham_inverse(force, yield_force, damping)


@_jit
def damper_forward(speed, yield_force, damping, loss_fraction, loss_speed):
    """chi(u): the largest root of the forward cubic (N), by safeguarded Newton on ``[F_ye, c|u| + 1.5 F_ye]``.

    For tests and the monotonicity check only (the integrator uses the inverse).
    """
    magnitude = abs(speed)
    yield_effective = effective_yield(magnitude, yield_force, loss_fraction, loss_speed) if loss_fraction > 0.0 else yield_force
    linear = damping * magnitude + 1.5 * yield_effective
    low = yield_effective
    high = linear
    force = high
    for _ in range(MAX_ITERATIONS):
        residual = force**3 - linear * force**2 + 0.5 * yield_effective**3
        if residual > 0.0:
            high = force
        else:
            low = force
        slope = 3.0 * force**2 - 2.0 * linear * force
        candidate = force - residual / slope if slope > 0.0 else 0.5 * (low + high)
        if not (low <= candidate <= high):
            candidate = 0.5 * (low + high)
        converged = abs(candidate - force) <= 1e-15 * force or high - low <= 1e-15 * force
        force = candidate
        if converged:
            break
    return force if speed >= 0.0 else -force


# --- the spring ----------------------------------------------------------------------------------


@_inline
def column_extension(force, params):
    """Extension (m) of one fluid column carrying ``force >= 0`` (N), liquid plus polytropic gas."""
    fraction = params[P_AIR_FRACTION]
    area = params[P_AIR_AREA]
    pressure = params[P_AIR_PRESSURE]
    # 1 - (p0 / (p0 + f / A))^(1/n), without the cancellation at small f (Newton needs clean residuals there)
    gas = params[P_AIR_COLUMN] / area * -math.expm1(-math.log1p(force / (area * pressure)) / params[P_AIR_EXPONENT])
    return force * (1.0 - fraction) / params[P_STIFFNESS] + fraction * gas


@_inline
def column_extension_slope(force, params):
    """d(extension)/d(force) of one column, m/N."""
    fraction = params[P_AIR_FRACTION]
    area = params[P_AIR_AREA]
    pressure = params[P_AIR_PRESSURE]
    exponent = params[P_AIR_EXPONENT]
    absolute = pressure + force / area
    gas = params[P_AIR_COLUMN] / (exponent * area * area) * (pressure / absolute) ** (1.0 / exponent) / absolute
    return (1.0 - fraction) / params[P_STIFFNESS] + fraction * gas


@_jit
def column_force(extension, params):
    """Force (N) that stretches one column by ``extension >= 0`` (m): e^-1 by safeguarded Newton.

    ``e`` is increasing and concave, so Newton from below stays below the root;
    the bracket ``[0, k e / (1 - phi)]`` (the gas only adds extension) catches
    any step that leaves it.  NaN if it fails.
    """
    if extension <= 0.0:
        return 0.0
    low = 0.0
    high = params[P_STIFFNESS] * extension / (1.0 - params[P_AIR_FRACTION])
    force = 0.0
    for _ in range(MAX_ITERATIONS):
        residual = column_extension(force, params) - extension
        if residual > 0.0:
            high = force
        else:
            low = force
        candidate = force - residual / column_extension_slope(force, params)
        if not (low <= candidate <= high):
            candidate = 0.5 * (low + high)
        converged = abs(candidate - force) <= 1e-14 * force or high - low <= 1e-14 * force
        force = candidate
        if converged:
            return force
    # rounding can keep the last digits moving: accept what rounding allows, fail on anything worse
    if abs(column_extension(force, params) - extension) <= 1e-13 * extension:
        return force
    return math.nan


@_jit
def spring_force(stretch, yield_force, params):
    """kappa(d): the bilinear two-column spring (N), with entrained air when ``P_AIR_FRACTION > 0``."""
    magnitude = abs(stretch)
    if params[P_AIR_FRACTION] <= 0.0:
        stiffness = params[P_STIFFNESS]
        if magnitude <= yield_force / (2.0 * stiffness):
            force = 2.0 * stiffness * magnitude
        else:
            force = stiffness * magnitude + 0.5 * yield_force
    else:
        if magnitude <= column_extension(0.5 * yield_force, params):
            force = 2.0 * column_force(magnitude, params)
        else:
            force = 0.5 * yield_force + column_force(magnitude, params)
    return force if stretch >= 0.0 else -force


# --- motion ---------------------------------------------------------------------------------------


@_inline
def rod_motion(t, params):
    """Rod displacement (m), velocity (m/s), acceleration (m/s^2) of the prescribed sine."""
    amplitude = params[P_AMPLITUDE]
    omega = params[P_OMEGA]
    angle = omega * t + params[P_PHASE]
    sine = math.sin(angle)
    return params[P_OFFSET] + amplitude * sine, amplitude * omega * math.cos(angle), -amplitude * omega * omega * sine


@_inline
def piston_position(x, anchor, gap):
    """Play operator over a stretch where the rod moves monotonically from the anchor's time on."""
    if gap <= 0.0:
        return x
    return min(max(anchor, x - 0.5 * gap), x + 0.5 * gap)


# --- right-hand side and the integrator --------------------------------------------------------------


@_inline
def joint_force(t, state, params):
    """Force (N) of the compliance joining the piston to the valve mass (no free play with a split mass)."""
    x, v, _ = rod_motion(t, params)
    return params[P_SPLIT_STIFFNESS] * (x - state[S_VALVE_POS]) + params[P_SPLIT_DAMPING] * (v - state[S_VALVE_VEL])


@_jit
def right_hand_side(t, state, anchor, yield_command, params, derivative):
    """Fill ``derivative`` at ``(t, state)``; return (spring force N, damper velocity m/s, damping N s/m)."""
    x, _, _ = rod_motion(t, params)
    xp = piston_position(x, anchor, params[P_GAP])
    split = params[P_SPLIT_MASS] > 0.0
    if split:
        xp = state[S_VALVE_POS]  # the spring is driven by the valve mass, not the piston
    lagged = params[P_LAG_TIME] > 0.0
    yield_force = state[S_YIELD] if lagged else yield_command
    if yield_force < 0.0:
        yield_force = 0.0
    damping = params[P_DAMPING]
    if params[P_THERMAL_COEFF] > 0.0:
        damping = damping * math.exp(-params[P_THERMAL_COEFF] * state[S_FLUID_TEMP])
    force = spring_force(xp - state[S_X1], yield_force, params)
    speed = damper_inverse(force, yield_force, damping, params[P_LOSS_FRACTION], params[P_LOSS_SPEED])
    derivative[S_X1] = speed
    if lagged:
        rate = (yield_command - state[S_YIELD]) / params[P_LAG_TIME]
        slew = params[P_LAG_SLEW]
        derivative[S_YIELD] = min(max(rate, -slew), slew)
    else:
        derivative[S_YIELD] = 0.0
    if params[P_THERMAL_COEFF] > 0.0:
        exchange = params[P_FLUID_HOUSING] * (state[S_FLUID_TEMP] - state[S_HOUSING_TEMP])
        derivative[S_FLUID_TEMP] = (force * speed - exchange) / params[P_FLUID_CAPACITY]
        derivative[S_HOUSING_TEMP] = (exchange - params[P_HOUSING_AMBIENT] * state[S_HOUSING_TEMP]) / params[P_HOUSING_CAPACITY]
    else:
        derivative[S_FLUID_TEMP] = 0.0
        derivative[S_HOUSING_TEMP] = 0.0
    if split:
        derivative[S_VALVE_POS] = state[S_VALVE_VEL]
        derivative[S_VALVE_VEL] = (joint_force(t, state, params) - force) / params[P_SPLIT_MASS]
    else:
        derivative[S_VALVE_POS] = 0.0
        derivative[S_VALVE_VEL] = 0.0
    return force, speed, damping


@_jit
def _record(row, t, state, anchor, yield_command, params, scratch, out):
    """Write the outputs at a breakpoint (right-continuous: the interval starting here supplies the field)."""
    x, v, a = rod_motion(t, params)
    gap = params[P_GAP]
    xp = piston_position(x, anchor, gap)
    separation = x - xp
    following = gap <= 0.0 or (abs(separation) >= 0.5 * gap * (1.0 - 1e-9) and v * separation > 0.0)
    force, speed, damping = right_hand_side(t, state, anchor, yield_command, params, scratch)
    out[row, O_X] = x
    out[row, O_V] = v
    out[row, O_A] = a
    out[row, O_XP] = xp
    out[row, O_VP] = v if following else 0.0
    out[row, O_AP] = a if following else 0.0
    out[row, O_X1] = state[S_X1]
    out[row, O_V1] = speed
    out[row, O_SPRING] = force
    out[row, O_YIELD] = state[S_YIELD] if params[P_LAG_TIME] > 0.0 else yield_command
    out[row, O_FLUID_TEMP] = state[S_FLUID_TEMP]
    out[row, O_HOUSING_TEMP] = state[S_HOUSING_TEMP]
    out[row, O_DAMPING] = damping
    out[row, O_JOINT] = joint_force(t, state, params) if params[P_SPLIT_MASS] > 0.0 else force
    return math.isfinite(force) and math.isfinite(speed)


@_jit
def run_truth(breakpoints, yield_commands, params, max_step, state, piston_initial, out, work):
    """Integrate the true model over ``breakpoints`` by fixed-step RK4, recording at every breakpoint.

    Parameters
    ----------
    breakpoints : ndarray, shape (n,)
        Strictly increasing times, s: the samples, field switches, rod reversals
        and play engagements (the step lands exactly on each).
    yield_commands : ndarray, shape (n,)
        Commanded yield force held from each breakpoint to the next, N
        (right-continuous; the last is the value at the end).
    params : ndarray, shape (N_PARAMS,)
    max_step : float
        Largest RK4 step, s; each interval is cut into equal steps no longer.
    state : ndarray, shape (N_STATE,)
        Initial state at ``breakpoints[0]``; overwritten with the final state.
    piston_initial : float
        Piston position at ``breakpoints[0]``, m.
    out : ndarray, shape (n, N_OUT)
        Filled with the outputs at the breakpoints.
    work : ndarray, shape (6, N_STATE)
        Scratch (stage slopes, trial state), so the step loop allocates nothing.

    Returns
    -------
    status : int
        ``STATUS_OK``, or the first failure.
    steps : int
        RK4 steps taken.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    trial = work[4]
    scratch = work[5]
    gap = params[P_GAP]
    anchor = piston_initial
    steps = 0
    n = breakpoints.size
    for i in range(n - 1):
        if not _record(i, breakpoints[i], state, anchor, yield_commands[i], params, scratch, out):
            return STATUS_NONFINITE, steps
        t0 = breakpoints[i]
        span = breakpoints[i + 1] - t0
        pieces = int(math.ceil(span / max_step * (1.0 - 1e-12)))
        if pieces < 1:
            pieces = 1
        h = span / pieces
        command = yield_commands[i]
        for j in range(pieces):
            t = t0 + j * h
            right_hand_side(t, state, anchor, command, params, k1)
            for m in range(N_STATE):
                trial[m] = state[m] + 0.5 * h * k1[m]
            right_hand_side(t + 0.5 * h, trial, anchor, command, params, k2)
            for m in range(N_STATE):
                trial[m] = state[m] + 0.5 * h * k2[m]
            right_hand_side(t + 0.5 * h, trial, anchor, command, params, k3)
            for m in range(N_STATE):
                trial[m] = state[m] + h * k3[m]
            right_hand_side(t + h, trial, anchor, command, params, k4)
            for m in range(N_STATE):
                state[m] += h / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
            if not math.isfinite(state[S_X1]):
                return STATUS_SOLVE_FAILED if not math.isfinite(k1[S_X1] + k2[S_X1] + k3[S_X1] + k4[S_X1]) else STATUS_NONFINITE, steps
            steps += 1
            if gap > 0.0:
                x_end, _, _ = rod_motion(t + h, params)
                anchor = piston_position(x_end, anchor, gap)
    if not _record(n - 1, breakpoints[n - 1], state, anchor, yield_commands[n - 1], params, scratch, out):
        return STATUS_NONFINITE, steps
    return STATUS_OK, steps
