"""The effect hooks of the lock-logic step loop (numba): the physics an extension array switches on.

Each hook reads its block of ``slots`` (offsets in :mod:`hybridsim.kernels.layout`);
a block of zeros is the seed model, and the step loop
(:func:`hybridsim.kernels.lock.run_lock_logic`) asks :func:`hook_flags` once
which hooks are on.  The hooks (``docs/design.md``, "Kernel hooks"):

* **parallel** -- piston forces in parallel with the fluid path, on the prescribed
  piston motion: ``F_p = preload + c_p v + (F_c + F_b exp(-|v| / v_s)) v / sqrt(v^2 + v_r^2) + F_g(x)``
  (a Coulomb friction with a Stribeck breakaway excess ``F_b``) with the polytropic gas spring
  ``F_g = (k_g L / n) ((1 - x / L)^-n - 1)`` (:func:`parallel_force`,
  :func:`gas_spring_parallel_force`); added to the output force and to the work in the loop.
* **slow** -- slow states stepped at step start: the yield force following the
  command through ``tau F_y' = F_y,cmd - F_y`` (exact exponential per step; with a driver's
  slew time ``T`` per kN the step's change saturates smoothly at ``h / T`` kN), and a
  fluid temperature rise ``C theta' = P - G theta`` with ``c = c0 exp(-b theta)``
  (:func:`slow_states_at_step_start`, :func:`temperature_after_step`).
* **spring** -- the fluid column with entrained gas: each column's compliance is
  the liquid's plus a polytropic gas's at the column pressure ``p0 + f / A``,
  ``d_col(f) = f (1 - phi) / k + phi V_c / (n A) ln(1 + f / (A p0))``; the bilinear
  structure of seed eq. 6 stays (:func:`spring_extension`, :func:`spring`).
* **inertia** -- the fluid mass ``m_f`` between spring and valve,
  ``m_f v' = kappa(x - x1) - chi(v)``: its trapezoidal residual is
  :func:`inertia_residual` (the step solve is in the lock kernel).
* **preyield** -- a finite pre-yield viscosity ``c_pre = c / r``: the locked damper creeps,
  ``c_pre x1' = kappa(x - x1)``, and beyond yield the Bingham velocity is shifted by the creep
  speed at yield, ``x1' = s F_y / c_pre + chi^-1(kappa)`` (:func:`preyield_creep_speed`; the
  creeping piece is in the lock kernel).
* **discovered** -- a force in parallel with the fluid path, linear in the coefficients
  of :data:`hybridsim.kernels.layout.DISCOVERED_TERMS` over features of the kernel's own
  state: the motion, the control, the lock mode, the time since the last piston reversal,
  the force rate (:func:`discovered_force`; the state is stepped by :func:`discovered_step_end`).
* The valve modification (dynamic Hedstrom) needs no slots: it is a field of the
  damper parameters.  The measurement-channel transform is applied in Python.
"""

from __future__ import annotations

import math

from hybridsim.kernels import layout
from hybridsim.kernels.jit import called_kernel, inline_kernel, kernel
from hybridsim.kernels.valve import damper_force, spring_force

MAX_ITER = 200


@called_kernel
def hook_flags(slots):
    """(parallel on, slow states on, gas spring on, fluid mass at the valve kg) of an extension array.

    A fluid mass behind a compliant joint (``inertia.joint_compliance_share`` above
    :data:`layout.JOINT_RIGID_SHARE`) is not at the valve: 0 here (the step loop reads it apart).
    """
    parallel = (slots[layout.PARALLEL_COULOMB_FORCE] > 0.0 or slots[layout.PARALLEL_BREAKAWAY_FORCE] > 0.0
                or slots[layout.PARALLEL_VISCOUS] != 0.0
                or slots[layout.PARALLEL_PRELOAD] != 0.0 or slots[layout.PARALLEL_GAS_STIFFNESS] != 0.0)
    slow = slots[layout.SLOW_FIELD_LAG] > 0.0 or slots[layout.SLOW_THERMAL_COEFF] > 0.0
    valve_mass = slots[layout.INERTIA_FLUID_MASS] if slots[layout.INERTIA_JOINT_SHARE] <= layout.JOINT_RIGID_SHARE else 0.0
    return parallel, slow, slots[layout.SPRING_GAS_FRACTION] > 0.0, valve_mass


@called_kernel
def joint_on(slots):
    """Whether ``slots`` put a fluid mass behind a compliant joint (a share above ``layout.JOINT_RIGID_SHARE``
    and a mass: a massless joint is none, the effect's size 0 the seed model)."""
    return slots[layout.INERTIA_JOINT_SHARE] > layout.JOINT_RIGID_SHARE and slots[layout.INERTIA_FLUID_MASS] > 0.0


# --- parallel piston forces ---------------------------------------------------------------------


#: The gas spring's volume ratio V / V0 is held above this: a stroke that would squeeze the gas
#: to nothing meets a stiff but finite wall (kernels never raise), far beyond any real damper's.
GAS_VOLUME_FLOOR = 0.05


@called_kernel
def parallel_force(x, v, slots):
    """Force in parallel with the fluid path at piston position ``x`` (m) and velocity ``v`` (m/s), N."""
    force = slots[layout.PARALLEL_PRELOAD] + slots[layout.PARALLEL_VISCOUS] * v
    coulomb = slots[layout.PARALLEL_COULOMB_FORCE]
    breakaway = slots[layout.PARALLEL_BREAKAWAY_FORCE]
    if coulomb > 0.0 or breakaway > 0.0:
        speed = slots[layout.PARALLEL_COULOMB_SPEED]
        if breakaway > 0.0:
            # the Stribeck excess of the static over the sliding friction fades with the sliding speed
            coulomb += breakaway * math.exp(-abs(v) / slots[layout.PARALLEL_STRIBECK_SPEED])
        force += coulomb * v / math.sqrt(v * v + speed * speed)
    if slots[layout.PARALLEL_GAS_STIFFNESS] != 0.0:
        force += gas_spring_parallel_force(x, slots)
    return force


@inline_kernel
def gas_spring_parallel_force(x, slots):
    """Polytropic gas spring on the piston position ``x`` (m) less its mid-stroke force, N.

    ``F_g = (k_g L / n) ((1 - x / L)^-n - 1)``: a gas column of length ``L = V0 / A_rod``
    compressed by the rod as ``x`` grows, stiffness ``k_g`` at ``x = 0``; the linear
    spring ``k_g x`` as ``L -> inf``.  The mid-stroke charge force is the preload slot's.
    """
    stiffness = slots[layout.PARALLEL_GAS_STIFFNESS]
    length = slots[layout.PARALLEL_GAS_LENGTH]
    index = slots[layout.PARALLEL_GAS_POLYTROPIC]
    volume_ratio = max(1.0 - x / length, GAS_VOLUME_FLOOR)
    return stiffness * length / index * (volume_ratio ** (-index) - 1.0)


# --- pre-yield flow -------------------------------------------------------------------------------


@called_kernel
def preyield_creep_speed(yield_force, damping, slots):
    """Creep speed at yield ``F_y / c_pre = r F_y / c`` (m/s), by which flow is shifted; 0 when off."""
    ratio = slots[layout.PREYIELD_VISCOSITY_RATIO]
    if ratio <= 0.0 or yield_force <= 0.0:
        return 0.0
    return ratio * yield_force / damping


# --- slow states ----------------------------------------------------------------------------------

#: A field lag's remaining yield-force difference (N) below which the lag is over.
LAG_OVER_N = 1e-9
#: The force (N) a field lag's slew time is given per: the driver slews 1 kN in the slew time.
SLEW_FORCE_N = 1000.0


@inline_kernel
def slow_states_at_step_start(h, lag_decay, yield_force, yield_command, damping_reference, theta, slots):
    """Yield force (N) and damping (N s/m) for a step of length ``h`` (s) from the slow states.

    ``lag_decay``: ``exp(-h / tau)`` where the caller has it (a full step's, computed once), else
    negative (then it is computed here).  The lag is exact over the step; with a slew time the
    step's change is saturated, a first-order step of the saturated lag.
    """
    lag = slots[layout.SLOW_FIELD_LAG]
    if lag > 0.0:
        decay = lag_decay if lag_decay >= 0.0 else math.exp(-h / lag)
        remaining = (yield_force - yield_command) * decay
        slew_time = slots[layout.SLOW_FIELD_SLEW_TIME]
        if slew_time > 0.0 and h > 0.0:  # (a zero-length piece changes nothing, and 0 / 0 is no answer)
            # the driver's slew: the lag's change over the step saturates smoothly at the most the
            # driver can slew in it, h / (slew time per kN) kN (a first-order step of the
            # saturated lag F_y' = g / sqrt(1 + (g T / 1 kN)^2), g = (F_cmd - F_y) / tau)
            change = remaining - (yield_force - yield_command)
            most = h * SLEW_FORCE_N / slew_time
            remaining = (yield_force - yield_command) + change / math.sqrt(1.0 + (change / most) ** 2)
        # a lag long over leaves a remainder that decays towards subnormal numbers (a 0.5 ms lag from
        # 1 kN: 1e-258 N 0.3 s after the field went to zero, subnormal by 0.36 s), and the valve's
        # dimensionless form divides by the yield force and raises it to powers, which overflows
        # long before that: below a nanonewton the lag is over
        yield_force = yield_command + remaining if abs(remaining) > LAG_OVER_N else yield_command
    coefficient = slots[layout.SLOW_THERMAL_COEFF]
    damping = damping_reference
    if coefficient > 0.0:
        damping = damping_reference * math.exp(-coefficient * theta)
    return yield_force, damping


@inline_kernel
def lag_start_weight(h, slots):
    """Weight ``w`` of the step-start yield force in the trapezoidal step of a lagged yield force.

    Over a step of ``h`` s the lag moves F_y from ``F_a`` to ``F_b``; the trapezoid integrates the
    flow with the algebraic state at ``F_b + w (F_a - F_b)`` at the start and at ``F_b`` at the end.
    ``w`` makes the two ends' mean the exponential's exact mean over the step,
    ``w = 2 tau / h - 2 / (exp(h / tau) - 1)``: 1 - h / (6 tau) for a slow lag (the trapezoid's own
    start, second order), 0 for a lag much shorter than the step (F_y has jumped: the end value,
    as without a lag).  Holding the end value at both ends (w = 0 always) shifted the lag by half a
    step, a first-order error the fit absorbed into tau.
    """
    lag = slots[layout.SLOW_FIELD_LAG]
    if not (lag > 0.0 and h > 0.0):
        return 0.0
    ratio = h / lag
    if ratio < 1e-4:
        return 1.0 - ratio / 6.0
    return 2.0 / ratio - 2.0 / math.expm1(ratio)


@inline_kernel
def temperature_after_step(theta, heat, h, slots):
    """Temperature rise (K) after a step of ``h`` s that dissipated ``heat`` J into the fluid."""
    if slots[layout.SLOW_THERMAL_COEFF] <= 0.0:
        return theta
    return theta + (heat - slots[layout.SLOW_COOLING] * theta * h) / slots[layout.SLOW_HEAT_CAPACITY]


# --- the spring, with or without entrained gas ------------------------------------------------------


@called_kernel
def gas_column(stiffness, slots):
    """The gas-laden column's constants of a run, from the spring hook's slots.

    ``(liquid, gas, pressure_force, inverse_pressure_force, rate_at_zero)``: the liquid's share
    of the compliance ``(1 - phi) / k`` (m/N), the gas term's ``phi V_c / (n A)`` (m), the
    charge pressure's force ``A p0`` (N) and its reciprocal (1/N), and ``1 / d_col'(0)`` (N/m);
    without gas ``(1 / k, 0, 0, 0, k)``.  A step loop asks once per run, not at every
    evaluation: numba's arrays carry no promise that a store elsewhere in the loop leaves
    ``slots`` alone, so LLVM cannot hoist the reads and their divisions out of the loop itself.
    """
    phi = slots[layout.SPRING_GAS_FRACTION]
    if phi <= 0.0:
        return 1.0 / stiffness, 0.0, 0.0, 0.0, stiffness
    area = slots[layout.SPRING_AREA]
    pressure_force = area * slots[layout.SPRING_GAS_PRESSURE]
    liquid = (1.0 - phi) / stiffness
    gas = phi * slots[layout.SPRING_COLUMN] / (slots[layout.SPRING_POLYTROPIC] * area)
    inverse_pressure_force = 1.0 / pressure_force
    return liquid, gas, pressure_force, inverse_pressure_force, 1.0 / (liquid + gas * inverse_pressure_force)


@inline_kernel
def column_extension_of(f, column):
    """Extension (m) of one gas-laden fluid column carrying ``f >= 0`` N; ``column`` from :func:`gas_column`."""
    liquid, gas, _, inverse_pressure_force, _ = column
    return f * liquid + gas * math.log1p(f * inverse_pressure_force)


@inline_kernel
def column_extension(f, stiffness, slots):
    """Extension (m) of one fluid column carrying force ``f >= 0``."""
    if slots[layout.SPRING_GAS_FRACTION] <= 0.0:
        return f / stiffness
    return column_extension_of(f, gas_column(stiffness, slots))


@inline_kernel
def column_share(magnitude, yield_force):
    """(force on the column that carries it N, d f / d|F|) at spring force magnitude ``magnitude`` (eq. 6).

    Within the corner both columns carry ``|F| / 2``; beyond it one carries ``|F| - F_y / 2``.
    """
    if magnitude <= yield_force:
        return 0.5 * magnitude, 0.5
    return magnitude - 0.5 * yield_force, 1.0


@inline_kernel
def spring_state_of(magnitude, yield_force, column):
    """(|d| m, d|d|/d|F| m/N, -d^2|d|/d|F|^2 m/N^2) of the gas-laden spring at force magnitude ``magnitude``.

    One division for the three (the bilinear structure of eq. 6: both columns carry ``|F| / 2``
    within the corner, one carries ``|F| - F_y / 2`` beyond); ``column`` from :func:`gas_column`.
    """
    liquid, gas, pressure_force, _, _ = column
    column_force, chain = column_share(magnitude, yield_force)
    inverse = 1.0 / (pressure_force + column_force)
    compliance = liquid + gas * inverse
    return column_extension_of(column_force, column), chain * compliance, chain * chain * gas * inverse * inverse


@inline_kernel
def spring_extension(magnitude, yield_force, stiffness, slots):
    """|d| at spring force magnitude ``magnitude`` (the bilinear structure of eq. 6)."""
    if magnitude <= yield_force:
        return column_extension(0.5 * magnitude, stiffness, slots)
    return column_extension(magnitude - 0.5 * yield_force, stiffness, slots)


@inline_kernel
def spring_compliance(magnitude, yield_force, stiffness, slots):
    """d|d| / d|F| at spring force magnitude ``magnitude``, m/N."""
    if slots[layout.SPRING_GAS_FRACTION] <= 0.0:
        return 0.5 / stiffness if magnitude <= yield_force else 1.0 / stiffness
    return spring_compliance_of(magnitude, yield_force, gas_column(stiffness, slots))


@inline_kernel
def spring_compliance_of(magnitude, yield_force, column):
    """d|d| / d|F| (m/N) of the gas-laden spring at force magnitude ``magnitude``; ``column`` from :func:`gas_column`."""
    liquid, gas, pressure_force, _, _ = column
    column_force, chain = column_share(magnitude, yield_force)
    return chain * (liquid + gas / (pressure_force + column_force))


@inline_kernel
def spring_tangent_of(gas_on, extension, force, yield_force, stiffness, column):
    """d kappa / d d (N/m) at extension ``extension`` (m) where the spring carries ``force`` (N).

    With ``gas_on`` the gas-laden column of constants ``column`` (:func:`gas_column`), else the
    bilinear spring of seed eq. 6.
    """
    if gas_on:
        return 1.0 / spring_compliance_of(abs(force), yield_force, column)
    return 2.0 * stiffness if 2.0 * stiffness * abs(extension) <= yield_force else stiffness


@kernel
def gas_spring_force(extension, yield_force, stiffness, slots):
    """kappa(d) with entrained gas: :func:`spring_extension` inverted, N (:func:`gas_spring_force_near` from below)."""
    return gas_spring_force_near(extension, yield_force, gas_column(stiffness, slots), 0.0)


@inline_kernel
def gas_spring_force_near(extension, yield_force, column, near):
    """kappa(d) with entrained gas by Newton from a spring force ``near`` (N, any sign; 0: none known).

    Both branches carry one column at ``f`` with ``d_col(f) = |d|`` (``|F| = 2 f`` within the
    corner, ``f + F_y / 2`` beyond), so one inversion serves both and the branch is
    ``f <= F_y / 2``.  ``d_col`` is increasing and concave, so a Newton step from anywhere lands
    at or below the root, and from below it climbs monotonically; a step below the lower bound
    ``|d| / d_col'(0)`` (the softest compliance) is taken to it.  From the lower bound 2 to 4
    iterations; from a force within ~7e-6 N of the root one (a locked step's quadratic
    predictor mostly is; the step start's own force, a few N away at 1e-5 s, leaves two or three).  Each
    step's error after it is estimated from the curvature (``d_col'' = -gas / (A p0 + f)^2``).
    """
    magnitude_d = abs(extension)
    if magnitude_d == 0.0:
        return 0.0
    liquid, gas, pressure_force, _, rate_at_zero = column
    lowest = magnitude_d * rate_at_zero
    magnitude = abs(near)
    f = column_share(magnitude, yield_force)[0] if magnitude > 0.0 else lowest
    if not (lowest < f < math.inf):
        f = lowest
    for _ in range(MAX_ITER):
        inverse = 1.0 / (pressure_force + f)
        compliance = liquid + gas * inverse
        step = (column_extension_of(f, column) - magnitude_d) / compliance
        f = max(f - step, lowest)
        # Newton's next error ~ gas step^2 / (2 d_col' (A p0 + f)^2), against rounding of f
        if gas * step * step * inverse * inverse <= 2e-16 * f * compliance:
            break
    return math.copysign(2.0 * f if f <= 0.5 * yield_force else f + 0.5 * yield_force, extension)


@kernel
def gas_spring_force_of(extension, yield_force, column, near):
    """:func:`gas_spring_force_near` called, not inlined: floats only (``column`` from :func:`gas_column`).

    A step loop calls it where the gas spring is inverted (a locked step, a fluid mass's slip):
    inlined, its Newton loop would be typed and lowered again at each call site of the hooks'
    loop.
    """
    return gas_spring_force_near(extension, yield_force, column, near)


@inline_kernel
def spring_of_column(gas_on, extension, yield_force, stiffness, column):
    """kappa(d), N: seed eq. 6, or with ``gas_on`` the gas-laden column of constants ``column`` (:func:`gas_column`)."""
    if gas_on:
        return gas_spring_force_of(extension, yield_force, column, 0.0)
    return spring_force(extension, yield_force, stiffness)


@inline_kernel
def spring(extension, yield_force, stiffness, slots):
    """kappa(d), N: seed eq. 6, or the gas-laden column when the spring hook is on."""
    return spring_of(slots[layout.SPRING_GAS_FRACTION] > 0.0, extension, yield_force, stiffness, slots)


@called_kernel
def spring_of(gas_on, extension, yield_force, stiffness, slots):
    """:func:`spring` with the hook's switch ``gas_on`` (from :func:`hook_flags`) held by the caller."""
    if gas_on:
        return gas_spring_force(extension, yield_force, stiffness, slots)
    return spring_force(extension, yield_force, stiffness)


# --- fluid inertia --------------------------------------------------------------------------------


@inline_kernel
def inertia_residual(v, v1, force_a, chi_a, x_end, x1, h, fluid_mass, yield_force, damping, stiffness, loss, speed_c, slots):
    """Trapezoidal residual of ``m_f v' = kappa - chi(v)`` for end velocity ``v``, N s."""
    x1_end = x1 + 0.5 * h * (v1 + v)
    spring_end = spring(x_end - x1_end, yield_force, stiffness, slots)
    return fluid_mass * (v - v1) - 0.5 * h * (force_a - chi_a + spring_end - damper_force(v, yield_force, damping, loss, speed_c))


# --- the discovered force -------------------------------------------------------------------------


@called_kernel
def discovered_on(slots):
    """Whether any coefficient of the discovered force is non-zero (asked once per run)."""
    for index in range(layout.DISCOVERED_FIRST, layout.DISCOVERED_FIRST + layout.N_DISCOVERED):
        if slots[index] != 0.0:
            return True
    return False


@inline_kernel
def control_of(yield_command, slots):
    """The control ``|u|`` (A or kV/mm) that commands yield force ``yield_command`` (N), by the yield law."""
    coefficient = slots[layout.DISCOVERED_YIELD_COEFF]
    if coefficient <= 0.0 or yield_command <= 0.0:
        return 0.0
    return (yield_command / coefficient) ** (1.0 / slots[layout.DISCOVERED_YIELD_EXPONENT])


@inline_kernel
def discovered_force(t, x, v, mode, since_reversal, control, control_lagged, force_rate, slots):
    """The discovered parallel force, N: the coefficients times the features, in ``DISCOVERED_TERMS`` order.

    ``t`` s, ``x`` m, ``v`` m/s, ``mode`` the lock mode, ``since_reversal`` s, ``control`` and
    ``control_lagged`` in the control's unit, ``force_rate`` N/s (the fluid path's).
    """
    sign = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    locked = 1.0 if mode == layout.LOCKED else 0.0
    window = 1.0 if since_reversal < slots[layout.DISCOVERED_WINDOW] else 0.0
    first = layout.DISCOVERED_FIRST
    return (slots[first] * x + slots[first + 1] * v + slots[first + 2] * sign + slots[first + 3] * abs(v)
            + slots[first + 4] * control + slots[first + 5] * control_lagged + slots[first + 6] * control * v
            + slots[first + 7] * control * sign + slots[first + 8] * x * abs(x) + slots[first + 9] * x * x * sign
            + slots[first + 10] * x * x * x * x * sign + slots[first + 11] * force_rate + slots[first + 12] * locked
            + slots[first + 13] * locked * sign + slots[first + 14] * window * sign
            + slots[first + 15] * since_reversal + slots[first + 16] * t)


@called_kernel
def discovered_step_end(t, t_end, x_end, v_start, v_end, mode, t_reversal, yield_command, control_lagged, force_rate,
                        force_start, work, slots):
    """The discovered force's state after a step from ``t`` to ``t_end`` (s), and its work.

    A piston reversal (the velocity changing sign over the step) is placed by linear
    interpolation; the lagged control follows the control held over the step (the
    command ``yield_command``: a switch is a stop at a step's end) exactly,
    ``tau u_lag' = u - u_lag`` (``tau = 0``: no lag).  The work of the discovered force
    (``force_start`` N at the step start) is added by the trapezoidal rule over the step.

    Returns
    -------
    (time of the last reversal s, lagged control, force at the step end N, work J)
    """
    if v_start * v_end < 0.0:
        t_reversal = t + (t_end - t) * v_start / (v_start - v_end)
    control = control_of(yield_command, slots)
    lag = slots[layout.DISCOVERED_CONTROL_LAG]
    if lag > 0.0:
        control_lagged = control + (control_lagged - control) * math.exp(-(t_end - t) / lag)
    else:
        control_lagged = control
    force_end = discovered_force(t_end, x_end, v_end, mode, t_end - t_reversal, control, control_lagged, force_rate, slots)
    work += 0.5 * (force_start * v_start + force_end * v_end) * (t_end - t)
    return t_reversal, control_lagged, force_end, work


@kernel
def discovered_at_sample(t, x, v, mode, force, after_first_sample, sample_force, sample_t, t_reversal, yield_command,
                         control_lagged, slots):
    """The recorded force at a sample with the discovered force added, and the sample state.

    The force rate is the backward difference of ``force`` (the model's force without the
    discovered term, N) from the previous sample (0 at the first: ``after_first_sample`` False).
    Returns (force with the discovered term, N; ``force``; ``t``; the rate, N/s).  (A bool, not the
    sample count: the count's literal 0 at the loop's start gave numba a second specialisation.)
    """
    rate = (force - sample_force) / (t - sample_t) if after_first_sample and t > sample_t else 0.0
    extra = discovered_force(t, x, v, mode, t - t_reversal, control_of(yield_command, slots), control_lagged, rate, slots)
    return force + extra, force, t, rate
