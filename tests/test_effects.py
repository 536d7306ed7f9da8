"""The catalogue of candidate physics: zero size is the seed model, each signature shows where
the catalogue says, each effect is recovered by a fit with the base parameters free, and the
fluid-inertia stick-slip converges at the stated orders."""

import math

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, effects, nominal_config, simulate
from hybridsim.simulation.batch import simulate_batch
from hybridsim.fitting.calibration import fit_recordings, prepare_recording
from hybridsim.effects import EffectContext
from hybridsim.errors import InputError
from hybridsim.model.valve import damper_function_is_increasing
from hybridsim.diagnosis.sensitivity import all_sensitivities, effect_sensitivity
from hybridsim.synthetic.generator import synthetic_recording

CONFIG = nominal_config()
NOMINAL = CONFIG.damper()
TRUTH = NOMINAL.replace(damping_N_s_m=0.5 * NOMINAL.damping_N_s_m, stiffness_N_m=0.3 * NOMINAL.stiffness_N_m,
                        yield_force_coeff_N=1.2 * NOMINAL.yield_force_coeff_N)
X = 8e-3
SIZES = {
    "fluid_inertia": {"fluid_mass_kg": 2.0},
    "seal_friction": {"friction_force_N": 60.0},
    "entrained_air": {"gas_fraction": 2e-4},
    "thermal_drift": {"viscosity_temperature_coeff_per_K": 0.08},
    "field_lag": {"time_constant_s": 0.004},
    "flow_yield_loss": {"yield_loss_fraction": 0.25, "transition_speed_m_s": 0.15},
    "channel_skew": {"delay_s": 0.0015},
    "gas_spring": {"stiffness_N_m": 3000.0},
    "preyield_flow": {"viscosity_ratio": 0.02},
}


def test_vocabulary_is_fixed_and_documented():
    assert effects.catalogue_names() == ["fluid_inertia", "seal_friction", "entrained_air", "thermal_drift", "field_lag",
                               "flow_yield_loss", "channel_skew", "field_viscosity", "yield_saturation",
                               "recorder_filter", "gas_spring", "preyield_flow", "preyield_hysteresis"]
    # the open vocabulary's term is registered, not a catalogue candidate
    assert effects.names() == effects.catalogue_names() + ["discovered"]
    for name in effects.names():
        effect = effects.get(name)
        assert len(effect.physics) > 100 and effect.signature and effect.parameters
        for parameter in effect.parameters:
            assert parameter.lower <= parameter.start <= parameter.upper and parameter.unit


@pytest.mark.parametrize("name", effects.names())
def test_zero_size_is_the_seed_model_to_the_last_bit(name):
    zero = {effects.get(name).size.name: 0.0}
    schedule = FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.0)
    seed = simulate(CONFIG, SineMotion(X, 4.0), schedule, duration_s=1.0, dt_s=1e-5)
    extended = simulate(CONFIG, SineMotion(X, 4.0), schedule, duration_s=1.0, dt_s=1e-5, effects={name: zero})
    assert np.array_equal(extended.force, seed.force)
    assert np.array_equal(extended.x1, seed.x1)
    assert extended.loop_area_J == seed.loop_area_J
    assert [tuple(e) for e in extended.events] == [tuple(e) for e in seed.events]


# (fluid_inertia is left out: a vanishing fluid mass is a vanishing time constant, which the
# A-stable but not L-stable trapezoidal rule rings on instead of damping)
@pytest.mark.parametrize("name", ["entrained_air", "thermal_drift", "flow_yield_loss", "field_lag", "preyield_flow"])
def test_a_vanishing_effect_on_the_general_path_approaches_the_seed_model(name):
    """The general kernel (not the hand-over at zero) with a size 1e-9 of its start value, on the
    field-switching job at the recordings' step: it must reproduce the seed kernel -- the two are the
    same trapezoidal discretisation, so the gap is rounding plus the size, not an O(dt) error.
    (Caught: after an unlock at a field step the general path once restarted the flow at zero
    velocity instead of chi^-1(F), a 100 N error decaying over the fluid's relaxation time.)"""
    effect = effects.get(name)
    tiny = {effect.size.name: 1e-9 * effect.size.start}
    if name == "flow_yield_loss":  # realised through the seed kernel's dynamic Hedstrom (no general path)
        tiny["yield_loss_fraction"] = 1e-9
    schedule = FieldSchedule.square_wave(4.0, 0.0, 2.0, 2.0)
    options = dict(duration_s=2.0, dt_s=2.5e-4, sample_hz=1000.0)
    seed = simulate(TRUTH, SineMotion(X, 2.0), schedule, **options)
    general = simulate(TRUTH, SineMotion(X, 2.0), schedule, effects={name: tiny}, **options)
    peak = np.max(np.abs(seed.force))
    compared = np.ones(seed.t.size, dtype=bool)
    if name == "field_lag":
        # at a switching instant itself a lag keeps F_y -- hence the seed's F_y-dependent bilinear
        # spring force -- at its old value, however short the lag: those samples differ by design
        compared = ~np.isin(np.round(seed.t, 9), np.round(schedule.times_s, 9))
    assert np.max(np.abs(general.force - seed.force)[compared]) < 1e-6 * peak
    assert general.loop_area_J == pytest.approx(seed.loop_area_J, rel=1e-6)


def _pair(name, field, frequency=2.0, duration=1.0, size=None, **options):
    motion = SineMotion(X, frequency)
    seed = simulate(TRUTH, motion, field, duration_s=duration, dt_s=1e-5, **options)
    values = SIZES[name] if size is None else {effects.get(name).size.name: size}
    with_effect = simulate(TRUTH, motion, field, duration_s=duration, dt_s=1e-5, effects={name: values}, **options)
    return seed, with_effect


def test_signature_fluid_inertia_overshoot_after_field_steps():
    schedule = FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.0)
    seed, inertia = _pair("fluid_inertia", schedule, frequency=4.0, sample_hz=20000)
    after = (seed.t > 0.5) & (seed.t < 0.52)  # the switch-on at 0.5 s
    difference = inertia.force[after] - seed.force[after]
    assert difference.max() > 20.0  # an overshoot above the seed model's force
    assert np.count_nonzero(np.diff(np.sign(difference[np.abs(difference) > 1.0]))) >= 1  # and it swings back
    # the fluid mass also adds a small inertial force everywhere (m_f times the fluid's acceleration);
    # the overshoot after the step stands well above that
    assert difference.max() > 2.5 * np.median(np.abs(inertia.force - seed.force))


@pytest.mark.parametrize("field", [0.0, 4.0])
def test_signature_seal_friction_jump_at_piston_reversal_field_independent(field):
    seed, friction = _pair("seal_friction", field)
    difference = friction.force - seed.force
    v = seed.v
    fast = np.abs(v) > 0.02
    np.testing.assert_allclose(difference[fast], 60.0 * np.sign(v[fast]), rtol=0.01)
    reversal = np.flatnonzero(np.diff(np.sign(v)) != 0)[0]
    assert difference[reversal - 5] - difference[reversal + 5] == pytest.approx(2 * 60.0 * np.sign(v[reversal - 5]), rel=0.05)


def test_seal_friction_breakaway_is_the_stribeck_closed_form_on_the_piston():
    """Closed form: the parallel friction leaves the fluid path alone, so the force added to the seed's is
    ``(F_c + F_b exp(-|v| / v_s)) v / sqrt(v^2 + v_r^2)`` at every sample, and the work over the last full
    cycle is the integral of that force times v (here by the trapezoid rule on a fine grid of the sine)."""
    coulomb, breakaway, stribeck, regularising = 40.0, 25.0, 8e-3, 2e-3
    motion = SineMotion(X, 2.0)
    seed = simulate(TRUTH, motion, 2.0, duration_s=1.0, dt_s=1e-5)
    friction = simulate(TRUTH, motion, 2.0, duration_s=1.0, dt_s=1e-5, effects={"seal_friction": {
        "friction_force_N": coulomb, "breakaway_force_N": breakaway, "stribeck_speed_m_s": stribeck}})
    v = seed.v
    expected = (coulomb + breakaway * np.exp(-np.abs(v) / stribeck)) * v / np.sqrt(v**2 + regularising**2)
    assert np.array_equal(friction.x1, seed.x1)
    np.testing.assert_allclose(friction.force - seed.force, expected, rtol=0, atol=1e-9 * np.max(np.abs(seed.force)))
    # just after a reversal the friction stands above its sliding level (the peak), at speed it is back to it
    slow = (np.abs(v) > 3 * regularising) & (np.abs(v) < stribeck)
    assert np.all(np.abs(friction.force - seed.force)[slow] > coulomb + 0.3 * breakaway)
    omega = 2 * np.pi * motion.frequency_Hz
    phase = np.linspace(0.0, 2 * np.pi, 400_001)
    speed = X * omega * np.cos(phase)
    level = (coulomb + breakaway * np.exp(-np.abs(speed) / stribeck)) * speed / np.sqrt(speed**2 + regularising**2)
    work = np.trapezoid(level * speed, phase / omega)
    assert friction.loop_area_J - seed.loop_area_J == pytest.approx(work, rel=1e-5)
    # no excess is the Coulomb friction exactly, and a config that omits it means no excess
    coulomb_only = simulate(TRUTH, motion, 2.0, duration_s=1.0, dt_s=1e-5, effects={"seal_friction": {"friction_force_N": coulomb}})
    np.testing.assert_array_equal(coulomb_only.force - seed.force,
                                  simulate(TRUTH, motion, 2.0, duration_s=1.0, dt_s=1e-5, effects={"seal_friction": {
                                      "friction_force_N": coulomb, "breakaway_force_N": 0.0}}).force - seed.force)


def test_signature_entrained_air_stiffening_pre_yield():
    seed, air = _pair("entrained_air", 4.0, size=1e-3)  # a clear size for the picture (the concealed one is 2e-4)
    for result, stiffening in ((seed, False), (air, True)):
        locked = (result.mode == 0) & (result.t > 0.55)
        start = np.flatnonzero(locked)[0]
        end = start + np.argmax(~locked[start:])
        force, x = result.force[start:end], result.x[start:end]
        slopes = np.abs(np.diff(force) / np.diff(x))
        low, high = slopes[np.abs(force[1:]) < 0.3 * np.abs(force).max()], slopes[np.abs(force[1:]) > 0.7 * np.abs(force).max()]
        if stiffening:
            assert np.median(high) > 1.3 * np.median(low)  # apparent stiffness rising with force level
        else:
            assert np.median(high) == pytest.approx(np.median(low), rel=0.05)


def test_signature_thermal_drift_slope_falls_cycle_to_cycle():
    seed, warm = _pair("thermal_drift", 2.0, duration=4.0)
    peaks = [np.max(r.force[(r.t >= c * 0.5 + 0.25) & (r.t < c * 0.5 + 0.5)]) for r in (seed, warm) for c in range(1, 8)]
    seed_peaks, warm_peaks = np.array(peaks[:7]), np.array(peaks[7:])
    assert np.ptp(seed_peaks) < 1e-6 * seed_peaks.mean()  # the seed model's cycles repeat
    assert np.all(np.diff(warm_peaks) < 0)  # the warming fluid's peak force falls every cycle


def test_signature_field_lag_confined_after_steps():
    seed, lagged = _pair("field_lag", FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.0), frequency=4.0)
    difference = lagged.force - seed.force
    near = np.zeros(seed.t.size, dtype=bool)
    for step in (0.25, 0.5, 0.75):
        near |= (seed.t >= step) & (seed.t < step + 0.03)  # tens of milliseconds after each step
    assert np.sum(difference[near] ** 2) > 0.99 * np.sum(difference**2)
    constant_seed, constant_lagged = _pair("field_lag", 4.0)
    assert np.max(np.abs(constant_lagged.force - constant_seed.force)) < 1e-9 * np.max(np.abs(constant_seed.force))


def test_a_short_field_lag_long_over_stays_finite_and_ends_at_the_command():
    """A 0.4 ms lag at a 0.25 ms step, the field switched off at 0.1 s: by 0.4 s the lag's remaining
    yield force, 3 kV/mm's times exp(-0.3 / 4e-4), is far below the smallest normal double, and the
    valve's dimensionless form divides by the yield force (it became non-finite here).  The lag is
    then over: the yield force is the command's, exactly 0 N, and the force is finite throughout."""
    schedule = FieldSchedule([0.0, 0.1], [3.0, 0.0])
    result = simulate(TRUTH, SineMotion(X, 3.0), schedule, duration_s=0.6, dt_s=2.5e-4,
                      effects={"field_lag": {"time_constant_s": 4e-4}}, check=False)
    assert result.status == 0 and np.all(np.isfinite(result.force))
    late = result.t > 0.4
    assert np.all(result.yield_force[late] == 0.0)


def _slewed_lag_reference(start_N, command_N, lag_s, slew_time_s_per_kN, times):
    """The saturated lag F' = g / sqrt(1 + (g T / 1 kN)^2), g = (F_cmd - F) / tau, by SciPy at tight tolerance."""
    from scipy.integrate import solve_ivp

    def rate(_, force):
        gap = (command_N - force) / lag_s
        return gap / np.sqrt(1.0 + (gap * slew_time_s_per_kN / 1000.0) ** 2)

    return solve_ivp(rate, (0.0, times[-1]), [start_N], t_eval=times, rtol=1e-11, atol=1e-9, method="DOP853").y[0]


def test_a_field_lag_with_a_driver_slew_follows_the_saturated_lag_at_first_order():
    """Reference: SciPy's DOP853 on the saturated lag (closed under the step the kernel takes per step).
    The yield force after a 0 -> 3 kV/mm step, 4 ms lag, 5 ms per kN slew (at most 200 kN/s): the kernel's
    error against it falls at first order in the step (the saturation is applied to the exact lag's change
    over each step), and the slew caps the rate where the plain lag would be twice as fast."""
    lag, slew_time, switch = 4e-3, 5e-3, 0.05
    schedule = FieldSchedule([0.0, switch], [0.0, 3.0])
    command = TRUTH.yield_force(3.0)
    errors = []
    for dt in (2e-5, 1e-5, 5e-6):
        result = simulate(TRUTH, SineMotion(X, 2.0), schedule, duration_s=0.1, dt_s=dt, sample_hz=20000.0,
                          effects={"field_lag": {"time_constant_s": lag, "slew_time_s_per_kN": slew_time}})
        after = result.t >= switch
        reference = _slewed_lag_reference(0.0, command, lag, slew_time, result.t[after] - switch)
        errors.append(np.max(np.abs(result.yield_force[after] - reference)))
    order = np.polyfit(np.log([2e-5, 1e-5, 5e-6]), np.log(errors), 1)[0]
    assert 0.8 < order < 1.3
    assert errors[-1] < 2e-3 * command
    rate = np.diff(result.yield_force[after]) / np.diff(result.t[after])
    assert rate.max() < 1.01 * 1000.0 / slew_time < 0.5 * command / lag
    plain = simulate(TRUTH, SineMotion(X, 2.0), schedule, duration_s=0.1, dt_s=1e-5, sample_hz=20000.0,
                     effects={"field_lag": {"time_constant_s": lag}})
    no_slew = simulate(TRUTH, SineMotion(X, 2.0), schedule, duration_s=0.1, dt_s=1e-5, sample_hz=20000.0,
                       effects={"field_lag": {"time_constant_s": lag, "slew_time_s_per_kN": 0.0}})
    np.testing.assert_array_equal(plain.force, no_slew.force)  # no slew time: the plain lag, exactly


def _lagged_seed_reference(damper, motion, switch_times, fields, lag_s, x1_start, yield_start, times):
    """The seed model with a first-order yield-force lag, by SciPy's DOP853 at rtol 1e-11 between field switches.

    State (x1, F_y): ``x1' = chi^-1(kappa(x - x1; F_y); F_y)`` (the ideal Bingham valve's inverse,
    Buckingham-Reiner, 0 within the yield: the lock is the inverse's flat part),
    ``tau F_y' = F_y,cmd - F_y``; the force is ``kappa + m a`` (seed eqs. 5-7, written here).
    """
    from scipy.integrate import solve_ivp

    k, c, m = damper.stiffness_N_m, damper.damping_N_s_m, damper.mass_kg
    omega = 2.0 * math.pi * motion.frequency_Hz

    def spring(d, yield_force):
        corner = 0.5 * yield_force / k
        return 2.0 * k * d if abs(d) <= corner else k * d + math.copysign(0.5 * yield_force, d)

    def inverse(force, yield_force):
        magnitude = abs(force)
        if magnitude <= yield_force:
            return 0.0
        return math.copysign((magnitude - yield_force) ** 2 * (magnitude + 0.5 * yield_force) / (c * magnitude**2), force)

    def rhs(t, y, command):
        d = motion.amplitude_m * math.sin(omega * t) - y[0]
        return [inverse(spring(d, y[1]), y[1]), (command - y[1]) / lag_s]

    edges = sorted({*[t for t in switch_times if 0.0 < t < times[-1]], 0.0, float(times[-1])})
    state = [x1_start, yield_start]
    force = np.empty(times.size)
    for a, b in zip(edges[:-1], edges[1:]):
        command = float(damper.yield_force(fields[np.searchsorted(switch_times, a, side="right") - 1]))
        solution = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-11, atol=[1e-15, 1e-9], dense_output=True,
                             args=(command,), max_step=2e-4)
        inside = (times >= a) & ((times < b) | (b == edges[-1]))
        for i in np.flatnonzero(inside):
            x1, yield_force = solution.sol(times[i])
            x = motion.amplitude_m * math.sin(omega * times[i])
            force[i] = spring(x - x1, yield_force) - m * omega**2 * x
        state = list(solution.y[:, -1])
    return force


def test_a_field_lag_converges_at_second_order_against_an_independent_solver():
    """Reference: :func:`_lagged_seed_reference` (SciPy at rtol 1e-11).  A 4 ms lag, the field
    switched 0 <-> 3 kV/mm every 0.125 s under a 2 Hz, 8 mm sine: the force error falls as the
    square of the step.  (Caught: the step held the lagged yield force at its end value at both
    ends of the trapezoid, a half-step shift of the lag and a first-order error, 0.2 of the force
    noise at one step per 3 kHz sample; fits absorbed half a step into tau.)"""
    lag = 4e-3
    motion = SineMotion(X, 2.0)
    schedule = FieldSchedule.square_wave(3.0, 0.0, 4.0, 0.5)
    steps = (1e-4, 5e-5, 2.5e-5)
    errors = []
    for dt in steps:
        result = simulate(TRUTH, motion, schedule, duration_s=0.5, dt_s=dt, sample_hz=2000.0,
                          effects={"field_lag": {"time_constant_s": lag}})
        reference = _lagged_seed_reference(TRUTH, motion, np.asarray(schedule.times_s), np.asarray(schedule.values),
                                           lag, float(result.x1[0]), float(result.yield_force[0]), result.t)
        errors.append(np.max(np.abs(result.force - reference)))
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.8 < order < 2.4
    assert errors[0] < 1e-4 * np.max(np.abs(reference))  # 6e-6 measured (the end value at both ends: 3e-3)


def _gas_laden_seed_reference(damper, motion, yield_force, gas_fraction, context, times):
    """The seed model with entrained gas in the columns, by SciPy's DOP853 at rtol 1e-12, in the spring force.

    One column carrying ``f`` extends ``f (1 - phi) / k + phi V_c / (n A) ln(1 + f / (A p0))`` (the
    liquid's compliance plus the gas's, ``phi V_c / (n p)`` integrated over ``p = p0 + f / A``,
    n = 1.4); within the corner both columns carry ``|F| / 2``, beyond it one carries ``|F| - F_y / 2``
    (seed eq. 6's bilinear structure).  With ``D(F)`` that extension, ``F' = (v - u(F)) / D'(F)``,
    ``u`` the Buckingham-Reiner inverse, 0 within the yield (the lock is its flat part); the force is
    ``F + m a``.  Written here from the physics, not from the kernel.
    """
    from scipy.integrate import solve_ivp

    k, c, m = damper.stiffness_N_m, damper.damping_N_s_m, damper.mass_kg
    omega = 2.0 * math.pi * motion.frequency_Hz
    gas = gas_fraction * context.column_m3 / (1.4 * context.area_m2)
    pressure_force = context.area_m2 * context.bladder_pressure_Pa

    def compliance(force):  # dD/d|F|, m/N
        magnitude = abs(force)
        if magnitude <= yield_force:
            return 0.5 * ((1.0 - gas_fraction) / k + gas / (pressure_force + 0.5 * magnitude))
        return (1.0 - gas_fraction) / k + gas / (pressure_force + magnitude - 0.5 * yield_force)

    def inverse(force):
        magnitude = abs(force)
        if magnitude <= yield_force:
            return 0.0
        return math.copysign((magnitude - yield_force) ** 2 * (magnitude + 0.5 * yield_force) / (c * magnitude**2), force)

    def rhs(t, y):
        return [(motion.amplitude_m * omega * math.cos(omega * t) - inverse(y[0])) / compliance(y[0])]

    solution = solve_ivp(rhs, (0.0, float(times[-1])), [0.0], method="DOP853", rtol=1e-12, atol=1e-9, dense_output=True,
                         max_step=1e-4)
    return solution.sol(times)[0] - m * omega**2 * motion.amplitude_m * np.sin(omega * times)


def test_entrained_air_converges_at_second_order_against_an_independent_solver():
    """Reference: :func:`_gas_laden_seed_reference` (SciPy at rtol 1e-12).  A clear gas fraction
    (1e-3, five times the generator's) under a 2 Hz, 8 mm sine at 2 kV/mm: the force error falls as
    the square of the step, and the flow solve needs about one Newton iteration per step (it starts
    from a predictor of the last three steps' forces and stops on the error the step leaves, as the
    seed's solve does; it took three before, from the step start's force)."""
    motion = SineMotion(X, 2.0)
    context = EffectContext()
    gas_fraction = 1e-3
    steps = (1e-4, 5e-5, 2.5e-5)
    errors = []
    reference = None
    for dt in steps:
        result = simulate(TRUTH, motion, 2.0, duration_s=0.75, dt_s=dt, sample_hz=2000.0,
                          effects={"entrained_air": {"gas_fraction": gas_fraction}}, effect_context=context)
        if reference is None:  # the same sample times at every step
            reference = _gas_laden_seed_reference(TRUTH, motion, float(TRUTH.yield_force(2.0)), gas_fraction, context,
                                                  result.t)
        errors.append(np.max(np.abs(result.force - reference)))
        assert 0.5 < result.newton_per_step < 1.3
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.8 < order < 2.4  # 1.99 measured (0.0073, 0.0018, 0.00046 N)
    assert errors[0] < 2e-5 * np.max(np.abs(reference))  # 5e-6 measured


def _fluid_mass_reference(damper, motion, yield_force, fluid_mass, times):
    """The seed model with a fluid mass between spring and valve, by SciPy's DOP853 at rtol 1e-11.

    Slipping in direction ``s``: ``m_f v1' = kappa(x - x1) - chi(v1)``, ``x1' = v1``, with ``chi`` the
    ideal Bingham valve (the largest root of ``G^3 - (c |v| + 1.5 F_y) G^2 + F_y^3 / 2``, by Newton
    from ``c |v| + 1.5 F_y``, where the cubic is convex); the slip ends where ``v1`` returns to 0
    (a terminal event), and the fluid sticks there if ``|kappa| <= F_y``.  Stuck, ``x1`` holds until
    ``|kappa| = F_y`` (a terminal event).  The force is ``kappa + m a``.  Written here, not from the kernel.
    """
    from scipy.integrate import solve_ivp

    k, c, m = damper.stiffness_N_m, damper.damping_N_s_m, damper.mass_kg
    omega = 2.0 * math.pi * motion.frequency_Hz

    def piston(t):
        return motion.amplitude_m * math.sin(omega * t)

    def spring(d):
        corner = 0.5 * yield_force / k
        return 2.0 * k * d if abs(d) <= corner else k * d + math.copysign(0.5 * yield_force, d)

    def valve(v, direction):
        if v * direction <= 0.0:
            return direction * yield_force  # the slip's own limit at rest
        top = c * abs(v) + 1.5 * yield_force
        g = top
        for _ in range(100):
            step = (g * g * (g - top) + 0.5 * yield_force**3) / (g * (3.0 * g - 2.0 * top))
            g -= step
            if abs(step) <= 1e-15 * g:
                break
        return math.copysign(g, v)

    def slip(t, y, direction):
        return [y[1], (spring(piston(t) - y[0]) - valve(y[1], direction)) / fluid_mass]

    def slip_ends(t, y, direction):
        # the speed back at rest; 1e-15 m/s off zero so that a slip from rest does not end where it starts
        return direction * y[1] - 1e-15

    def unlocks(t, y, direction):
        return abs(spring(piston(t) - y[0])) - yield_force

    slip_ends.terminal = unlocks.terminal = True
    slip_ends.direction, unlocks.direction = -1.0, 1.0
    x1, v1, direction, t = 0.0, 0.0, 0, 0.0  # at rest, the spring unloaded: stuck
    force = np.full(times.size, np.nan)
    while t < times[-1]:
        if direction == 0:
            solution = solve_ivp(lambda t, y, s: [0.0, 0.0], (t, times[-1]), [x1, 0.0], args=(0,), events=unlocks,
                                 max_step=1e-4, dense_output=True, rtol=1e-11, atol=1e-14)
        else:
            solution = solve_ivp(slip, (t, times[-1]), [x1, v1], args=(direction,), method="DOP853", events=slip_ends,
                                 max_step=1e-4, dense_output=True, rtol=1e-11, atol=[1e-14, 1e-11])
        end = solution.t[-1]
        inside = (times >= t) & ((times < end) | (end >= times[-1]))
        for i in np.flatnonzero(inside):
            force[i] = spring(piston(times[i]) - solution.sol(times[i])[0]) - m * omega**2 * piston(times[i])
        x1, v1, t = float(solution.y[0, -1]), 0.0, float(end)
        load = spring(piston(t) - x1)
        if direction == 0:  # unlocked: slip the way the spring pushes
            direction = 1 if load > 0.0 else -1
        else:  # the slip came to rest: the other way if the spring pushes past the yield force, else stuck
            direction = -direction if -direction * load > yield_force else 0
    return force


def test_fluid_inertia_converges_at_second_order_against_an_independent_solver():
    """Reference: :func:`_fluid_mass_reference` (SciPy at rtol 1e-11, sticks and unlocks as events).
    A 2 kg fluid mass under a 2 Hz, 8 mm sine at 2 kV/mm, true stick-slip: the force error falls as
    the square of the step, and the slip solve needs about one Newton iteration per step (from a
    predictor of the last steps' valve forces, stopping on the error the step leaves, the step
    start's valve force carried from the last step instead of a cubic solve; 2.9 iterations and a
    cubic per step before)."""
    motion = SineMotion(X, 2.0)
    steps = (1e-4, 5e-5, 2.5e-5)
    errors = []
    reference = None
    for dt in steps:
        result = simulate(TRUTH, motion, 2.0, duration_s=0.5, dt_s=dt, sample_hz=2000.0,
                          effects={"fluid_inertia": {"fluid_mass_kg": 2.0}})
        if reference is None:  # the same sample times at every step
            reference = _fluid_mass_reference(TRUTH, motion, float(TRUTH.yield_force(2.0)), 2.0, result.t)
        errors.append(np.max(np.abs(result.force - reference)))
        assert 0.5 < result.newton_per_step < 1.3
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.8 < order < 2.4  # 2.10 measured (0.0133, 0.0031, 0.00072 N)
    assert errors[0] < 2e-5 * np.max(np.abs(reference))  # 6e-6 measured


@pytest.mark.parametrize("name", ["none"] + [n for n in effects.catalogue_names() if effects.get(n).generator])
def test_the_fit_step_keeps_every_effect_within_a_tenth_of_a_percent_noise_floor(name, tmp_path_factory):
    """The step a fit takes on 1 kHz recordings (three per sample, ``preparation.MAX_STEP_S``): each
    catalogue effect at its generator size, on three tests of the generator's set (a slow and a fast
    sine and the 4 Hz field-switching test), against the same kernel at 1/16 of that step (second
    order: the reference's own error is 1/256 of the tested one's).  The force error stays under a
    tenth of a 1 % force-noise floor (measured: 0.015-0.06 of it, fluid inertia the largest)."""
    from hybridsim.fitting.preparation import MAX_STEP_S
    from hybridsim.fitting.recordings import read_recording
    from hybridsim.synthetic.generator import write_set

    root = tmp_path_factory.getbasetemp() / "fit_step_set"
    if not root.exists():
        write_set("none", 0, root)
    config = nominal_config()
    prepared = [prepare_recording(read_recording(root / f, config=config))
                for f in ("1Hz_4kVmm.csv", "3Hz_2kVmm.csv", "field_steps_4Hz.csv")]
    model = [(config.damper(), {} if name == "none" else {name: dict(effects.get(name).generator)})]
    for p in prepared:
        assert p.dt_s == pytest.approx(p.recording.sample_interval_s / 3) and p.dt_s <= MAX_STEP_S * (1 + 1e-9)
        chosen = p.simulate_forces(model)[0]
        fine = _forces_at(p, model, p.dt_s / 16)
        assert np.sqrt(np.mean((chosen - fine) ** 2)) < 0.1 * 0.01 * np.sqrt(np.mean(fine**2)), p.name


def _forces_at(prepared, models, dt_s):
    """A prepared recording's forces at a step other than its own."""
    import dataclasses

    return dataclasses.replace(prepared, dt_s=dt_s).simulate_forces(models)[0]


def test_signature_flow_yield_loss_high_velocity_high_field():
    losses = {}
    for field in (0.0, 2.0, 4.0):
        seed, lossy = _pair("flow_yield_loss", field)
        fast = np.abs(seed.v) > 0.08
        losses[field] = np.mean(np.abs(seed.force[fast]) - np.abs(lossy.force[fast]))
    assert abs(losses[0.0]) < 1e-9
    assert 0 < losses[2.0] < losses[4.0]


def test_a_falling_valve_function_is_refused():
    """A loss of 0.3 at u_c = 0.05 m/s on TRUTH (c = 1720 N s/m) makes chi fall with speed from
    3 kV/mm up: the massless seed model's inverse v1 = chi^-1(F) is then not unique, and a solver
    would return whichever root its guess led to (it did: 50 N jumps from a 1e-6 parameter change).
    Refused by simulate and by the batch, at the schedule's peak control only."""
    falling = TRUTH.replace(hedstrom_loss=0.3, hedstrom_transition_speed_m_s=0.05)
    assert damper_function_is_increasing(falling, 2.0) and not damper_function_is_increasing(falling, 4.0)
    simulate(falling, SineMotion(X, 2.0), 2.0, duration_s=0.5, dt_s=1e-5)
    with pytest.raises(InputError) as caught:
        simulate(falling, SineMotion(X, 2.0), FieldSchedule.square_wave(4.0, 0.0, 2.0, 1.0), duration_s=0.5, dt_s=1e-5)
    assert caught.value.key == "hedstrom_loss" and "not unique" in str(caught.value)
    with pytest.raises(InputError) as caught:
        simulate_batch([TRUTH, falling], SineMotion(X, 2.0), 4.0, duration_s=0.5, dt_s=1e-5)
    assert caught.value.key == "hedstrom_loss"


@pytest.mark.parametrize("effect, parameter, value, words", [
    ("seal_friction", "stribeck_speed_m_s", -0.01, "must be positive"),  # ran: exp(+|v| / 0.01), 7e5 N, status 0
    ("seal_friction", "stribeck_speed_m_s", 0.0, "must be positive"),
    ("seal_friction", "breakaway_force_N", float("nan"), "must be finite"),  # ran: NaN force, status 0
    ("field_lag", "time_constant_s", -1e-3, "must not be negative"),
    ("thermal_drift", "heat_capacity_J_per_K", 0.0, "must be positive"),
    ("fluid_inertia", "fluid_mass_kg", "heavy", "must be a number"),
])
def test_an_effect_value_the_physics_rules_out_is_refused_by_its_key(effect, parameter, value, words):
    size = {"seal_friction": {"friction_force_N": 50.0, "breakaway_force_N": 30.0}}.get(effect, {})
    with pytest.raises(InputError) as caught:
        simulate(TRUTH, SineMotion(X, 2.0), 2.0, duration_s=0.2, dt_s=1e-5, effects={effect: {**size, parameter: value}})
    assert caught.value.key == f"effects.{effect}.{parameter}" and words in str(caught.value)
    # a negative value is the user's where the parameter may be negative (a channel leading the other)
    simulate(TRUTH, SineMotion(X, 2.0), 2.0, duration_s=0.2, dt_s=1e-5, effects={"channel_skew": {"delay_s": -1e-3}})


def test_forces_are_smooth_in_the_parameters_of_a_lossy_valve():
    """A fit's Jacobian is finite differences, so the force must be smooth in the parameters.
    Difference quotients at h and 10 h (h = 1e-6 on log c, log F_y, log k; 1e-3 of the effect's
    scale on d and u_c) agree to their truncation error inside the valid domain (a loss of 0.25 at
    0.15 m/s, 4 kV/mm).  Beyond the wall (0.3 at 0.05 m/s, refused now) they disagreed by 95 %."""
    recording = synthetic_recording(TRUTH, frequency_Hz=1.0, amplitude_m=X, field=4.0, duration_s=2.0, force_noise=0.0)
    prepared = prepare_recording(recording)
    context = EffectContext.of(CONFIG)

    def forces(theta):
        damper = TRUTH.replace(damping_N_s_m=math.exp(theta[0]), yield_force_coeff_N=math.exp(theta[1]),
                               stiffness_N_m=math.exp(theta[2]))
        lossy = {"flow_yield_loss": {"yield_loss_fraction": theta[3], "transition_speed_m_s": theta[4]}}
        return prepared.simulate_forces([(damper, lossy)], context=context)[0][prepared.mask]

    theta = np.array([math.log(TRUTH.damping_N_s_m), math.log(TRUTH.yield_force_coeff_N), math.log(TRUTH.stiffness_N_m), 0.25, 0.15])
    base = forces(theta)
    for j, (step, tolerance) in enumerate(zip((1e-6, 1e-6, 1e-6, 2.5e-4, 1.5e-4), (1e-4, 1e-4, 1e-4, 5e-3, 3e-2))):
        quotients = []
        for h in (step, 10 * step):
            shifted = theta.copy()
            shifted[j] += h
            quotients.append((forces(shifted) - base) / h)
        assert np.linalg.norm(quotients[0] - quotients[1]) < tolerance * np.linalg.norm(quotients[1]), j


def test_signature_channel_skew_proportional_to_force_rate():
    seed, skewed = _pair("channel_skew", 2.0, sample_hz=10000)
    rate = np.gradient(seed.force, seed.t)
    difference = skewed.force - seed.force
    smooth = np.abs(np.gradient(rate, seed.t)) < np.percentile(np.abs(np.gradient(rate, seed.t)), 90)
    assert np.corrcoef(difference[smooth], -rate[smooth])[0, 1] > 0.95


def test_sensitivities_at_zero_size():
    recording = synthetic_recording(TRUTH, frequency_Hz=2.0, amplitude_m=X, field=2.0, duration_s=1.5, force_noise=0.0)
    prepared = prepare_recording(recording)
    every = all_sensitivities(prepared, TRUTH)
    assert set(every) == set(effects.catalogue_names())
    # seal friction: analytic dF/dF_c = v / sqrt(v^2 + v_r^2)
    v = prepared.motion.v_m_s
    analytic = v / np.sqrt(v**2 + 2e-3**2)
    np.testing.assert_allclose(every["seal_friction"], analytic, atol=1e-6)
    np.testing.assert_allclose(effect_sensitivity(prepared, TRUTH, "seal_friction"), analytic, atol=1e-6)
    # field lag has no sensitivity without field steps; the others do
    assert np.max(np.abs(every["field_lag"])) < 1e-6
    for name in ("fluid_inertia", "entrained_air", "thermal_drift", "flow_yield_loss", "channel_skew"):
        assert np.max(np.abs(every[name])) > 0, name


def _damping_on_the_wall(active, control):
    """The damping at which ``TRUTH`` with ``active`` stops having an increasing valve function (bisection, 1e-9 relative)."""
    from hybridsim.effects import assemble

    def inside(damping):
        return damper_function_is_increasing(assemble(active, TRUTH.replace(damping_N_s_m=damping)).damper, control)

    low, high = 1e-7 * TRUTH.damping_N_s_m, 1e3 * TRUTH.damping_N_s_m
    assert not inside(low) and inside(high)
    while high - low > 1e-9 * high:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if inside(middle) else (middle, high)
    return high


def test_sensitivities_never_simulate_beyond_the_falling_valve_wall():
    """Near the wall of a falling valve function (a dynamic-Hedstrom loss too large for the damping,
    which the simulator refuses), a direction is differenced on the side that is inside: the candidate
    flow_yield_loss at a quarter of its start size, and the yield force backward.  The expected
    directions are the plain one-sided differences, simulated here point by point."""
    control = 2.0
    recording = synthetic_recording(TRUTH, frequency_Hz=2.0, amplitude_m=X, field=control, duration_s=1.0,
                                    force_noise=0.0)
    prepared = prepare_recording(recording)
    loss = effects.get("flow_yield_loss")
    start = loss.defaults()
    # the damping at which the start-size loss sits on the wall, halved in loss: the start size is
    # beyond the wall, a quarter of it inside
    half = {**start, "yield_loss_fraction": 0.5 * start["yield_loss_fraction"]}
    damper = TRUTH.replace(damping_N_s_m=_damping_on_the_wall({"flow_yield_loss": half}, control))
    quarter = {**start, "yield_loss_fraction": 0.25 * start["yield_loss_fraction"]}
    base, at_quarter = prepared.simulate_forces([damper, (damper, {"flow_yield_loss": quarter})])
    with pytest.raises(InputError):
        prepared.simulate_forces([(damper, {"flow_yield_loss": start})])
    found = effect_sensitivity(prepared, damper, "flow_yield_loss")
    np.testing.assert_allclose(found, (at_quarter - base) / quarter["yield_loss_fraction"], rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(found)) > 0.0

    # a fitted loss just inside the wall: a larger yield force is beyond it, a smaller one inside
    active = {"flow_yield_loss": {**start, "yield_loss_fraction": 0.1}}
    damper = TRUTH.replace(damping_N_s_m=_damping_on_the_wall(active, control) * (1 + 1e-6))
    step = 1e-4
    lower = damper.replace(yield_force_coeff_N=damper.yield_force_coeff_N * (1 - step))
    base, backward = prepared.simulate_forces([(damper, active), (lower, active)])
    with pytest.raises(InputError):
        prepared.simulate_forces([(damper.replace(yield_force_coeff_N=damper.yield_force_coeff_N * (1 + step)), active)])
    from hybridsim.diagnosis.sensitivity import sensitivities
    found = sensitivities(prepared, damper, parameters=["yield_force_coeff_N", "damping_N_s_m"], active=active)
    np.testing.assert_allclose(found.parameters["yield_force_coeff_N"], (backward - base) / -step, rtol=1e-12, atol=1e-6)
    assert np.max(np.abs(found.parameters["damping_N_s_m"])) > 0.0


# the MR additions of issue 14 have their own recovery sets (tests/test_mr_effects.py): yield_saturation
# needs more control levels than this set's two non-zero ones
@pytest.fixture(scope="module", params=list(SIZES))
def effect_set(request):
    name = request.param
    rng = np.random.default_rng(11)
    concealed = {name: SIZES[name]}
    recordings = [synthetic_recording(TRUTH, frequency_Hz=f, amplitude_m=X, field=e, duration_s=3.0 / f, rng=rng,
                                      effects=concealed, name=f"{f:g}Hz_{e:g}kVmm.csv")
                  for f in (1.0, 2.0, 3.0) for e in (0.0, 2.0, 4.0)]
    recordings.append(synthetic_recording(TRUTH, frequency_Hz=4.0, amplitude_m=X, field=FieldSchedule.square_wave(4.0, 0.0, 4.0, 2.0),
                                          duration_s=2.0, rng=rng, effects=concealed, name="steps.csv"))
    return name, recordings


def test_effect_recovered_with_the_base_parameters_free(effect_set):
    name, recordings = effect_set
    baseline = fit_recordings(recordings, CONFIG)
    fitted = fit_recordings(recordings, CONFIG, start=baseline.damper, effects={name: {}})
    size = effects.get(name).size.name
    assert fitted.params[f"effects.{name}.{size}"] == pytest.approx(SIZES[name][size], rel=0.15)
    for base in ("damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"):
        assert getattr(fitted.damper, base) == pytest.approx(getattr(TRUTH, base), rel=0.03)
    assert fitted.bic < baseline.bic - 10
    assert fitted.nrmse_holdout <= baseline.nrmse_holdout * 1.001
    effect = effects.get(name)
    # what the form fitted uses is what has a standard error and what the BIC counts (BIC's definition:
    # n ln(SSR / n) + p ln n, p the free parameters and one load-cell offset per fitted recording)
    free = effect.free_parameters(fitted.effects[name])
    assert set(fitted.effect_stderr[name]) == set(free)
    counted = len(fitted.free) + len(free) + len(recordings) - len(fitted.holdout)
    n = fitted.n_samples
    assert fitted.bic - n * math.log(fitted.ssr / n) == pytest.approx(counted * math.log(n), rel=1e-9)
    if name == "fluid_inertia":
        # the truth's mass sits at the valve: the scan chose that form (share 0), and the fit held the
        # joint's share and damping ratio there, which that form does not use
        assert fitted.effects[name]["joint_compliance_share"] == 0.0
        assert effect.held_by_form(fitted.effects[name]) == ("joint_compliance_share", "joint_damping_ratio")
        assert set(fitted.effect_stderr[name]) == {"fluid_mass_kg"}
    if name == "flow_yield_loss":
        # the scan tries losses of 0.3 and 0.5 at the start's u_c = 0.05 m/s, beyond the wall where
        # chi falls with speed (see test_a_falling_valve_function_is_refused): the fit must come back
        # inside with the transition speed found too
        values = {key.split(".")[-1]: value for key, value in fitted.params.items() if key.startswith("effects.flow_yield_loss.")}
        lossy = effects.assemble({name: values}, fitted.damper).damper
        assert damper_function_is_increasing(lossy, 4.0)
        assert lossy.hedstrom_transition_speed_m_s == pytest.approx(SIZES[name]["transition_speed_m_s"], rel=0.15)


def _observed_order(values, steps):
    """Self-convergence order from runs at dt, dt/2, dt/4, ...: slope of log2 |q(dt) - q(dt/2)|."""
    differences = [np.max(np.abs(values[a] - values[b])) for a, b in zip(steps[:-1], steps[1:])]
    return -np.polyfit(np.log2(steps[:-1]), np.log2(differences), 1)[0] * -1


@pytest.mark.parametrize("locate", [True, False])
def test_fluid_inertia_convergence_with_and_without_event_location(locate):
    # true stick-slip: the located stick is where the trapezoidal step can no longer end slipping
    motion = SineMotion(X, 4.0)
    schedule = FieldSchedule.square_wave(4.0, 0.0, 4.0, 0.6)
    steps = (4e-5, 2e-5, 1e-5, 5e-6)
    runs = {dt: simulate(TRUTH, motion, schedule, duration_s=0.6, dt_s=dt, sample_hz=1000,
                         effects={"fluid_inertia": {"fluid_mass_kg": 2.0}}, locate_events=locate) for dt in steps}
    counts = {len(r.events) for r in runs.values()}
    assert len(counts) == 1 and counts.pop() >= 10  # the same stick-slip sequence at every step
    events = {dt: np.array([e.t_s for e in r.events]) for dt, r in runs.items()}
    forces = {dt: r.force for dt, r in runs.items()}
    order_events = _observed_order(events, steps)
    order_force = _observed_order(forces, steps)
    if locate:
        assert 1.6 < order_events < 2.8
        assert 1.8 < order_force < 2.3
    else:
        assert 0.8 < order_events < 1.2  # switching at step ends: first-order event times ...
        assert order_force < 1.7  # ... and with fluid inertia the force pays for it too


def test_a_fluid_mass_without_field_starting_against_the_motion_runs_to_the_end():
    """A fluid mass at zero field, the spring 3.5 mN against the motion at the start (a 1 nm offset,
    as a recorded or mean-removed displacement gives): it slipped that way, stuck at once, and
    slipped the same way again a denormal time later until the chattering guard stopped the run at
    t = 2e-315 s.  Now it runs, and its force is the offset-free run's but for the offset's own
    spring force (2 k x 1 nm at most: the force's difference is bounded by that, which a wrong slip
    direction over a step would exceed by orders)."""
    offset = 1e-9
    fluid = {"fluid_inertia": {"fluid_mass_kg": 2.0}}
    shifted = simulate(TRUTH, SineMotion(X, 2.0, offset_m=-offset), 0.0, duration_s=0.5, dt_s=1e-5, effects=fluid)
    plain = simulate(TRUTH, SineMotion(X, 2.0), 0.0, duration_s=0.5, dt_s=1e-5, effects=fluid)
    assert shifted.status == plain.status == 0
    assert np.max(np.abs(shifted.force - plain.force)) <= 2.0 * TRUTH.stiffness_N_m * offset * (1 + 1e-6)
