"""Technique 1: the lock-logic hybrid integrator (numba kernel).

State: damper displacement ``x1``, damper velocity ``v1`` and the mode
(LOCKED = 0, FLOW_FORWARD = +1, FLOW_BACKWARD = -1).

* LOCKED: ``x1`` is frozen; the spring is in its stiff branch (``2 k``).  The
  damper unlocks when ``|kappa(x - x1)| > F_y``, located inside the step by
  root finding on the prescribed motion.
* FLOW (direction ``s``): the algebraic loop ``chi(v1) = kappa(x - x1)`` with
  the trapezoidal rule ``x1' = v1``.  In flow the spring is on its ``k`` branch,
  so over a step of length ``h`` the spring force is linear in the unknown
  end velocity: ``F = K0 - K1 v``, ``K1 = k h / 2``.  Putting ``v = (K0 - F) / K1``
  into the Bingham cubic (seed eq. 1) leaves one scalar cubic in ``F``, solved
  by safeguarded Newton -- the forward damper function, never its inverse.
  Flow reversal (the step's end velocity reaching zero, i.e. ``s K0 = F_y``) is
  located inside the step on the same trapezoidal substep; the damper locks
  there and the rest of the step is taken locked.
* Field switches are stops: the step is cut to land on them.  The algebraic
  state is re-solved with the new yield force (lock, unlock, or a new flow
  velocity), since ``kappa`` itself depends on ``F_y``.

The trapezoidal rule is A-stable and second order; with event location the
force, loop area and event times converge at second order (tests fit it).

Loop area: ``W = integral F dx`` and the damper's dissipation
``D = integral chi(v1) v1 dt`` are accumulated per substep by the trapezoidal
rule, the same order as the integrator, and stored at the loop-area window.

The candidate physics enter this one loop through the hooks of
:mod:`hybridsim.kernels.hooks` (``docs/design.md``, "Kernel hooks"): parallel
piston forces add to the force and the work of every piece; the slow states
(lagged yield force, fluid temperature) are stepped at step start and, on the
bilinear spring, keep the seed's own flow solve with the step's yield force and
damping (:func:`flow_step_constants`); a gas-laden spring or a fluid mass switch
the flow step to the *general path* -- a warm-started Newton in the force magnitude
(or, with a fluid mass, in the fluid velocity, with stick and slip located inside
the step), the valve's inverse in closed form, no nested solve, a bracketed solve the
fallback -- events on the extension; the sinusoid is advanced by the seed's rotation on both, while the stops, lock
and unlock, flow reversal, event log and work stay the same code.  With every
slot zero the loop is the seed model to the last bit.  Pre-yield flow replaces
the rigid lock by a creeping one (:func:`creep_piece`) and runs either flow
solve on the Bingham part of the velocity.  Events in steps where the
yield force or the damping changes use the step-start values (first order in the
event time where a lag or heating is active).
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from hybridsim.kernels import layout, roots
from hybridsim.kernels.hooks import (
    control_of,
    discovered_at_sample,
    discovered_force,
    discovered_on,
    discovered_step_end,
    gas_column,
    gas_spring_force_of,
    hook_flags,
    joint_on,
    inertia_residual,
    lag_start_weight,
    parallel_force,
    preyield_creep_speed,
    slow_states_at_step_start,
    spring,
    spring_compliance,
    spring_extension,
    spring_of,
    spring_of_column,
    spring_state_of,
    spring_tangent_of,
    temperature_after_step,
)
from hybridsim.kernels.jit import called_kernel, inline_kernel, kernel, loop_kernel, nogil_kernel, typed_called_kernel
from hybridsim.kernels.layout import CHATTERING, EVENT_LOCATION_FAILED, LOCKED, NONFINITE, SOLVE_FAILED, SUCCESS
from hybridsim.kernels.motion import (JOINT_MOTION, MOTION_JOINT, MOTION_SINE, N_MOTION_PARAMS, motion_state_called,
                                      sampled_state, sine_advance, sine_state)
from hybridsim.kernels.steps import log_event, next_step_end, record_sample, record_window, stop_cursor
from hybridsim.kernels.valve import damper_force, damper_speed_newton, damper_velocity_exact, spring_force

MAX_NEWTON = 60
MAX_BISECTIONS = 200
#: Iterations of the general path's bracketed solves.
MAX_ITER = 200
#: A fluid speed below this (m/s) at a step end counts as stopped (the residual's jump at v = 0).
STOPPED_SPEED = 1e-14


@inline_kernel
def solve_flow_step(driving, stiffness_half_step, inverse_k1, beta, yield_force, inverse_yield, damping,
                    hedstrom_loss, transition_speed, guess):
    """Solve one trapezoidal flow step: ``G + K1 v = driving`` with ``G = chi(v)``.

    ``driving = s K0 > F_y`` (force units, flow direction ``s`` factored out);
    ``inverse_k1 = 1 / K1``, ``beta = c / K1`` and ``inverse_yield = 1 / F_y``
    are passed in so a full step divides only once (they are loop invariants).

    Returns
    -------
    magnitude : float
        ``G = |F|`` at the step end, N.
    speed : float
        ``|v1|`` at the step end, m/s.
    excess : float
        ``G / F_y - 1`` (the next step's Newton guess).
    iterations : int
        Newton iterations, or -1 if it failed.
    """
    k1 = stiffness_half_step
    if yield_force <= 0.0:
        speed = driving / (damping + k1)
        return driving - k1 * speed, speed, 0.0, 0
    if hedstrom_loss > 0.0:
        return flow_step_with_yield_loss(driving, k1, yield_force, damping, hedstrom_loss, transition_speed, guess)
    # Ideal Bingham plastic.  With v = (driving - G) / K1 the cubic
    # G^3 - (c v + 1.5 F_y) G^2 + 0.5 F_y^3 = 0 becomes, in y = G / F_y - 1 and
    # e = driving / F_y - 1, beta = c / K1:
    #   Q(y) = (1 + beta) y (1 + y)^2 - y (1 + y/2) - beta e (1 + y)^2,
    # Q(0) = -beta e < 0 < Q(e) = e^2 (1.5 + e): one root in (0, e).
    e = driving * inverse_yield - 1.0
    low = 0.0
    high = e
    y = guess
    if not (low < y < high):
        y = 0.5 * e
    for it in range(MAX_NEWTON + MAX_BISECTIONS):
        w = 1.0 + y
        g = beta * (1.0 + 3.0 * y - 2.0 * e) + 3.0 * y
        q = ((1.0 + beta) * y - beta * e) * w * w - y * (1.0 + 0.5 * y)
        if q > 0.0:
            high = y
        elif q < 0.0:
            low = y
        else:
            return yield_force * w, yield_force * (e - y) * inverse_k1, y, it
        slope = w * g
        if slope > 0.0 and it < MAX_NEWTON:
            curvature = g + 3.0 * (1.0 + beta) * w  # Q''
            step = q / slope
            if curvature * step * step > 4e-16 * slope * (1.0 + y):
                # Newton alone would need another iteration: take Halley's third-order step instead
                denominator = 1.0 - 0.5 * step * curvature / slope
                if denominator > 0.5:
                    step = step / denominator
                    y_next = y - step
                    ratio = curvature * step / slope
                    converged = ratio * ratio * abs(step) <= 4e-16 * (1.0 + y_next)
                else:
                    y_next = y - step
                    converged = False
            else:
                # Newton's error after this step is about C step^2 with C = Q'' / (2 Q'): below rounding
                y_next = y - step
                converged = True
            if low <= y_next <= high:
                if converged:
                    return yield_force * (1.0 + y_next), yield_force * (e - y_next) * inverse_k1, y_next, it + 1
            else:
                y_next = 0.5 * (low + high)
        else:
            y_next = 0.5 * (low + high)
        if high - low <= 2e-16 * (1.0 + high):
            return yield_force * (1.0 + y_next), yield_force * (e - y_next) * inverse_k1, y_next, it + 1
        y = y_next
    return 0.0, 0.0, 0.0, -1



@kernel
def flow_step_with_yield_loss(driving, stiffness_half_step, yield_force, damping, hedstrom_loss, transition_speed,
                              guess):  # fmt: skip
    """:func:`solve_flow_step` with the dynamic-Hedstrom yield loss: one Newton on the joint residual.

    The end speed ``v`` and the pressure ratio ``w = G / F_e(v)`` (``F_e`` the effective
    yield force) meet the trapezoidal step ``F_e w + K1 v = driving`` and the cubic
    ``c v / F_e = w - 1.5 + 0.5 / w^2``.  The first gives ``w`` explicitly in ``v``; put into
    the second (times ``F_e``), the step is one scalar residual with no nested cubic solve:
    ``R(v) = (c + K1) v - driving + 1.5 F_e - 0.5 F_e^3 / G^2``, ``G = driving - K1 v``.
    ``R(0) < 0`` (``driving > F_y``) and ``R > 0`` where ``G`` reaches ``F_e`` (``w = 1``); in
    between ``R / F_e`` increases (``F_e`` falls with speed), so the root is unique.  Bracketed
    Newton from the predictor's guess; the rounding floor of ``R`` is ``~eps driving``, as for
    the residual ``chi(v) + K1 v - driving`` this replaces (same conditioning near yield).  A step
    ends the iteration where it is below that floor, or where the error it leaves (bounded from
    ``R''``) is: from the predictor's guess one evaluation.
    Returns (G, v, G / F_y - 1, iterations), iterations -1 when it failed.
    """
    k1 = stiffness_half_step
    low = 0.0
    high = driving / k1
    v = (driving - yield_force * (1.0 + guess)) / k1
    if not (low < v < high):
        v = (driving - yield_force) / (k1 + damping)  # the Newtonian step beyond yield: below the root
    inverse_speed_c = 1.0 / transition_speed
    loss_rate = -yield_force * hedstrom_loss * inverse_speed_c
    for it in range(MAX_BISECTIONS):
        inverse_ratio = 1.0 / (1.0 + v * inverse_speed_c)
        effective = yield_force * (1.0 - hedstrom_loss + hedstrom_loss * inverse_ratio)
        effective_slope = loss_rate * inverse_ratio * inverse_ratio
        magnitude = driving - k1 * v
        if magnitude <= effective:
            high = v  # w <= 1: past the root
            v_next = 0.5 * (low + high)
        else:
            inverse_magnitude = 1.0 / magnitude
            inverse_w = effective * inverse_magnitude
            inverse_w2 = inverse_w * inverse_w
            residual = (damping + k1) * v - driving + effective * (1.5 - 0.5 * inverse_w2)
            if residual > 0.0:
                high = v
            else:
                low = v
            slope = damping + k1 + 1.5 * effective_slope * (1.0 - inverse_w2) - k1 * inverse_w2 * inverse_w
            inverse_slope = 1.0 / slope if slope > 0.0 else 0.0
            step = residual * inverse_slope
            v_next = v - step if slope > 0.0 else 0.5 * (low + high)
            # converged on the raw Newton step, |dv| <= 4e-16 (v + driving / slope) (tested before the
            # bracket: at an exact zero of R the step is 0 and v sits on the bracket's end)
            floor = 4e-16 * (v_next + driving * inverse_slope)
            if slope > 0.0 and abs(step) <= floor:
                magnitude = driving - k1 * v_next
                return magnitude, v_next, magnitude / yield_force - 1.0, it + 1
            # or on the error this step leaves, |R''| step^2 / (2 R'), as the seed's solve does: from the
            # predictor's guess one evaluation, not a second to confirm it.  R = (c + K1) v - driving
            # + 1.5 F_e - F_e^3 / (2 G^2), G = driving - K1 v: its curvature bounded by its terms'
            # magnitudes, with F_e'' = -2 F_e' / (u_c + v)
            effective_curvature = -2.0 * effective_slope * inverse_ratio * inverse_speed_c
            curvature = (1.5 * effective_curvature * abs(1.0 - inverse_w2)
                         + (3.0 * effective_slope * effective_slope * inverse_w - 6.0 * effective_slope * k1 * inverse_w2
                            + 3.0 * k1 * k1 * inverse_w2 * inverse_w) * inverse_magnitude)  # fmt: skip
            if slope > 0.0 and low < v_next < high and 0.5 * curvature * step * step * inverse_slope <= floor:
                magnitude = driving - k1 * v_next
                return magnitude, v_next, magnitude / yield_force - 1.0, it + 1
            if not (low < v_next < high):
                v_next = 0.5 * (low + high)
        if high - low <= 4e-16 * high:
            magnitude = driving - k1 * v_next
            return magnitude, v_next, magnitude / yield_force - 1.0, it + 1
        v = v_next
    return 0.0, 0.0, 0.0, -1


@kernel
def flow_velocity_for_force(magnitude, yield_force, damping, hedstrom_loss, transition_speed):
    """Speed ``v >= 0`` with ``chi(v) = magnitude`` (where the algebraic state restarts: start, field switches)."""
    if magnitude <= yield_force:
        return 0.0
    if yield_force <= 0.0:
        return magnitude / damping
    return damper_speed_newton(magnitude, yield_force, damping, hedstrom_loss, transition_speed, 0.5 * (magnitude / damping))


@called_kernel
def flow_speed_of(creep, magnitude, yield_force, damping, hedstrom_loss, transition_speed, slots):
    """:func:`flow_velocity_for_force`, plus the pre-yield creep speed at yield where ``creep`` is on, m/s."""
    speed = flow_velocity_for_force(magnitude, yield_force, damping, hedstrom_loss, transition_speed)
    if creep:
        speed += preyield_creep_speed(yield_force, damping, slots)
    return speed


@kernel
def solve_flow_general(direction, x_end, x1, v1, h, yield_force, damping, stiffness, loss, speed_c, guess,
                       yield_extension, column, slots):  # fmt: skip
    """Force magnitude ``G`` and end speed of a trapezoidal flow step with a general spring (the spring hook).

    The extension ``d(G)`` is explicit, so ``x1`` and the end speed ``u(G)`` follow from
    the trapezoidal rule; the residual ``chi(u(G)) - G`` decreases in ``G`` on the bracket
    ``[F_y, G_hi]`` with ``u(G_hi) <= 0``.  Returns (G, u, iterations), or (nan, nan, -1)
    when the step has no flowing solution (``u(F_y) <= 0``: flow reversal inside the
    step), or iterations -2 when the solve failed.  ``guess`` (N): a force near the root (the
    predictor's, or the step start's), from which :func:`flow_force_newton` starts; the bracketed
    solve is the fallback.  ``yield_extension``: the spring's ``d(F_y)``, m (0 without field);
    ``column``: the gas column's constants (:func:`hooks.gas_column`).
    """
    if loss <= 0.0:
        g, u, iterations = flow_force_newton(direction * (2.0 * (x_end - x1) / h - v1), h, yield_force, damping,
                                             stiffness, guess, yield_extension, column, slots)  # fmt: skip
        if iterations != -2:
            return g, u, iterations
    u_low = roots.flow_speed(yield_force, direction, x_end, x1, v1, h, yield_force, stiffness, slots)
    if u_low <= 0.0:
        return math.nan, math.nan, -1
    f_low = damper_force(u_low, yield_force, damping, loss, speed_c) - yield_force  # > 0
    # G_hi: where the speed falls to zero (chi(0+) = F_y < G_hi): expand until u < 0
    high = yield_force + max(yield_force, 1.0)
    for _ in range(MAX_ITER):
        if roots.flow_speed(high, direction, x_end, x1, v1, h, yield_force, stiffness, slots) <= 0.0:
            break
        high = yield_force + 2.0 * (high - yield_force)
    f_high = -(high - yield_force)  # chi(u <= 0) treated as F_y: residual <= F_y - high < 0
    args = roots.pack(direction, x_end, x1, v1, h, yield_force, damping, stiffness, loss, speed_c)
    # the flow-force residual never reads the motion: slots stands in for its arrays, so the step
    # loop's call passes one array, not seven
    g, iterations = roots.illinois(roots.ROOT_FLOW_FORCE, yield_force, high, f_low, f_high, args, 0, slots,
                                   slots, slots, slots, slots, slots, 2e-15, 0.0, MAX_ITER, 60, roots.ANSWER_LAST)
    if iterations < 0:
        return math.nan, math.nan, -2
    u = roots.flow_speed(g, direction, x_end, x1, v1, h, yield_force, stiffness, slots)
    return g, max(u, 0.0), iterations


@inline_kernel
def spring_speed_at_yield(gas_on, reach, h, yield_extension, linear_rate):
    """The spring's end speed (m/s) of :func:`flow_force_newton` at ``y = 0``, where the valve's is 0.

    The step flows only where it is positive; asked once, and only where the guess does not
    already show it.
    """
    if gas_on:
        return reach - 2.0 * yield_extension / h
    return reach - 0.5 * linear_rate


@called_kernel
def gas_corner(yield_force, corner_yield_force, corner, stiffness, slots):
    """(|d| of the gas-laden spring at F_y, m; the F_y it belongs to): ``corner`` kept while F_y is.

    A log per evaluation, asked at every locked step and by every flow solve: solved again only
    when F_y has moved (a field switch, a lag).
    """
    if yield_force == corner_yield_force:
        return corner, corner_yield_force
    return spring_extension(yield_force, yield_force, stiffness, slots), yield_force


@inline_kernel
def flow_force_newton(reach, h, yield_force, damping, stiffness, guess, yield_extension, column, slots):
    """Force magnitude ``G`` (N) of a general flow step by Newton with the valve's inverse in closed form.

    The step's end speed from the spring, ``reach - 2 d(G) / h`` (``reach = s (2 (x_end - x1)
    / h - v1)``, m/s), meets the ideal valve's Buckingham-Reiner speed: in ``y = G / F_y - 1``,
    ``(F_y / c) y^2 (y + 1.5) / (1 + y)^2`` (without field, ``y = G`` and ``G / c``).  The
    difference decreases in ``y``: one simple root, no nested solve (neither the cubic nor, on
    the bilinear spring, ``d = (G - F_y / 2) / k``, any spring inverse).  Newton from ``guess``
    (a predictor from the last steps' forces, or the step start's), kept inside the bracket it
    learns (``y = 0`` is below the root).  As in the seed's solve, a step ends the iteration when
    the error it leaves, bounded from the residual's curvature (``|R''| step^2 / (2 |R'|)``), is
    below rounding: from a good guess that is one evaluation, not a second to confirm it.  Whether
    the step flows at all (the spring's speed at ``y = 0`` positive) is asked only when the root
    lies below the guess: above it, the decreasing residual is positive at 0 too.
    ``yield_extension``: ``d(F_y)`` (m; 0 without field), the caller's (see :func:`gas_corner`);
    ``column``: the gas column's constants (:func:`hooks.gas_column`), read where gas is on.
    Returns (G, the end speed m/s, iterations) as :func:`solve_flow_general` does; iterations
    -2 when it did not converge in 40 (the caller then takes the bracketed solve).
    """
    gas_on = slots[layout.SPRING_GAS_FRACTION] > 0.0
    field = yield_force > 0.0
    if not (field or gas_on):
        speed = reach / (1.0 + 2.0 * damping / (stiffness * h))  # linear in G: exact
        return (damping * speed, speed, 1) if reach > 0.0 else (math.nan, math.nan, -1)
    scale = yield_force if field else 1.0  # G = offset + scale y
    offset = yield_force if field else 0.0
    valve_ratio = yield_force / damping if field else 1.0 / damping
    spring_rate = 2.0 * scale / h
    linear_rate = spring_rate / stiffness  # d(spring speed)/dy on the bilinear spring beyond yield
    low = 0.0
    high = 1e300  # no upper bound yet (finite: the width test below must not read inf <= inf)
    flows = False  # the spring's speed at y = 0 is known positive
    y = (guess - offset) / scale
    if not (y > 0.0):
        if spring_speed_at_yield(gas_on, reach, h, yield_extension, linear_rate) <= 0.0:
            return math.nan, math.nan, -1
        flows = True
        y = 1e-3 if field else 0.5 * damping * reach
    for it in range(40):
        force = offset + scale * y
        if gas_on:
            extension, compliance, compliance_fall = spring_state_of(force, yield_force, column)
            spring_speed = reach - 2.0 * extension / h
            spring_slope = spring_rate * compliance
            spring_curvature = spring_rate * scale * compliance_fall
        else:
            spring_speed = reach - linear_rate * (y + 0.5)
            spring_slope = linear_rate
            spring_curvature = 0.0
        if field:
            inverse_w = 1.0 / (1.0 + y)
            valve_speed = valve_ratio * y * y * (y + 1.5) * inverse_w * inverse_w
            valve_slope = valve_ratio * y * (y * y + 3.0 * y + 3.0) * inverse_w * inverse_w * inverse_w
            valve_curvature = 3.0 * valve_ratio * inverse_w * inverse_w * inverse_w * inverse_w
        else:
            valve_speed = valve_ratio * y
            valve_slope = valve_ratio
            valve_curvature = 0.0
        residual = spring_speed - valve_speed
        if residual > 0.0:
            low = y
            flows = True
        else:
            high = y
            if not flows:
                if spring_speed_at_yield(gas_on, reach, h, yield_extension, linear_rate) <= 0.0:
                    return math.nan, math.nan, -1
                flows = True
        inverse_slope = 1.0 / (spring_slope + valve_slope)  # -dR/dy > 0
        step = residual * inverse_slope
        y_next = y + step
        # Newton's error after this step, |R''| step^2 / (2 |R'|) (R'' = spring'' - valve'', both >= 0:
        # their sum bounds it), against rounding of y and of the residual's largest term
        error_after = 0.5 * (spring_curvature + valve_curvature) * step * step * inverse_slope
        tolerance = 1e-15 * (y + offset / scale) + 4e-16 * abs(reach) * inverse_slope
        if (error_after <= tolerance and low <= y_next <= high) or high - low <= 4e-16 * (y + 1.0):
            # the spring's speed at the root, from this evaluation (exact on the bilinear spring)
            return offset + scale * y_next, max(spring_speed - spring_slope * step, 0.0), it + 1
        if not (low < y_next < high):
            y_next = 0.5 * (low + high)
        y = y_next
    return math.nan, math.nan, -2


@kernel
def solve_inertia_step(v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c,
                       slots):  # fmt: skip
    """End velocity of a slipping trapezoidal step with fluid inertia, and the iterations.

    The residual increases with the velocity; the bracket grows from ``v1`` until it
    holds the root.  The residual jumps at ``v = 0`` (chi changes sign), so an
    absolute floor of STOPPED_SPEED lets the bracket close there; a bracket that
    does not close in 400 evaluations ends at its midpoint (then a non-finite state
    is caught by the caller).  The residual never reads the motion: ``slots`` stands in for its arrays.
    """
    args = roots.pack(v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c)
    kind = roots.ROOT_INERTIA_VELOCITY
    scale = abs(v1) + 0.5 * h * (abs(force_a) + abs(chi_a) + yield_force) / fluid_mass + 1e-9
    low = v1 - scale
    high = v1 + scale
    # the residual of this kind itself, not roots.residual's dispatch on a run-time kind (which would
    # compile every kind's residual, motion included, at each call site)
    for expansion in range(61):
        f_low = inertia_residual(low, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness,
                                 loss, speed_c, slots)  # fmt: skip
        if f_low < 0.0 or expansion == 60:
            break
        low -= 2.0 * scale
        scale *= 2.0
    for expansion in range(61):
        f_high = inertia_residual(high, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness,
                                  loss, speed_c, slots)  # fmt: skip
        if f_high > 0.0 or expansion == 60:
            break
        high += 2.0 * scale
        scale *= 2.0
    v, iterations = roots.illinois(kind, low, high, f_low, f_high, args, 0, slots, slots, slots, slots, slots, slots,
                                   4e-16, STOPPED_SPEED, 2 * MAX_ITER, 60, roots.ANSWER_LAST)
    return v, iterations if iterations >= 0 else 2 * MAX_ITER


@inline_kernel
def inertia_slip_newton(direction, v1, spring_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness,
                        valve_guess, gas_on, column):  # fmt: skip
    """End velocity and valve force of a step slipping in ``direction``, ideal valve: Newton, no nested solve.

    In ``y = G / F_y - 1`` (``G`` the valve force's magnitude at the step end) the speed is
    Buckingham-Reiner's ``u = F_y y^2 (y + 1.5) / (c (1 + y)^2)`` (without field ``y = u``,
    ``G = c u``), so ``s R`` of :func:`inertia_residual` is explicit in ``y`` and increases
    (slope ``u' (m_f + h^2 kappa' / 4) + h G' / 2 > 0``); ``s R(0) < 0`` where the step slips
    (the caller's test).  Newton from ``valve_guess`` (the magnitude of the valve force, N: the
    caller's predictor from the last steps) or, where that is not positive, the step start's
    valve force ``chi_a``, inside the bracket it learns.  On the bilinear spring a step ends the
    iteration when the error it leaves, ``|R''| step^2 / (2 R')`` with ``R'' = u'' (m_f + h^2
    kappa' / 4)`` (the valve force is linear in ``y``), is below rounding and the step stays on
    one side of the spring's corner; with gas, when the step itself is below rounding.
    Returns (v m/s, chi(v) N, iterations); iterations -1 when it did not
    converge in 40 (the caller then takes the bracketed solve).
    """
    field = yield_force > 0.0
    valve_ratio = yield_force / damping
    corner = 0.5 * yield_force / stiffness  # of the bilinear spring (seed eq. 6), written out below
    low = 0.0
    high = 1e300  # no upper bound yet (finite: the width test below must not read inf <= inf)
    if valve_guess > 0.0:
        y = max(valve_guess / yield_force - 1.0, 1e-6) if field else max(valve_guess / damping, 1e-9)
    else:
        y = max(direction * chi_a / yield_force - 1.0, 1e-6) if field else max(direction * v1, 1e-9)
    for it in range(40):
        if field:
            inverse_w = 1.0 / (1.0 + y)
            speed = valve_ratio * y * y * (y + 1.5) * inverse_w * inverse_w
            speed_slope = valve_ratio * y * (y * y + 3.0 * y + 3.0) * inverse_w * inverse_w * inverse_w
            speed_curvature = 3.0 * valve_ratio * inverse_w * inverse_w * inverse_w * inverse_w
            valve, valve_slope = yield_force * (1.0 + y), yield_force
        else:
            speed, speed_slope, speed_curvature, valve, valve_slope = y, 1.0, 0.0, damping * y, damping
        extension = x_end - x1 - 0.5 * h * (v1 + direction * speed)
        if gas_on:
            spring_end = gas_spring_force_of(extension, yield_force, column, 0.0)
            tangent = spring_tangent_of(True, extension, spring_end, yield_force, stiffness, column)
        elif abs(extension) <= corner:
            spring_end, tangent = 2.0 * stiffness * extension, 2.0 * stiffness
        else:
            spring_end, tangent = stiffness * extension + math.copysign(0.5 * yield_force, extension), stiffness
        residual = (fluid_mass * (speed - direction * v1)
                    - 0.5 * h * (direction * (spring_a - chi_a + spring_end) - valve))  # fmt: skip
        if residual < 0.0:
            low = y
        else:
            high = y
        slope = speed_slope * (fluid_mass + 0.25 * h * h * tangent) + 0.5 * h * valve_slope
        inverse_slope = 1.0 / slope
        step = residual * inverse_slope
        # rounding of the residual (~eps of its largest term) sets the floor of the step
        floor = 4e-16 * (fluid_mass * (speed + abs(v1)) + h * (abs(spring_a) + abs(chi_a) + abs(spring_end))) * inverse_slope
        if gas_on:
            converged = abs(step) <= 4e-16 * y + floor
        else:
            # the end extension after the step, linearised: a step across the corner changes kappa'
            extension_next = extension + 0.5 * h * direction * speed_slope * step
            error_after = 0.5 * speed_curvature * (fluid_mass + 0.25 * h * h * tangent) * step * step * inverse_slope
            converged = (error_after <= 4e-16 * y + floor and low <= y - step <= high
                         and (abs(extension_next) <= corner) == (abs(extension) <= corner))  # fmt: skip
        if converged or high - low <= 4e-16 * high:
            if high - low > 4e-16 * high:
                y -= step
            if field:
                return direction * valve_ratio * y * y * (y + 1.5) / ((1.0 + y) * (1.0 + y)), \
                    direction * yield_force * (1.0 + y), it + 1  # fmt: skip
            return direction * y, direction * damping * y, it + 1
        y_next = y - step
        if not (low < y_next < high):
            y_next = 0.5 * (low + high)
        y = y_next
    return math.nan, math.nan, -1


@inline_kernel
def inertia_piece(mode, t_piece, t_end, x1, v1, spring_a, force_a, parallel_a, x_a, v_a, x_b, v_b, a_b,
                  yield_force, damping, stiffness, mass, loss, speed_c, column, locate_events, chi_start,
                  valve_guess, slots, motion_code, params, tt, xx, vv, aa):  # fmt: skip
    """One piece of a step with fluid inertia (the inertia hook): slip to the step end, or to a stick.

    The trapezoidal residual R(v) increases with v, so the piece can end still
    slipping in direction s exactly when s R(s 0+) < 0; where that quantity crosses
    zero inside the piece the fluid sticks (a simple root, unlike the fluid velocity
    itself, which touches zero tangentially as it follows chi^-1).  The slip, every
    step's case, is :func:`inertia_slip_piece`, which takes floats only (the gas column's
    constants for ``slots``; the parallel force and the work are added here; passing the motion's
    arrays cost every step more than its solve); a slip its Newton does not settle goes to
    :func:`inertia_slip_fallback`,
    and only a stick, located on the motion, calls :func:`inertia_stick_piece` with the arrays.
    ``chi_start``: chi(v1) (N) where the caller knows it (the last slipping piece's end, with
    the same F_y and c), else NaN (then it is solved from v1); ``valve_guess``:
    :func:`inertia_slip_newton`'s; ``column``: the gas column's constants
    (:func:`hooks.gas_column`).  A fluid mass runs in the hooks' loop only, so the
    parallel hook is on here (30 arguments: one more and Python 3.11 packs the call into
    ``*args``, which numba cannot inline).

    Returns
    -------
    (iterations, t_piece, x1, v1, new mode, spring_a, force_a, parallel_a, x_a, v_a, a_a,
    work increment, dissipation increment, stuck, chi(v1) at the piece end N) -- iterations < 0
    when the solve failed; ``stuck`` 1 when the piece ended at a stick (an event, logged by the
    caller), and the valve force then NaN (set-valued at rest).
    """
    fluid_mass = slots[layout.INERTIA_FLUID_MASS]
    gas_on = slots[layout.SPRING_GAS_FRACTION] > 0.0
    h = t_end - t_piece
    piece = inertia_slip_piece(mode, h, x1, v1, spring_a, x_b, a_b, yield_force, damping, stiffness, mass, loss,
                               speed_c, fluid_mass, chi_start, valve_guess, gas_on, column)  # fmt: skip
    if piece[0] == SLIP_UNSETTLED:
        piece = inertia_slip_fallback(mode, h, x1, v1, spring_a, piece[6], x_b, a_b, yield_force, damping, stiffness,
                                      mass, loss, speed_c, fluid_mass, slots)  # fmt: skip
    iterations, x1_b, v_end, spring_b, force_b, dissipation, chi_b = piece
    if iterations >= 0:
        parallel_b = parallel_force(x_b, v_b, slots)
        work = 0.5 * ((force_a + parallel_a) * v_a + (force_b + parallel_b) * v_b) * h
        return iterations, t_end, x1_b, v_end, mode, spring_b, force_b, parallel_b, x_b, v_b, a_b, work, dissipation, 0, chi_b
    return inertia_stick_piece(mode, t_piece, t_end, x1, v1, spring_a, force_a, parallel_a, x_a, v_a, x_b, yield_force,
                               damping, stiffness, mass, loss, speed_c, fluid_mass, locate_events, True, chi_start,
                               slots, motion_code, params, tt, xx, vv, aa)  # fmt: skip


#: :func:`inertia_slip_piece`'s iteration count where the piece does not slip to its end (a stick inside)
SLIP_STICKS = -2
#: ... where it slips but its Newton did not settle, or the valve has a yield loss (the bracketed solve then)
SLIP_UNSETTLED = -1


@inline_kernel
def inertia_slip_test(mode, h, x1, v1, spring_a, x_b, yield_force, damping, stiffness, loss, speed_c, fluid_mass,
                      chi_start, gas_on, column):  # fmt: skip
    """(chi at the piece start N, s R(s 0+) N s) of :func:`inertia_piece`: the piece slips to its end where < 0."""
    if v1 == 0.0:
        chi_a = mode * yield_force
    elif chi_start == chi_start:
        chi_a = chi_start  # the last piece's end: no cubic solve for what it already solved
    else:
        chi_a = damper_force(v1, yield_force, damping, loss, speed_c)
    # s R(s 0+) of inertia_residual, with chi(s 0+) = s F_y written out (no cubic solve at 1e-300)
    spring_slip = spring_of_column(gas_on, x_b - x1 - 0.5 * h * (v1 + mode * 1e-300), yield_force, stiffness, column)
    return chi_a, mode * (fluid_mass * (mode * 1e-300 - v1) - 0.5 * h * (spring_a - chi_a + spring_slip - mode * yield_force))


@inline_kernel
def inertia_slip_end(h, x1, v1, v_end, chi_a, chi_b, x_b, a_b, yield_force, stiffness, mass, gas_on, column):
    """(x1 m, spring force N, piston force N, dissipation J) at the end of a slipping piece of ``h`` s."""
    x1_b = x1 + 0.5 * h * (v1 + v_end)
    spring_b = spring_of_column(gas_on, x_b - x1_b, yield_force, stiffness, column)
    return x1_b, spring_b, spring_b + mass * a_b, 0.5 * (chi_a * v1 + chi_b * v_end) * h


@kernel
def inertia_slip_piece(mode, h, x1, v1, spring_a, x_b, a_b, yield_force, damping, stiffness, mass, loss, speed_c,
                       fluid_mass, chi_start, valve_guess, gas_on, column):  # fmt: skip
    """A piece of ``h`` s with fluid inertia slipping to its end, by :func:`inertia_slip_newton`: floats only.

    Returns (iterations, x1 m, v1 m/s, spring force N, piston force N, dissipation J, chi(v1) N)
    at the piece end; iterations :data:`SLIP_STICKS` where the piece does not slip to its end,
    :data:`SLIP_UNSETTLED` where it does but the Newton did not settle (the rest then holds the
    start's values and chi at the start).
    """
    chi_a, q_end = inertia_slip_test(mode, h, x1, v1, spring_a, x_b, yield_force, damping, stiffness, loss, speed_c,
                                     fluid_mass, chi_start, gas_on, column)  # fmt: skip
    # from rest with the spring still above yield at the piece end, the fluid keeps slipping
    # (a rounding-level q_end >= 0 on a sliver of a step after an unlock is no stop)
    resting_push = v1 == 0.0 and mode * spring_of_column(gas_on, x_b - x1, yield_force, stiffness, column) > yield_force
    if not (q_end < 0.0 or resting_push):
        return SLIP_STICKS, x1, v1, spring_a, 0.0, 0.0, chi_a
    if q_end < 0.0 and loss <= 0.0:
        v_end, chi_b, iterations = inertia_slip_newton(mode, v1, spring_a, chi_a, x_b, x1, h, fluid_mass, yield_force,
                                                       damping, stiffness, valve_guess, gas_on, column)  # fmt: skip
        if iterations >= 0:
            x1_b, spring_b, force_b, dissipation = inertia_slip_end(h, x1, v1, v_end, chi_a, chi_b, x_b, a_b,
                                                                    yield_force, stiffness, mass, gas_on, column)
            return iterations, x1_b, v_end, spring_b, force_b, dissipation, chi_b
    return SLIP_UNSETTLED, x1, v1, spring_a, 0.0, 0.0, chi_a


@kernel
def inertia_slip_fallback(mode, h, x1, v1, spring_a, chi_a, x_b, a_b, yield_force, damping, stiffness, mass, loss,
                          speed_c, fluid_mass, slots):  # fmt: skip
    """:func:`inertia_slip_piece`'s slip by the bracketed solve (:func:`solve_inertia_step`): the same tuple."""
    v_end, iterations = solve_inertia_step(v1, spring_a, chi_a, x_b, x1, h, fluid_mass, yield_force, damping, stiffness,
                                           loss, speed_c, slots)  # fmt: skip
    if mode * v_end < 0.0:
        v_end = 0.0  # the residual's jump at v = 0: the root sits at the jump itself
    chi_b = damper_force(v_end, yield_force, damping, loss, speed_c)
    x1_b, spring_b, force_b, dissipation = inertia_slip_end(h, x1, v1, v_end, chi_a, chi_b, x_b, a_b, yield_force,
                                                            stiffness, mass, slots[layout.SPRING_GAS_FRACTION] > 0.0,
                                                            gas_column(stiffness, slots))  # fmt: skip
    return iterations, x1_b, v_end, spring_b, force_b, dissipation, chi_b


@kernel
def inertia_stick_piece(mode, t_piece, t_end, x1, v1, spring_a, force_a, parallel_a, x_a, v_a, x_b, yield_force,
                        damping, stiffness, mass, loss, speed_c, fluid_mass, locate_events, parallel_on, chi_start, slots,
                        motion_code, params, tt, xx, vv, aa):  # fmt: skip
    """:func:`inertia_piece` where the fluid sticks inside the piece: the stick located on the motion."""
    chi_a, q_end = inertia_slip_test(mode, t_end - t_piece, x1, v1, spring_a, x_b, yield_force, damping, stiffness, loss,
                                     speed_c, fluid_mass, chi_start, slots[layout.SPRING_GAS_FRACTION] > 0.0,
                                     gas_column(stiffness, slots))  # fmt: skip
    t_event = t_end
    if locate_events != 0:
        # s R at the piece start with end velocity s 0+; from rest it starts at 0- (the spring force
        # is above yield there, so R is negative just after the piece start)
        q_low = -fluid_mass * abs(v1) if v1 != 0.0 else -1e-300
        args = roots.pack(mode, t_piece, v1, spring_a, chi_a, x1, fluid_mass, yield_force, damping, stiffness, loss, speed_c)
        t_event, _ = roots.illinois(roots.ROOT_INERTIA_STICK, t_piece, t_end, q_low, q_end, args, motion_code, params,
                                    tt, xx, vv, aa, slots, 4e-16, 0.0, MAX_ITER, MAX_ITER, roots.ANSWER_FAR_END)
    h = t_event - t_piece
    x_e, v_e, a_e = motion_state_called(t_event, motion_code, params, tt, xx, vv, aa)
    x1 = x1 + 0.5 * h * v1
    spring_e = spring(x_e - x1, yield_force, stiffness, slots)
    force_e = spring_e + mass * a_e
    parallel_e = parallel_force(x_e, v_e, slots) if parallel_on else 0.0
    work = 0.5 * ((force_a + parallel_a) * v_a + (force_e + parallel_e) * v_e) * h
    dissipation = 0.5 * chi_a * v1 * h
    new_mode = LOCKED
    if abs(spring_e) > yield_force:
        new_mode = 1 if spring_e > 0.0 else -1
        if new_mode == mode and yield_force <= 0.0:
            # without field nothing holds the fluid, and the way it has just stopped is no way on (a
            # tiny spring force against the motion at the start slipped, stuck at once and slipped the
            # same way again, a denormal time on, until the chattering guard): the lock decides,
            # from the spring at the step's end
            new_mode = LOCKED
    return 0, t_event, x1, 0.0, new_mode, spring_e, force_e, parallel_e, x_e, v_e, a_e, work, dissipation, 1, math.nan


@kernel
def creep_piece(t_piece, t_end, x1, x_a, v_a, a_a, spring_a, force_a, parallel_a, x_b, v_b, a_b, yield_force, damping,
                stiffness, mass, work, dissipation, locate_events, parallel_on, gas_on, slots,
                motion_code, params, tt, xx, vv, aa):  # fmt: skip
    """One locked piece with pre-yield flow (the preyield hook): ``c_pre x1' = kappa(x - x1)``, ``c_pre = c / r``.

    The trapezoidal rule on the locked spring's ``2 k`` branch (linear: exact in closed form;
    with entrained gas, the spring linearised at the piece start) carries ``x1`` to the step
    end, or -- where the extension leaves the locked band inside the piece -- to the unlock,
    located on the same trapezoidal step ending at time ``t``:
    ``s (x - x1 - (t - t0) w / 2) - corner (1 + (t - t0) K / (2 c_pre)) = 0``.  The caller
    takes the unlock itself.  Without event location an unlock inside the piece is left to
    the caller at once (the seed's first-order switch at the step end).

    Returns
    -------
    (t, x1, v1, x, v, a, spring, force, parallel, work J, dissipation J) at the piece end, the
    work and dissipation accumulated from the values passed in; ``t`` is NaN when the unlock
    could not be located.
    """
    if yield_force <= 0.0:
        return t_piece, x1, 0.0, x_a, v_a, a_a, spring_a, force_a, parallel_a, work, dissipation
    preyield_damping = damping / slots[layout.PREYIELD_VISCOSITY_RATIO]
    spring_a = spring_of(gas_on, x_a - x1, yield_force, stiffness, slots)  # the caller's may be stale
    tangent = 1.0 / spring_compliance(abs(spring_a), yield_force, stiffness, slots) if gas_on else 2.0 * stiffness
    corner = spring_extension(yield_force, yield_force, stiffness, slots) if gas_on else 0.5 * yield_force / stiffness
    v1_a = spring_a / preyield_damping
    # v1_a + v1(t) = w + K (x(t) - x1(t)) / c_pre on the linearised spring
    w = v1_a + (spring_a - tangent * (x_a - x1)) / preyield_damping
    rate = 0.5 * tangent / preyield_damping
    h = t_end - t_piece
    x1_b = (x1 + 0.5 * h * w + rate * h * x_b) / (1.0 + rate * h)
    t_e, x_e, v_e, a_e, x1_e = t_end, x_b, v_b, a_b, x1_b
    if abs(x_b - x1_b) > corner:
        direction = 1.0 if x_b - x1_b > 0.0 else -1.0
        if direction * (x_a - x1) >= corner or locate_events == 0:
            return t_piece, x1, v1_a, x_a, v_a, a_a, spring_a, force_a, parallel_a, work, dissipation
        args = roots.pack(direction, t_piece, x1, w, corner, corner * rate)
        f_low = direction * (x_a - x1) - corner
        f_high = roots.position_residual(roots.ROOT_BAND, x_b, t_end, args)
        t_e = roots.locate_time(roots.ROOT_BAND, t_piece, t_end, f_low, f_high, args, motion_code, params,
                                tt, xx, vv, aa, slots)
        if not (t_e == t_e):
            return t_e, x1, v1_a, x_a, v_a, a_a, spring_a, force_a, parallel_a, work, dissipation
        x_e, v_e, a_e = motion_state_called(t_e, motion_code, params, tt, xx, vv, aa)
        x1_e = (x1 + 0.5 * (t_e - t_piece) * w + rate * (t_e - t_piece) * x_e) / (1.0 + rate * (t_e - t_piece))
    spring_e = spring_of(gas_on, x_e - x1_e, yield_force, stiffness, slots)
    force_e = spring_e + mass * a_e
    parallel_e = parallel_force(x_e, v_e, slots) if parallel_on else 0.0
    v1_e = spring_e / preyield_damping
    h = t_e - t_piece
    work += 0.5 * (power(force_a, parallel_a, v_a, parallel_on) + power(force_e, parallel_e, v_e, parallel_on)) * h
    dissipation += 0.5 * (spring_a * v1_a + spring_e * v1_e) * h
    return t_e, x1_e, v1_e, x_e, v_e, a_e, spring_e, force_e, parallel_e, work, dissipation


@called_kernel
def flow_step_constants(regular, slow_on, h, stiffness, damping, yield_force, k1_full, inverse_k1_full, beta_full,
                        inverse_yield_full):
    """``(K1, 1 / K1, beta, 1 / F_y)`` of a bilinear flow step of ``h`` s (:func:`solve_flow_step`'s constants).

    A regular step takes the run's full-step values; where a lag or the temperature moves F_y or
    c every step (``slow_on``) the step's own beta and 1 / F_y (a division each, not a solve).
    """
    if regular:
        k1, inverse_k1 = k1_full, inverse_k1_full
        beta = damping * inverse_k1_full if slow_on else beta_full
    else:
        k1 = 0.5 * stiffness * h
        inverse_k1 = 1.0 / k1
        beta = damping * inverse_k1
    inverse_yield = (1.0 / yield_force if yield_force > 0.0 else 0.0) if slow_on else inverse_yield_full
    return k1, inverse_k1, beta, inverse_yield


@called_kernel
def power(force, parallel, velocity, parallel_on):
    """Power of the piston force (W): ``(F + F_p) v``, or ``F v`` where the parallel hook is off."""
    if parallel_on:
        return (force + parallel) * velocity
    return force * velocity


@called_kernel
def damping_at_switch(damping_now, damping_reference, damping_commanded):
    """(damping now, reference damping) in N s/m after a field switch commands ``damping_commanded``.

    The damping follows the control like F_y (``field_viscosity``); a thermal factor on the
    damping now is kept.
    """
    if damping_commanded == damping_reference:
        return damping_now, damping_reference
    if damping_now == damping_reference:
        return damping_commanded, damping_commanded
    return damping_now * (damping_commanded / damping_reference), damping_commanded


@kernel
def state_at_field_switch(mode, v1, spring_now, yield_command, damping, hedstrom_loss, transition_speed, inertia, creep,
                          slots):  # fmt: skip
    """(mode, damper velocity m/s, restarted) once a field switch commands ``yield_command`` (N).

    The algebraic state is re-solved under the new yield force: a locked damper whose spring
    force ``spring_now`` (N) exceeds it unlocks, a flowing one takes the flow velocity of its
    force or locks.  Only a fluid mass keeps the velocity continuous through a field step.
    ``restarted``: the flow velocity was re-solved, or a flowing damper locked (the predictor's
    history no longer applies: a locked step with gas reads it for spring forces, signed).
    """
    if mode == LOCKED:
        if abs(spring_now) <= yield_command:
            return mode, v1, False
        new_mode = 1 if spring_now > 0.0 else -1
        if not inertia:
            v1 = new_mode * flow_speed_of(creep, abs(spring_now), yield_command, damping, hedstrom_loss,
                                          transition_speed, slots)  # fmt: skip
        return new_mode, v1, True
    if inertia:
        return mode, v1, False
    if mode * spring_now > yield_command:
        return mode, mode * flow_speed_of(creep, mode * spring_now, yield_command, damping, hedstrom_loss,
                                          transition_speed, slots), True  # fmt: skip
    return LOCKED, 0.0, True


#: (sequential, history, latest, previous, earlier, value): the flow predictor's helpers' arguments.
PREDICTOR_ARGUMENTS = (types.boolean, types.int64, types.float64, types.float64, types.float64, types.float64)


@typed_called_kernel(*PREDICTOR_ARGUMENTS)
def predicted(sequential, history, latest, previous, earlier, fallback):
    """A full step's flow solution extrapolated from the last three (quadratic), else ``fallback``.

    ``sequential``: the step continues the sequence (whole, on the grid); ``history``: how many
    solutions the sequence holds.  A guess only: each solve converges from wherever it starts.
    """
    if sequential and history >= 3:
        return 3.0 * (latest - previous) + earlier
    if sequential and history == 2:
        return 2.0 * latest - previous
    return fallback


@typed_called_kernel(*PREDICTOR_ARGUMENTS)
def remembered(sequential, history, latest, previous, earlier, value):
    """(history, latest, previous, earlier) after a step solved to ``value``: kept in sequence, or restarted."""
    if sequential:
        return history + 1, value, latest, previous
    return 0, latest, previous, earlier


@inline_kernel
def locked_force_end(gas_on, sequential, history, latest, previous, earlier, extension, spring_start, yield_force,
                     stiffness, column, inertial_force):  # fmt: skip
    """(piston force N, and the predictor's history after it) at the end of a locked step of extension ``extension`` (m).

    The spring force plus ``inertial_force`` (the piston mass's, N).
    With gas, Newton starts from the quadratic predictor of the last locked steps' spring forces
    (N, signed; the history is the flow path's, which a lock, an unlock and a field switch's lock
    all restart): one or two evaluations (a log each; two where the piston is fast, ~1/3 of the
    steps at 0.025 m/s in the review's check), where the step start's force ``spring_start``
    would leave two or three.  On the bilinear spring the closed form, the history untouched.
    """
    if not gas_on:
        return spring_force(extension, yield_force, stiffness) + inertial_force, history, latest, previous, earlier
    spring_end = gas_spring_force_of(extension, yield_force, column,
                                     predicted(sequential, history, latest, previous, earlier, spring_start))
    history, latest, previous, earlier = remembered(sequential, history, latest, previous, earlier, spring_end)
    return spring_end + inertial_force, history, latest, previous, earlier


@called_kernel
def unlock_time(general, direction, t_piece, t_end, x1, x_b, corner, stiffness, yield_force, locate_events,
                motion_code, params, tt, xx, vv, aa, slots):  # fmt: skip
    """Time (s) a locked piece unlocks at, its spring pushing in ``direction`` past the corner by ``t_end``.

    Without field the damper is never held (the piece start); without event location the whole
    step is taken locked (the piece end); else the band's edge is located on the motion (the
    general path's extension band, the seed's closed-form corner).  NaN where the location failed.
    """
    if not yield_force > 0.0:
        return t_piece
    if locate_events == 0:
        return t_end
    if general:
        args = roots.pack(direction, t_piece, x1, 0.0, corner)
    else:
        args = roots.pack(direction, x1, stiffness, yield_force)
    kind = roots.ROOT_BAND if general else roots.ROOT_UNLOCK
    f_low = roots.event_residual(kind, t_piece, args, motion_code, params, tt, xx, vv, aa)
    if f_low >= 0.0:
        return t_piece
    f_high = roots.position_residual(kind, x_b, t_end, args)
    return roots.locate_time(kind, t_piece, t_end, f_low, f_high, args, motion_code, params, tt, xx, vv, aa, slots)


@inline_kernel
def general_step_start(h, lag_decay, lag_weight, yield_force, yield_command, damping_reference, theta, mode, x_a, a_a,
                       x1, v1, force_a, stiffness, mass, hedstrom_loss, transition_speed, slow_on, gas_on, inertia,
                       creep, slots):  # fmt: skip
    """(F_y, c, spring force, piston force, v1) at a general step's start, after the slow states' step.

    ``lag_decay``, ``lag_weight``: the lag's ``exp(-h / tau)`` and :func:`hooks.lag_start_weight`
    where the caller knows them (a full step's), else negative.

    The slow states are stepped outside the flow solve: the lag exactly (exponential over the
    step; with a driver's slew, its change saturated at first order), the temperature
    explicitly from the last step's heat.  The returned F_y is the step end's, which the flow
    solve and the lock test use.  A flowing step's start is re-solved algebraically (spring
    force and velocity, in closed form for the ideal valve, no bracketed solve) at the yield
    force of :func:`hooks.lag_start_weight`: the step start's own for a slow lag, so the
    trapezoid sees F_y where it is at each end (second order; the end value at both ends
    shifted the lag by half a step), the end's for a lag much shorter than the step, where F_y
    has jumped (as at a switch without a lag).  The damping follows the temperature at once
    (its time constant is minutes).  With a gas spring alone nothing moved, so the spring force
    is the piston force's (no nested solve).
    """
    yield_before = yield_force
    yield_force, damping = slow_states_at_step_start(h, lag_decay, yield_force, yield_command, damping_reference, theta,
                                                     slots)  # fmt: skip
    if gas_on and not slow_on:
        return yield_force, damping, force_a - mass * a_a, force_a, v1
    if slow_on and mode != LOCKED and not inertia:
        weight = lag_weight if lag_weight >= 0.0 else lag_start_weight(h, slots)
        yield_start = yield_force + weight * (yield_before - yield_force)
        spring_a = spring_of(gas_on, x_a - x1, yield_start, stiffness, slots)
        magnitude = mode * spring_a
        if hedstrom_loss <= 0.0:
            speed = damper_velocity_exact(magnitude, yield_start, damping) if magnitude > yield_start else 0.0
            v1 = mode * (speed + preyield_creep_speed(yield_start, damping, slots) if creep else speed)
        else:
            v1 = mode * flow_speed_of(creep, magnitude, yield_start, damping, hedstrom_loss, transition_speed, slots)
    else:
        spring_a = spring_of(gas_on, x_a - x1, yield_force, stiffness, slots)
    return yield_force, damping, spring_a, spring_a + mass * a_a, v1


@called_kernel
def joint_drive_end(h, locked, y_a, vy_a, rod_x_a, rod_v_a, rod_x_b, rod_v_b, spring_a, v1, spring_tangent, damping,
                    joint_mass, joint_stiffness, joint_damping, joint_ring_rate):  # fmt: skip
    """(y m, y' m/s) at a step's end of the fluid mass behind a compliant joint.

    ``m_j y'' = k_j (x - y) + c_j (x' - y') - kappa``: the theta method over the step of ``h`` s,
    implicit in the joint's own terms and in the column's force taken linear in ``y`` over the
    step: locked (x1 frozen), ``kappa_b = kappa_a + kappa' dy``; flowing, the spring in series with
    the valve's damping over the step, ``kappa_b = kappa_a + S (dy - h x1')`` with
    ``S = kappa' / (1 + kappa' h / 2 c)``.  The step's flow solve then meets the column's actual force
    with the valve's own nonlinearity (the linearisation's error is second order in ``h``, and the
    next step starts from the actual force).  ``theta`` is the trapezoidal rule's 1/2 wherever the
    ringing (``omega = sqrt((k_j + 2 k_c) / m_j)``) has at most a radian per step, and rises toward
    backward Euler's 1 beyond, ``1 - 1 / (2 omega h)``: a ringing the step cannot follow is damped
    rather than left to alternate undamped with the linearisation's error (which grows without
    bound for a light, undamped mass: a fit's point at 1 g went non-finite).  ``spring_tangent``:
    kappa' at the step start (N/m); ``damping``: c (N s/m); ``joint_mass`` (kg, > 0),
    ``joint_stiffness`` (N/m), ``joint_damping`` (N s/m), ``joint_ring_rate`` omega (rad/s); the rod's
    position and velocity at both ends.
    """
    if locked:
        slope = spring_tangent
        drift = 0.0
    else:
        slope = spring_tangent / (1.0 + 0.5 * spring_tangent * h / damping)
        drift = slope * h * v1
    ring_step = joint_ring_rate * h
    theta = 0.5 if ring_step <= 1.0 else 1.0 - 0.5 / ring_step
    # y' at the end is linear in the step dy: alpha dy + beta
    alpha = 1.0 / (theta * h)
    beta = -(1.0 - theta) / theta * vy_a
    imbalance_a = joint_stiffness * (rod_x_a - y_a) + joint_damping * (rod_v_a - vy_a) - spring_a
    driving = joint_stiffness * (rod_x_b - y_a) + joint_damping * rod_v_b - spring_a + drift
    delta = ((h * (1.0 - theta) * imbalance_a + h * theta * (driving - joint_damping * beta) - joint_mass * (beta - vy_a))
             / (joint_mass * alpha + h * theta * (joint_stiffness + slope + joint_damping * alpha)))
    return y_a + delta, alpha * delta + beta


@called_kernel
def field_switch_state(t, mode, x1, v1, x, a, yield_command, damping, mass, stiffness, hedstrom_loss, transition_speed,
                       gas_on, inertia, creep, n_events, events, slots):  # fmt: skip
    """(mode, v1, events logged, restarted, piston force N) after a field switch without a lag.

    The algebraic state re-solved under the new yield force (:func:`state_at_field_switch`), a mode
    change logged as a field step; ``x``, ``a``: the spring's driven end (m, m/s^2).
    """
    spring_now = spring_of(gas_on, x - x1, yield_command, stiffness, slots)
    new_mode, v1, restarted = state_at_field_switch(mode, v1, spring_now, yield_command, damping, hedstrom_loss,
                                                    transition_speed, inertia, creep, slots)  # fmt: skip
    if new_mode != mode:
        n_events = log_event(n_events, t, x1, mode, new_mode, layout.CAUSE_FIELD_STEP, events)
    return new_mode, v1, n_events, restarted, spring_now + mass * a


@called_kernel
def joint_constants(general, stiffness, slots):
    """(on, m_f kg, k_j N/m, c_j N s/m, column k N/m, ringing omega rad/s) of a fluid mass behind a compliant joint
    (the general path).

    The joint holds the share s of the locked damper's compliance 1 / 2k and the columns the rest,
    so the static locked stiffness stays 2k: ``k_j = 2 k / s``, each column ``k / (1 - s)``; ``c_j`` from
    the damping ratio of the ringing against the locked columns.  Off (the column ``k`` itself) for a
    share at or below ``layout.JOINT_RIGID_SHARE`` (the mass at the valve) or a massless joint (the seed).
    """
    if not (general and joint_on(slots)):
        return False, 0.0, 0.0, 0.0, stiffness, 0.0
    share = slots[layout.INERTIA_JOINT_SHARE]
    mass = slots[layout.INERTIA_FLUID_MASS]
    joint_stiffness = 2.0 * stiffness / share
    column = stiffness / (1.0 - share)
    damping = 2.0 * slots[layout.INERTIA_JOINT_DAMPING_RATIO] * math.sqrt((joint_stiffness + 2.0 * column) * mass)
    # the ringing against the joint and the locked columns, once per run rather than at every step
    return True, mass, joint_stiffness, damping, column, math.sqrt((joint_stiffness + 2.0 * column) / mass)


@called_kernel
def joint_step(t, t_end, mode, y_a, vy_a, ay_a, rod_x_a, rod_v_a, rod_x_b, rod_v_b, force_a, mass, x1, v1, yield_force,
               stiffness, damping, gas_on, column, joint_mass, joint_stiffness, joint_damping, joint_ring_rate,
               params):  # fmt: skip
    """The joint's mass at the step end (y, y', y''), its motion over the step written into ``params``.

    ``params[JOINT_MOTION:]`` becomes the motion of the step from ``t`` to ``t_end`` (a cubic Hermite
    through both ends, ``motion.MOTION_JOINT``), which the step's pieces and event searches then read
    in place of the piston's.  ``force_a`` is the step start's column force plus ``mass * ay_a``.
    """
    h = t_end - t
    spring_start = force_a - mass * ay_a
    tangent = spring_tangent_of(gas_on, y_a - x1, spring_start, yield_force, stiffness, column)
    y_b, vy_b = joint_drive_end(h, mode == LOCKED, y_a, vy_a, rod_x_a, rod_v_a, rod_x_b, rod_v_b, spring_start, v1,
                                tangent, damping, joint_mass, joint_stiffness, joint_damping, joint_ring_rate)  # fmt: skip
    acceleration = (vy_b - vy_a) / h
    params[JOINT_MOTION], params[JOINT_MOTION + 1], params[JOINT_MOTION + 2], params[JOINT_MOTION + 3] = t, t_end, y_a, y_b
    params[JOINT_MOTION + 4], params[JOINT_MOTION + 5], params[JOINT_MOTION + 6] = vy_a, vy_b, acceleration
    return y_b, vy_b, acceleration


@called_kernel
def joint_rod_work(work_before, h, rod_x_a, rod_v_a, rod_a_a, rod_x_b, rod_v_b, rod_a_b, y_a, vy_a, y_b, vy_b, mass,
                   joint_stiffness, joint_damping, slots):  # fmt: skip
    """(work J, |rod force| N at the end) after a step of ``h`` s with a compliant fluid joint: the rod's trapezoid.

    The rod carries the piston mass's force, the joint's ``k_j (x - y) + c_j (x' - y')`` and the parallel forces.
    """
    force_a = (mass * rod_a_a + joint_stiffness * (rod_x_a - y_a) + joint_damping * (rod_v_a - vy_a)
               + parallel_force(rod_x_a, rod_v_a, slots))
    force_b = (mass * rod_a_b + joint_stiffness * (rod_x_b - y_b) + joint_damping * (rod_v_b - vy_b)
               + parallel_force(rod_x_b, rod_v_b, slots))
    return work_before + 0.5 * (force_a * rod_v_a + force_b * rod_v_b) * h, abs(force_b)


@kernel
def discovered_start(discovered, t, x, v, mode, yield_command, slots):
    """The discovered force's state at the start (which counts as a piston reversal).

    Returns (time of the last reversal s, last sample time s, lagged control, last sample's
    force N, force rate N/s, discovered force N); zeros where the term is off.
    """
    control_lagged = control_of(yield_command, slots) if discovered else 0.0
    extra = discovered_force(t, x, v, mode, 0.0, control_lagged, control_lagged, 0.0, slots) if discovered else 0.0
    return t, t, control_lagged, 0.0, 0.0, extra


@called_kernel
def needs_hooks(slots):
    """True where any hook of ``slots`` is on: the loop's hooks' half runs, else the seed model's."""
    parallel_on, slow_on, gas_on, fluid_mass = hook_flags(slots)
    creep_on = slots[layout.PREYIELD_VISCOSITY_RATIO] > 0.0
    # the discovered force rides on the parallel hook's branches (its own flag inside)
    return parallel_on or slow_on or gas_on or fluid_mass > 0.0 or creep_on or joint_on(slots) or discovered_on(slots)


@nogil_kernel
def run_lock_logic(
    t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, stop_damping, yield_force_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    x1_initial, max_switches_per_step, locate_events, slots,
    out, events, summary,
):  # fmt: skip
    """Integrate the model with lock logic from ``t_start`` to ``stop_t[-1]``: the one step loop.

    Parameters
    ----------
    t_start, dt : float
        Start time and fixed step, s.
    motion_code, params, tt, xx, vv, aa
        The prescribed motion (see :func:`motion_state`).
    stop_t : float64[n_stops]
        Sorted times the integrator lands on exactly (samples, field switches,
        loop-area window, end), s; the last is the end time.
    stop_code : int64[n_stops]
        Bit mask of ``layout.STOP_*`` per stop.
    stop_yield_force : float64[n_stops]
        Commanded yield force from a STOP_FIELD stop on, N.
    stop_damping : float64[n_stops]
        Damping ``c`` from a STOP_FIELD stop on, N s/m (a post-yield viscosity that follows
        the control, the valve route of ``field_viscosity``; ``damping`` everywhere without it).
    yield_force_initial, damping, stiffness, mass : float
        ``F_y`` at the start (N), ``c`` at the start (N s/m), ``k`` (N/m), ``m`` (kg).
    hedstrom_loss, transition_speed : float
        Dynamic-Hedstrom ``d`` and ``u_c`` (m/s); ``d = 0`` ideal (the valve hook).
    x1_initial : float
        Damper displacement at the start, m.
    max_switches_per_step : int
        Mode changes allowed inside one step before CHATTERING is reported.
    locate_events : int
        1 to locate unlock and flow reversal inside the step (the product);
        0 to switch only at step ends (for convergence studies only).
    slots : float64[layout.N_SLOTS]
        The effect hooks' blocks (:mod:`hybridsim.kernels.hooks`); zeros: the seed model.
    out : float64[n_samples, N_OUT]
        Filled at the STOP_SAMPLE stops, in order.
    events : float64[capacity, N_EVENT]
        Event log, one row per mode change; rows past the capacity are counted, not written.
    summary : float64[N_SUMMARY]
        Work/dissipation at the window ends, flow-solve iterations, peak force, temperature rise.

    Returns
    -------
    status : int
    n_events : int
    n_steps : int
        Substeps taken (fixed steps, plus the extra pieces cut by stops).
    time : float
        Time reached (the end, or where the status arose), s.
    """
    # the general path: a state-dependent spring, damping or yield force, or a fluid mass -- the step
    # start's slow states; with gas or a fluid mass the flow step solved in the force (or the velocity),
    # events on the extension; on the bilinear spring the seed's flow solve with the step's F_y and c.
    # The loop is built twice from one source (_step_loop_for): once for any hook (the path decided at
    # run time), once for the seed model, whose hook code numba drops before typing it.  Each half is
    # a kernel of its own, so the Python layer calls the one it needs (a first run compiles only that
    # one) and a second process can compile one half while this one compiles the other
    # (hybridsim.app.warm).
    hooked = needs_hooks(slots)
    if hooked:
        return run_hooked_loop(t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, stop_yield_force,
            stop_damping, yield_force_initial, damping, stiffness, mass, hedstrom_loss, transition_speed, x1_initial,
            max_switches_per_step, locate_events, slots, out, events, summary)  # fmt: skip
    return run_seed_loop(t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, stop_yield_force, stop_damping,
        yield_force_initial, damping, stiffness, mass, hedstrom_loss, transition_speed, x1_initial, max_switches_per_step,
        locate_events, slots, out, events, summary)  # fmt: skip


@nogil_kernel
def run_seed_loop(
    t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, stop_damping, yield_force_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    x1_initial, max_switches_per_step, locate_events, slots,
    out, events, summary,
):  # fmt: skip
    """The seed half of :func:`run_lock_logic`: the loop built without the hooks' code.

    :func:`run_lock_logic` calls this or :func:`run_hooked_loop`, as
    :func:`needs_hooks` says; so does the Python layer, which then compiles
    only the half a run needs.  Each is its own cached kernel, so that two
    processes can compile the two halves at once (:mod:`hybridsim.app.warm`).
    Called with hooks on, it ignores them: it runs the seed model.
    """
    return _seed_step_loop(False, t_start, dt, motion_code, params, tt, xx, vv, aa, stop_t, stop_code, stop_yield_force, stop_damping,
        yield_force_initial, damping, stiffness, mass, hedstrom_loss, transition_speed, x1_initial, max_switches_per_step,
        locate_events, slots, out, events, summary)  # fmt: skip


@nogil_kernel
def run_hooked_loop(
    t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, stop_damping, yield_force_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    x1_initial, max_switches_per_step, locate_events, slots,
    out, events, summary,
):  # fmt: skip
    """The hooks' half of :func:`run_lock_logic` (see :func:`run_seed_loop`); any hooks, or none."""
    _, slow_on, gas_on, fluid_mass = hook_flags(slots)
    general = slow_on or gas_on or fluid_mass > 0.0 or joint_on(slots)
    motion = np.zeros(N_MOTION_PARAMS)  # the caller's motion, with room for a compliant fluid joint's step
    motion[:params.size] = params
    return _hooked_step_loop(general, t_start, dt, motion_code, motion, tt, xx, vv, aa, stop_t, stop_code, stop_yield_force, stop_damping,
        yield_force_initial, damping, stiffness, mass, hedstrom_loss, transition_speed, x1_initial, max_switches_per_step,
        locate_events, slots, out, events, summary)  # fmt: skip


def loop_for(slots):
    """The trampoline kernel a run with ``slots`` calls: :func:`run_hooked_loop` or :func:`run_seed_loop`.

    Python, for the Python layer and the batch loop: they call the half a run
    needs, so a first run compiles only that one (:func:`run_lock_logic`
    chooses the same way, inside numba, and compiles both).
    """
    return run_hooked_loop if needs_hooks(slots) else run_seed_loop


def _step_loop_for(hooked):
    """The fused step loop of :func:`run_lock_logic`, with the hooks' code (``hooked``) or without.

    ``hooked`` is a closure constant, and numba prunes a branch on a closure
    constant before it types or inlines anything: so every block a hook needs
    sits under ``if hooked and ...`` (or ``seed_only or ...``), and the seed
    model's loop is typed, inlined and compiled without them (12 CPU s cold
    against 27 for the hooks' loop).  A branch on a literal-typed argument is
    not pruned by numba, only folded by LLVM after the whole body was typed,
    which is why the flags are not arguments.  numba keys a closure's cache
    entry by its cell contents, so the two loops are cached apart.
    """
    seed_only = not hooked

    @loop_kernel
    def _step_loop(
        general, t_start, dt, motion_code, params, tt, xx, vv, aa,
        stop_t, stop_code, stop_yield_force, stop_damping, yield_force_initial,
        damping, stiffness, mass, hedstrom_loss, transition_speed,
        x1_initial, max_switches_per_step, locate_events, slots,
        out, events, summary,
    ):  # fmt: skip
        """The fused step loop of :func:`run_lock_logic`.

        ``general``: the general path (the literal False in the seed model's loop).  The
        parallel-force hook is on wherever the hooks are (``hooked``).  ``params`` (the hooks' loop's) has
        room for a compliant fluid joint's step (``motion.N_MOTION_PARAMS``).  Only per-step helpers
        where a call costs time are IR-inlined; the rest is called (``jit.called_kernel``, LLVM
        inlines the small ones).
        """
        fy = yield_force_initial
        fy_command = yield_force_initial
        c = damping
        theta = 0.0
        _, slow_on, gas_on, fluid_mass = hook_flags(slots)
        # on the seed path these fold to constants
        slow_on = general and slow_on
        gas_on = general and gas_on
        inertia = general and fluid_mass > 0.0
        # pre-yield flow (the locked damper creeps), on the seed's flow solver or the general one;
        # a fluid mass keeps its own rigid stick
        creep = hooked and slots[layout.PREYIELD_VISCOSITY_RATIO] > 0.0 and not inertia
        discovered = hooked and discovered_on(slots)
        # with a fluid mass behind a compliant joint, x_a, v_a, a_a (and x_b, v_b, a_b) are that mass's, rod_* the piston's
        joint, joint_mass, joint_stiffness, joint_damping, k, joint_ring_rate = (
            joint_constants(general, stiffness, slots) if hooked else (False, 0.0, 0.0, 0.0, stiffness, 0.0))
        x1 = x1_initial
        t = t_start
        x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
        spring_a = spring_of(gas_on, x - x1, fy, k, slots)
        v1 = 0.0
        mode = LOCKED
        if abs(spring_a) > fy or (fy <= 0.0 and spring_a != 0.0):
            mode = 1 if spring_a > 0.0 else -1
            if seed_only or not inertia:  # the algebraic velocity starts consistent with the force
                v1 = mode * flow_speed_of(creep, abs(spring_a), fy, c, hedstrom_loss, transition_speed, slots)
        excess_guess = 0.0
        # the last three flow solutions of full steps: a quadratic predictor (y = |F| / F_y - 1 on the
        # seed's solve, |F| in N on the gas spring's and on a fluid mass's valve)
        history = 0
        y_1 = y_2 = y_3 = 0.0
        # a fluid mass: the valve force at the last slipping piece's end, and the v1, F_y, c it was solved with;
        # gas: the spring's extension at F_y (gas_corner), that F_y, and the column's constants (read where gas is on)
        chi_end = chi_velocity = chi_yield_force = chi_damping = math.nan
        corner_gas, corner_yield_force, column = 0.0, math.nan, gas_column(k, slots)
        rotate = motion_code == MOTION_SINE
        cos_step = math.cos(params[1] * dt) if rotate else 1.0
        sin_step = math.sin(params[1] * dt) if rotate else 0.0
        sin_phase = math.sin(params[1] * t + params[2]) if rotate else 0.0
        cos_phase = math.cos(params[1] * t + params[2]) if rotate else 1.0
        rotations = 0
        x_a, v_a, a_a = rod_x, rod_v, rod_a = x, v, a  # a joint starts relaxed, its mass moving with the piston
        force_a = spring_a + mass * a_a
        parallel_a = parallel_force(x_a, v_a, slots) if hooked else 0.0
        t_reversal, sample_t, control_lagged, sample_force, force_rate, extra_a = discovered_start(
            discovered, t, x, v, mode, fy_command, slots)
        k1_full = 0.5 * k * dt
        lag_decay = math.exp(-dt / slots[layout.SLOW_FIELD_LAG]) if hooked and slow_on else 1.0  # a full step's (0 without a lag)
        lag_weight = lag_start_weight(dt, slots) if hooked and slow_on else 0.0  # a full step's (an expm1: not every step)
        inverse_k1_full = 1.0 / k1_full
        beta_full = damping * inverse_k1_full
        inverse_fy = 1.0 / fy if fy > 0.0 else 0.0
        work = dissipation = peak = 0.0  # J, J, N
        n_events = n_steps = n_samples = newton_total = flow_solves = 0
        n_stops, next_stop, grid_index, snap, regular_tolerance = stop_cursor(stop_t, dt)

        while True:
            # ---- everything at this instant: field switch first (right-continuous), then records
            while next_stop < n_stops and stop_t[next_stop] <= t + snap:
                code = stop_code[next_stop]
                if code & layout.STOP_FIELD:
                    fy_command = stop_yield_force[next_stop]
                    c, damping = damping_at_switch(c, damping, stop_damping[next_stop])
                    beta_full = damping * inverse_k1_full
                if code & layout.STOP_FIELD and not slots[layout.SLOW_FIELD_LAG] > 0.0:
                    # the algebraic state is re-solved under the new yield force (a lag moves it at step start)
                    x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
                    x, a = (x_a, a_a) if hooked and joint else (x, a)  # the spring's end: the joint's mass
                    mode, v1, n_events, restarted, force_a = field_switch_state(
                        t, mode, x1, v1, x, a, fy_command, c, mass, k, hedstrom_loss, transition_speed, gas_on, inertia,
                        creep, n_events, events, slots)  # fmt: skip
                    excess_guess, history = (0.0, 0) if restarted else (excess_guess, history)
                    fy, inverse_fy = fy_command, (1.0 / fy_command if fy_command > 0.0 else 0.0)
                record_window(code, summary, work, dissipation)
                if code & layout.STOP_SAMPLE:
                    x, v, a = motion_state_called(t, motion_code, params, tt, xx, vv, aa)
                    force_now = (mass * a + joint_stiffness * (x - x_a) + joint_damping * (v - v_a) if hooked and joint
                                 else spring_of(gas_on, x - x1, fy, k, slots) + mass * a)
                    force_now += parallel_force(x, v, slots) if hooked else 0.0
                    if hooked and discovered:
                        force_now, sample_force, sample_t, force_rate = discovered_at_sample(
                            t, x, v, mode, force_now, n_samples > 0, sample_force, sample_t, t_reversal, fy_command,
                            control_lagged, slots)  # fmt: skip
                    n_samples = record_sample(out, n_samples, t, x, v, a, x1, v1, force_now, fy, mode, work, dissipation)
                next_stop += 1
            if next_stop >= n_stops:
                break

            # ---- the next step: to the next grid point, or to the next stop if that comes first
            t_end, grid_index = next_step_end(t_start, dt, grid_index, stop_t[next_stop], snap)
            n_steps += 1
            full_step = abs(t_end - t - dt) <= regular_tolerance
            if rotate:
                sin_phase, cos_phase, rotations = sine_advance(
                    sin_phase, cos_phase, t_end, rotations, full_step, cos_step, sin_step, params
                )
                x_b, v_b, a_b = sine_state(sin_phase, cos_phase, params)
            else:
                x_b, v_b, a_b = sampled_state(t_end, tt, xx, vv, aa)
            if hooked and general:
                fy, c, spring_a, force_a, v1 = general_step_start(
                    t_end - t, lag_decay if full_step else -1.0, lag_weight if full_step else -1.0, fy, fy_command, damping,
                    theta, mode, x_a, a_a, x1, v1, force_a, k, mass, hedstrom_loss, transition_speed, slow_on, gas_on,
                    inertia, creep, slots)  # fmt: skip
            dissipation_before = dissipation
            v_step, rod_x_b, rod_v_b, rod_a_b, work_before = rod_v, x_b, v_b, a_b, work
            if hooked and joint:  # the joint's mass steps first; the step then runs on its motion
                x_b, v_b, a_b = joint_step(t, t_end, mode, x_a, v_a, a_a, rod_x, rod_v, x_b, v_b, force_a, mass, x1, v1, fy,
                    k, c, gas_on, column, joint_mass, joint_stiffness, joint_damping, joint_ring_rate, params)  # fmt: skip
            step_code = MOTION_JOINT if hooked and joint else motion_code  # (the arrays stay: a phi of them costs 2x)

            # ---- one step, possibly cut into pieces by events
            switches = 0
            t_piece = t
            while t_piece < t_end:
                if mode == LOCKED:
                    if hooked and creep:
                        # x1 creeps to the step end, or to the unlock (then taken below, at once)
                        # (only the hooks' loop has this block, and there the parallel hook is on: the literal True)
                        (t_piece, x1, v1, x_a, v_a, a_a, spring_a, force_a, parallel_a, work, dissipation) = creep_piece(
                            t_piece, t_end, x1, x_a, v_a, a_a, spring_a, force_a, parallel_a, x_b, v_b, a_b, fy, c, k, mass,
                            work, dissipation, locate_events, True, gas_on, slots,
                            step_code, params, tt, xx, vv, aa)  # fmt: skip
                        if not (t_piece == t_piece):
                            return EVENT_LOCATION_FAILED, n_events, n_steps, t_end
                        if t_piece >= t_end:
                            continue
                    if hooked and gas_on:
                        corner_gas, corner_yield_force = gas_corner(fy, corner_yield_force, corner_gas, k, slots)
                    corner = corner_gas if hooked and gas_on else 0.5 * fy / k
                    d_end = x_b - x1
                    if (fy > 0.0 and abs(d_end) <= corner) or (fy <= 0.0 and d_end == 0.0):
                        # locked through the rest of the step (x1 frozen): the common case
                        force_b, history, y_1, y_2, y_3 = locked_force_end(
                            gas_on, t_piece == t and full_step, history, y_1, y_2, y_3, d_end, spring_a, fy, k, column, mass * a_b)
                        parallel_b = parallel_force(x_b, v_b, slots) if hooked else 0.0
                        work += 0.5 * (power(force_a, parallel_a, v_a, hooked)
                                       + power(force_b, parallel_b, v_b, hooked)) * (t_end - t_piece)
                        t_piece = t_end
                        x_a, v_a, a_a, force_a, parallel_a = x_b, v_b, a_b, force_b, parallel_b
                        continue
                    direction = 1 if d_end > 0.0 else -1
                    t_event = unlock_time(general, direction, t_piece, t_end, x1, x_b, corner, k, fy, locate_events,
                                          step_code, params, tt, xx, vv, aa, slots)  # fmt: skip
                    if not (t_event == t_event):
                        return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                    if t_event > t_piece:
                        # locked up to the unlock
                        x_e, v_e, a_e = ((x_b, v_b, a_b) if t_event == t_end else
                                         motion_state_called(t_event, step_code, params, tt, xx, vv, aa))
                        force_e = spring_of(gas_on, x_e - x1, fy, k, slots) + mass * a_e
                        parallel_e = parallel_force(x_e, v_e, slots) if hooked else 0.0
                        work += 0.5 * (power(force_a, parallel_a, v_a, hooked)
                                       + power(force_e, parallel_e, v_e, hooked)) * (t_event - t_piece)
                        t_piece = t_event
                        x_a, v_a, a_a, force_a, parallel_a = x_e, v_e, a_e, force_e, parallel_e
                    n_events = log_event(n_events, t_piece, x1, LOCKED, direction, layout.CAUSE_UNLOCK, events)
                    mode = direction
                    v1 = direction * preyield_creep_speed(fy, c, slots) if hooked and creep else 0.0
                    excess_guess, history = 0.0, 0
                    switches += 1
                elif hooked and inertia:
                    # chi(v1) from the last piece where nothing it depends on changed since; the end valve force
                    # from the quadratic predictor of the last full steps' (N), as on the gas spring's flow path
                    chi_start = chi_end if (v1 == chi_velocity and fy == chi_yield_force and c == chi_damping) else math.nan
                    sequential = t_piece == t and abs(t_end - t_piece - dt) <= snap
                    valve_guess = predicted(sequential, history, y_1, y_2, y_3, 0.0)
                    (iterations, t_piece, x1, v1, new_mode, spring_a, force_a, parallel_a, x_a, v_a, a_a, work_piece,
                     dissipation_piece, stuck, chi_end) = inertia_piece(
                        mode, t_piece, t_end, x1, v1, spring_a, force_a, parallel_a, x_a, v_a, x_b, v_b, a_b, fy, c, k,
                        mass, hedstrom_loss, transition_speed, column, locate_events, chi_start, valve_guess,
                        slots, step_code, params, tt, xx, vv, aa)  # fmt: skip
                    chi_velocity, chi_yield_force, chi_damping = v1, fy, c
                    work += work_piece
                    dissipation += dissipation_piece
                    newton_total += iterations
                    flow_solves += 1 - stuck
                    history, y_1, y_2, y_3 = remembered(sequential and not stuck, history, y_1, y_2, y_3, abs(chi_end))
                    if stuck:
                        if new_mode != mode:
                            n_events = log_event(n_events, t_piece, x1, mode, new_mode, layout.CAUSE_FLOW_REVERSAL, events)
                        mode = new_mode
                        switches += 1
                else:
                    h = t_end - t_piece
                    driving = 0.0
                    magnitude = speed = 0.0
                    iterations = 0
                    creep_speed = preyield_creep_speed(fy, c, slots) if hooked and creep else 0.0
                    # a whole step, possibly stretched onto a stop: it continues the predictor's sequence
                    sequential = t_piece == t and abs(h - dt) <= snap
                    if hooked and gas_on:
                        # the gas spring's general flow solve (with creep the Bingham part u = v1 - s v_y; x1 moves s v_y h),
                        # from the predictor of the last full steps' forces (N on this path), else the step start's
                        corner_gas, corner_yield_force = gas_corner(fy, corner_yield_force, corner_gas, k, slots)
                        magnitude, speed, iterations = solve_flow_general(
                            mode, x_b, x1 + mode * creep_speed * h, v1 - mode * creep_speed, h, fy, c, k, hedstrom_loss,
                            transition_speed, predicted(sequential, history, y_1, y_2, y_3, mode * spring_a),
                            corner_gas, column, slots)  # fmt: skip
                        if iterations == -2:
                            return SOLVE_FAILED, n_events, n_steps, t_piece
                        flowing = iterations > 0
                        history, y_1, y_2, y_3 = remembered(sequential and flowing, history, y_1, y_2, y_3, magnitude)
                    else:
                        # the bilinear spring: the seed's flow solve, with the step's F_y and c (a lag, a temperature)
                        regular = full_step and t_piece == t
                        damping_now = c if hooked and general else damping  # equal on the seed path; c follows the temperature
                        k1, inverse_k1, beta, inverse_yield = flow_step_constants(
                            regular, slow_on, h, k, damping_now, fy, k1_full, inverse_k1_full, beta_full, inverse_fy)
                        driving = mode * (k * (x_b - x1 - 0.5 * h * (v1 + mode * creep_speed if hooked and creep else v1))) + 0.5 * fy
                        flowing = driving > fy
                        if flowing:
                            excess_guess = predicted(sequential, history, y_1, y_2, y_3, excess_guess)
                            magnitude, speed, excess_guess, iterations = solve_flow_step(
                                driving, k1, inverse_k1, beta, fy, inverse_yield, damping_now, hedstrom_loss,
                                transition_speed, excess_guess)  # fmt: skip
                            history, y_1, y_2, y_3 = remembered(sequential, history, y_1, y_2, y_3, excess_guess)
                            if iterations < 0:
                                return SOLVE_FAILED, n_events, n_steps, t_piece
                    spring_start = spring_a if hooked and general else force_a - mass * a_a
                    if flowing:
                        newton_total += iterations
                        flow_solves += 1
                        v1_b = mode * (speed + creep_speed) if hooked and creep else mode * speed
                        x1_b = x1 + 0.5 * h * (v1 + v1_b)
                        spring_b = mode * magnitude
                        force_b = spring_b + mass * a_b
                        parallel_b = parallel_force(x_b, v_b, slots) if hooked else 0.0
                        work += 0.5 * (power(force_a, parallel_a, v_a, hooked) + power(force_b, parallel_b, v_b, hooked)) * h
                        dissipation += 0.5 * (spring_start * v1 + spring_b * v1_b) * h
                        x1, v1, t_piece = x1_b, v1_b, t_end
                        x_a, v_a, a_a, force_a, spring_a, parallel_a = x_b, v_b, a_b, force_b, spring_b, parallel_b
                    else:
                        # ---- flow reversal inside this piece: the damper locks there
                        t_event = t_end
                        if locate_events != 0:
                            kind = roots.ROOT_BAND if hooked and gas_on else roots.ROOT_REVERSAL
                            if hooked and gas_on:
                                # the spring's extension at F_y: this piece's flow solve has just brought it up to date
                                args = roots.pack(mode, t_piece, x1, v1 + mode * creep_speed, corner_gas)
                            else:
                                args = roots.pack(mode, t_piece, x1, v1 + mode * creep_speed if hooked and creep else v1, k, fy)
                            f_low = roots.event_residual(kind, t_piece, args, step_code, params, tt, xx, vv, aa)
                            if f_low <= 0.0:
                                t_event = t_piece
                            else:
                                f_high = roots.position_residual(kind, x_b, t_end, args) if hooked and gas_on else driving - fy
                                t_event = roots.locate_time(kind, t_piece, t_end, f_low, f_high, args, step_code, params,
                                                            tt, xx, vv, aa, slots)
                                if not (t_event == t_event):
                                    return EVENT_LOCATION_FAILED, n_events, n_steps, t_piece
                        h = t_event - t_piece
                        x_e, v_e, a_e = motion_state_called(t_event, step_code, params, tt, xx, vv, aa)
                        x1 = x1 + 0.5 * h * (v1 + mode * creep_speed) if hooked and creep else x1 + 0.5 * h * v1
                        spring_e = spring_of(gas_on, x_e - x1, fy, k, slots)
                        # the seed path's work takes the lock force s F_y itself (equal to spring_e up to rounding)
                        force_e = (spring_e if hooked and general else mode * fy) + mass * a_e
                        parallel_e = parallel_force(x_e, v_e, slots) if hooked else 0.0
                        work += 0.5 * (power(force_a, parallel_a, v_a, hooked) + power(force_e, parallel_e, v_e, hooked)) * h
                        dissipation += 0.5 * (spring_start * v1 + fy * creep_speed) * h
                        v1, t_piece = 0.0, t_event
                        x_a, v_a, a_a, spring_a, parallel_a = x_e, v_e, a_e, spring_e, parallel_e
                        force_a = spring_e + mass * a_e
                        n_events = log_event(n_events, t_piece, x1, mode, LOCKED, layout.CAUSE_FLOW_REVERSAL, events)
                        mode, history = LOCKED, 0
                        switches += 1
                if switches > max_switches_per_step:
                    summary[layout.SUM_NEWTON_ITERATIONS] = newton_total
                    summary[layout.SUM_FLOW_SOLVES] = flow_solves
                    return CHATTERING, n_events, n_steps, t_piece
            if hooked and general:
                theta = temperature_after_step(theta, dissipation - dissipation_before, t_end - t, slots)
            force_total = abs(force_a + parallel_a) if hooked else abs(force_a)
            if hooked and joint:  # the rod's work (the pieces' was the column's, at the joint's mass)
                work, force_total = joint_rod_work(work_before, t_end - t, rod_x, rod_v, rod_a, rod_x_b, rod_v_b, rod_a_b,
                    params[JOINT_MOTION + 2], params[JOINT_MOTION + 4], x_a, v_a, mass, joint_stiffness, joint_damping, slots)  # fmt: skip
            if hooked and discovered:
                t_reversal, control_lagged, extra_a, work = discovered_step_end(
                    t, t_end, rod_x_b, v_step, rod_v_b, mode, t_reversal, fy_command, control_lagged, force_rate, extra_a, work, slots)
            rod_x, rod_v, rod_a = rod_x_b, rod_v_b, rod_a_b
            t = t_end
            if force_total > peak:
                peak = force_total
            if not (x1 == x1 and v1 == v1 and abs(x1) < 1e30 and abs(v1) < 1e30 and force_a == force_a):
                return NONFINITE, n_events, n_steps, t

        summary[layout.SUM_NEWTON_ITERATIONS] = newton_total
        summary[layout.SUM_FLOW_SOLVES] = flow_solves
        summary[layout.SUM_PEAK_FORCE] = peak
        summary[layout.SUM_TEMPERATURE_RISE] = theta
        return SUCCESS, n_events, n_steps, t

    return _step_loop


_seed_step_loop = _step_loop_for(False)
_hooked_step_loop = _step_loop_for(True)
