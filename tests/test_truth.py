"""The truth generator's own physics (hybridsim.synthetic.truth): anchors, an independent twin, orders, sets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from hybridsim.synthetic import truth as T
from hybridsim.synthetic import truth_kernel as K

BASE = T.TrueBase(damping_N_s_m=1720.0, stiffness_N_m=1.05e6, yield_force_coeff_N=340.0, yield_exponent=1.5, mass_kg=2.21)
PEAK_SPEED = 2.0 * math.pi * 2.0 * 8e-3


def _test(field=2.0, *, frequency=2.0, amplitude=8e-3, phase=0.3, duration=1.0, times=(0.0,), values=None):
    return T.TestSpec("t.csv", frequency, amplitude, phase, duration, times, (field,) if values is None else values)


def _run(model, test, rate=1000.0, step=1e-5, **options):
    times = np.arange(int(round(test.duration_s * rate)) + 1) / rate
    return T.simulate_truth(model, test, sample_times_s=times, max_step_s=step, **options)


# --- a plain-Python twin of the ODE (its own formulas, scipy's solvers) --------------------------


def _twin_spring(d, yield_force, air):
    if air is None:
        knee = yield_force / (2 * BASE.stiffness_N_m)
        return 2 * BASE.stiffness_N_m * d if abs(d) <= knee else BASE.stiffness_N_m * d + math.copysign(yield_force / 2, d)

    def extension(f):  # the gas law written as a volume ratio
        volume_ratio = (air.bladder_pressure_Pa / (air.bladder_pressure_Pa + f / air.area_m2)) ** (1 / air.polytropic_exponent)
        return f * (1 - air.gas_fraction) / BASE.stiffness_N_m + air.gas_fraction * air.column_m3 / air.area_m2 * (1 - volume_ratio)

    magnitude = abs(d)
    if magnitude == 0.0:
        return 0.0
    upper = 10 * BASE.stiffness_N_m * magnitude
    column = brentq(lambda f: extension(f) - magnitude, 0.0, upper, xtol=1e-13, rtol=1e-15)
    force = 2 * column if magnitude <= extension(yield_force / 2) else yield_force / 2 + column
    return math.copysign(force, d)


def _largest_root(speed, yield_effective, damping):
    roots = np.roots([1.0, -(damping * speed + 1.5 * yield_effective), 0.0, 0.5 * yield_effective**3])
    return max(r.real for r in roots if abs(r.imag) < 1e-6 * abs(r))


def _twin_inverse(force, yield_force, damping, loss):
    if abs(force) <= yield_force:
        return 0.0
    if loss is None:
        s = yield_force / (2 * abs(force))
        return math.copysign(abs(force) / damping * (1 - 3 * s + 4 * s**3), force)
    # chi by its cubic (numpy roots), inverted by Brent's method
    def chi(u):
        return _largest_root(u, yield_force * (1 - loss.yield_loss_fraction * (1 - math.exp(-u / loss.transition_speed_m_s))), damping)

    return math.copysign(brentq(lambda u: chi(u) - abs(force), 0.0, abs(force) / damping, xtol=1e-15, rtol=1e-14), force)


def _twin(model, test, sample_times):
    """The same ODE by solve_ivp (DOP853, rtol 1e-10), between the same non-smooth points."""
    lag = model.effect("slew_limited_field_lag")
    air = model.effect("polytropic_air")
    heat = model.effect("two_node_thermal")
    loss = model.effect("exponential_yield_loss")
    play = model.effect("free_play")
    gap = play.gap_m if play else 0.0
    omega = 2 * math.pi * test.frequency_Hz

    def rod(t):
        return test.amplitude_m * math.sin(omega * t + test.phase_rad)

    def piston(t):  # from the last reversal, in closed form (not incrementally)
        angle = omega * t + test.phase_rad
        k = math.floor((angle - math.pi / 2) / math.pi)
        if k < math.floor((test.phase_rad - math.pi / 2) / math.pi) + 1:  # before the first reversal: engaged from the start
            return rod(t) - math.copysign(gap / 2, math.cos(test.phase_rad))
        top = test.amplitude_m * math.sin(math.pi / 2 + k * math.pi)
        held = top - math.copysign(gap / 2, top)
        return min(max(held, rod(t) - gap / 2), rod(t) + gap / 2)

    def rhs(t, y, command):
        yield_force = y[1] if lag else command
        damping = BASE.damping_N_s_m * (math.exp(-heat.viscosity_temperature_coeff_per_K * y[2]) if heat else 1.0)
        force = _twin_spring(piston(t) - y[0], yield_force, air)
        u = _twin_inverse(force, yield_force, damping, loss)
        out = [u, 0.0, 0.0, 0.0]
        if lag:
            out[1] = float(np.clip((command - y[1]) / lag.time_constant_s, -lag.slew_rate_N_per_s, lag.slew_rate_N_per_s))
        if heat:
            exchange = heat.fluid_housing_conductance_W_per_K * (y[2] - y[3])
            out[2] = (force * u - exchange) / heat.fluid_heat_capacity_J_per_K
            out[3] = (exchange - heat.housing_ambient_conductance_W_per_K * y[3]) / heat.housing_heat_capacity_J_per_K
        return out

    kinks = [t for t in test.switch_times_s[1:]]
    angle0 = test.phase_rad
    for k in range(-1, 40):
        reversal = (math.pi / 2 + k * math.pi - angle0) / omega
        kinks += [reversal, reversal + (math.acos(1 - gap / test.amplitude_m) / omega if gap else 0.0)]
    edges = sorted({0.0, *[t for t in kinks if 0.0 < t < sample_times[-1]], float(sample_times[-1])})
    y = [piston(0.0), float(BASE.yield_force(test.field_kV_mm[0])), 0.0, 0.0]
    force = np.empty(sample_times.size)
    for a, b in zip(edges[:-1], edges[1:]):
        command = float(BASE.yield_force(test.field_at(a + 1e-12)))
        inside = (sample_times >= a) & (sample_times < b) | ((b == edges[-1]) & (sample_times == b))
        solution = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-10, atol=[1e-14, 1e-8, 1e-12, 1e-12],
                             dense_output=True, args=(command,), max_step=1e-3)
        for i in np.flatnonzero(inside):
            state = solution.sol(sample_times[i])
            yield_force = state[1] if lag else float(BASE.yield_force(test.field_at(sample_times[i] + 1e-12)))
            force[i] = _twin_spring(piston(sample_times[i]) - state[0], yield_force, air)
        y = list(solution.y[:, -1])
    return force


EFFECT_CASES = {
    "base": (),
    "slew_limited_field_lag": (T.SlewLimitedFieldLag(time_constant_s=5e-3, slew_rate_N_per_s=1.5e5),),
    "polytropic_air": (T.PolytropicAir(gas_fraction=3e-4, polytropic_exponent=1.1, bladder_pressure_Pa=1.8e5,
                                       area_m2=1.5e-3, column_m3=6.4e-4),),
    "two_node_thermal": (T.TwoNodeThermal(0.08, 20.0, 1000.0, 2.0, 1.0),),
    "exponential_yield_loss": (T.ExponentialYieldLoss(yield_loss_fraction=0.2, transition_speed_m_s=0.2),),
    "free_play": (T.FreePlay(gap_m=1e-4),),
}


@pytest.mark.parametrize("case", list(EFFECT_CASES))
def test_kernel_agrees_with_an_independent_twin(case):
    # a field step inside the run for every case, so the lag and the switches are exercised
    test = _test(values=(3.0, 1.0), times=(0.0, 0.3), duration=0.5)
    model = T.TruthModel(BASE, EFFECT_CASES[case])
    times = np.arange(0, 501) / 1000.0
    kernel_force = _run(model, test).spring_force_N
    twin_force = _twin(model, test, times)
    peak = np.max(np.abs(twin_force))
    # measured 2.6e-8 .. 2.1e-7 of the peak; the largest is a constant offset over locked stretches that does not
    # change with the kernel's step (1e-5 .. 2.5e-6 s): the twin's own error at rtol 1e-10 through the yield kinks
    assert np.max(np.abs(kernel_force - twin_force)) < 1e-6 * peak


# --- valve and spring -------------------------------------------------------------------------


def test_inverse_satisfies_the_forward_cubic():
    rng = np.random.default_rng(1)
    for loss_fraction, loss_speed in ((0.0, 1.0), (0.2, 0.2), (0.3, 0.5)):
        worst = 0.0
        for _ in range(2000):
            yield_force = rng.uniform(10.0, 3000.0)
            force = yield_force * (1.0 + rng.uniform(1e-6, 3.0))
            u = K.damper_inverse(force, yield_force, 1720.0, loss_fraction, loss_speed)
            residual = K.cubic_residual(force, u, yield_force, 1720.0, loss_fraction, loss_speed) / force**3
            worst = max(worst, abs(residual))
            assert u > 0.0
        assert worst < 1e-10
    # the forward solve round trip
    for u in (1e-4, 0.01, 0.3, 2.0):
        force = K.damper_forward(u, 2000.0, 1720.0, 0.2, 0.2)
        assert abs(K.damper_inverse(force, 2000.0, 1720.0, 0.2, 0.2) - u) < 1e-10 * (1 + u)
    assert K.damper_inverse(1999.0, 2000.0, 1720.0, 0.0, 1.0) == 0.0


def test_falling_chi_is_refused():
    model = T.TruthModel(BASE, (T.ExponentialYieldLoss(yield_loss_fraction=0.3, transition_speed_m_s=0.1),))
    with pytest.raises(T.InputError, match="fall"):
        model.smallest_slope_N_s_m(4.0, 1.0)
    assert T.TruthModel(BASE, EFFECT_CASES["exponential_yield_loss"]).smallest_slope_N_s_m(4.0, 1.0) > 0.0


def test_air_spring_inverts_the_polytropic_extension():
    air = EFFECT_CASES["polytropic_air"][0]
    params = T.TruthModel(BASE, (air,)).kernel_parameters()
    for force in (1e-6, 1.0, 50.0, 800.0, 5000.0):
        extension = K.column_extension(force, params)
        assert abs(K.column_force(extension, params) - force) < 1e-9 * force + 1e-12
    # softer than the liquid, and stiffening: the secant stiffness rises with force
    secant = [f / K.column_extension(f, params) for f in (10.0, 100.0, 1000.0)]
    assert secant[0] < secant[1] < secant[2] < BASE.stiffness_N_m / (1 - air.gas_fraction)


# --- closed-form anchors ---------------------------------------------------------------------------


def _loop_area(model, test, step=1e-5):
    rate = 1.0 / step
    trace = _run(model, test, rate=rate, step=step)
    period = 1.0 / test.frequency_Hz
    last = trace.t_s >= test.duration_s - period - 1e-12
    omega = 2 * math.pi * test.frequency_Hz
    velocity = test.amplitude_m * omega * np.cos(omega * trace.t_s[last] + test.phase_rad)
    from scipy.integrate import simpson

    return simpson(trace.force_N[last] * velocity, x=trace.t_s[last])


def test_zero_field_loop_areas():
    omega = 2 * math.pi * 2.0
    X = 8e-3
    test = _test(field=0.0, duration=0.75)  # the last full period, after the 1.6 ms relaxation has long died out
    maxwell = T.TruthModel(BASE)
    area = _loop_area(maxwell, test)
    c, k = BASE.damping_N_s_m, BASE.stiffness_N_m
    expected = math.pi * X**2 * omega * c / (1 + (omega * c / k) ** 2)
    assert abs(area / expected - 1) < 1e-9  # measured 6e-15 (Simpson over 100 kHz samples of an RK4 run at 1e-5 s)
    for stiffness in (1e7, 1e8):
        stiff = T.TruthModel(T.TrueBase(c, stiffness, 340.0, 1.5, 2.21))
        gap = _loop_area(stiff, test, step=2e-6) / (math.pi * c * omega * X**2) - 1
        # approaches pi c omega X^2 from below as -(omega c / k)^2: measured -4.6717e-6 and -4.6717e-8
        assert abs(gap + (omega * c / stiffness) ** 2) < 1e-3 * (omega * c / stiffness) ** 2


def test_free_play_delays_the_piston_by_the_gap_crossing_time():
    gap, X, f = 2e-4, 8e-3, 2.0
    test = _test(field=2.0, amplitude=X, frequency=f, phase=0.0, duration=1.0)
    trace = _run(T.TruthModel(BASE, (T.FreePlay(gap_m=gap),)), test, rate=1e5, step=1e-5)
    omega = 2 * math.pi * f
    expected = math.acos(1 - gap / X) / omega
    for reversal in (0.125, 0.375, 0.625):
        after = trace.t_s > reversal
        moving = np.flatnonzero(after & (trace.piston_velocity_m_s != 0.0))[0]
        assert abs(trace.t_s[moving] - reversal - expected) <= 1.01e-5  # one sample of 100 kHz
        # while held, the piston stays at the reversal point less half the gap
        held = after & (trace.t_s < reversal + expected - 1e-5)
        top = X * math.sin(omega * reversal)
        assert np.allclose(trace.piston_m[held], top - math.copysign(gap / 2, top), atol=1e-15, rtol=0)


def test_stroke_end_and_stribeck_frictions_are_the_formulas():
    test = _test(field=1.0, amplitude=0.012, duration=0.5)
    plain = _run(T.TruthModel(BASE), test)
    end = T.StrokeEndFriction(end_force_N=150.0, stroke_end_m=0.015, exponent=4.0, regularising_speed_m_s=1e-3)
    stribeck = T.StribeckFriction(coulomb_force_N=30.0, static_force_N=50.0, stribeck_speed_m_s=0.01, regularising_speed_m_s=1e-3)
    both = _run(T.TruthModel(BASE, (end, stribeck)), test)
    x, v = plain.x_m, plain.piston_velocity_m_s
    formula = (150.0 * (np.abs(x) / 0.015) ** 4 * np.tanh(v / 1e-3)
               + (30.0 + 20.0 * np.exp(-(v / 0.01) ** 2)) * np.tanh(v / 1e-3))
    assert np.max(np.abs(both.force_N - plain.force_N - formula)) < 1e-9
    assert np.max(np.abs(formula)) > 100.0


def test_channel_delay_samples_the_force_earlier():
    test = _test(field=2.0, duration=0.5)
    plain = _run(T.TruthModel(BASE), test, rate=4000.0)
    delayed = _run(T.TruthModel(BASE, (T.ChannelDelay(delay_s=-2e-3),)), test, rate=4000.0)
    # F_rec(t) = F(t + 2 ms): 8 samples of 4 kHz later
    assert np.max(np.abs(delayed.force_N[:-8] - plain.force_N[8:])) < 1e-9 * np.max(np.abs(plain.force_N))
    assert np.array_equal(delayed.x_m, plain.x_m)


def test_switch_at_a_sample_and_at_the_last_sample_carry_the_new_field():
    test = _test(values=(3.0, 0.0, 4.0), times=(0.0, 0.25, 0.5), duration=0.5)
    trace = _run(T.TruthModel(BASE), test)
    assert trace.control_kV_mm[250] == 0.0 and trace.control_kV_mm[249] == 3.0 and trace.control_kV_mm[-1] == 4.0
    assert trace.yield_force_N[-1] == pytest.approx(float(BASE.yield_force(4.0)))


# --- orders -------------------------------------------------------------------------------------


def _order(model, test, steps):
    times = np.arange(0, int(test.duration_s * 200) + 1) / 200.0
    forces = [T.simulate_truth(model, test, sample_times_s=times, max_step_s=s).spring_force_N for s in steps]
    errors = [np.max(np.abs(F - forces[-1])) for F in forces[:-1]]
    return [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)], errors


def test_rk4_convergence_orders():
    steps = (1e-3 / 2, 1e-3 / 4, 1e-3 / 8, 1e-3 / 64)
    smooth, _ = _order(T.TruthModel(BASE), _test(field=0.0, duration=0.5), steps)
    # zero field: chi^-1 is linear, the RHS smooth -> fourth order (measured 4.19, 4.09 at dt = 0.5, 0.25, 0.125 ms)
    assert all(3.7 < p < 4.5 for p in smooth)
    yielding, errors = _order(T.TruthModel(BASE), _test(field=2.0, duration=0.5), steps)
    # with yield: unlocks fall inside steps, where chi^-1 has a kink of zero gradient (the RHS is C^1, not
    # C^2): the local error there is not O(h^5), and the observed order wanders (measured 3.06, 4.40);
    # the error itself is tiny (6.7e-3 N at dt = 0.5 ms on a ~3 kN peak)
    assert all(2.5 < p < 4.8 for p in yielding)
    assert errors[0] < 1e-5 * 3000.0


# --- the seed model, by the package's technique 1 ------------------------------------------------


def test_base_agrees_with_the_packages_technique_1():
    from hybridsim import simulate
    from hybridsim.model.inputs import FieldSchedule, SineMotion
    from hybridsim.model.params import DamperParameters

    damper = DamperParameters(damping_N_s_m=BASE.damping_N_s_m, yield_force_coeff_N=BASE.yield_force_coeff_N,
                              yield_exponent=BASE.yield_exponent, stiffness_N_m=BASE.stiffness_N_m, mass_kg=BASE.mass_kg)
    test = _test(values=(3.0, 0.5, 2.0), times=(0.0, 0.4, 0.7), duration=1.0)
    motion = SineMotion(test.amplitude_m, test.frequency_Hz, phase_rad=test.phase_rad)
    x0 = test.amplitude_m * math.sin(test.phase_rad)
    seed = simulate(damper, motion, FieldSchedule(test.switch_times_s, test.field_kV_mm), method="lock", duration_s=1.0,
                    dt_s=2e-6, sample_hz=1000.0, x1_initial_m=x0)  # same initial state: the spring relaxed
    truth = _run(T.TruthModel(BASE), test)
    difference = np.max(np.abs(truth.force_N - np.asarray(seed.force)))
    # two computations of one model (implicit lock logic vs explicit RK4 on the inverse): measured 1.7e-7 of
    # the peak with technique 1 at 1e-5 s, 6.6e-9 at 2e-6 s, 1.7e-9 at 1e-6 s (its second order)
    assert difference < 1e-6 * np.max(np.abs(seed.force))


# --- drawn sets -------------------------------------------------------------------------------------


def test_sets_are_deterministic_and_drawn_as_specified():
    first = T.draw_set(3, effects=("polytropic_air", "stribeck_friction"), measure_visibility=False)
    again = T.draw_set(3, effects=("polytropic_air", "stribeck_friction"), measure_visibility=False)
    assert first.truth == again.truth
    assert all(np.array_equal(a.force_N, b.force_N) and np.array_equal(a.t_s, b.t_s) for a, b in zip(first.recordings, again.recordings))
    assert first.truth["expected_names"] == ["entrained_air", "seal_friction"]
    rates, switching = set(), set()
    for seed in range(7):
        drawn = T.draw_set(seed, effects="none", measure_visibility=False)
        rate, decimals = drawn.truth["sample_hz"], drawn.truth["time_decimals"]
        rates.add(rate)
        assert rate in T.SAMPLE_RATES_HZ and 3 <= decimals <= 7 and 6 <= len(drawn.recordings) <= 14
        switching.add(sum(test.switching for test in drawn.tests))
        for recording, test in zip(drawn.recordings, drawn.tests):
            steps = np.diff(recording.t_s) * rate
            assert np.max(np.abs(steps - 1.0)) < 0.01
            assert np.array_equal(recording.t_s, np.round(recording.t_s, decimals))
            assert 0.8 <= test.frequency_Hz <= 5.0 and 3e-3 <= test.amplitude_m <= 12e-3
            assert 3.0 - 1e-9 <= test.duration_s * test.frequency_Hz * (1 + 1e-3) and test.duration_s * test.frequency_Hz <= 6.0
            if test.switching:
                assert np.min(np.diff(test.switch_times_s)) >= T.MIN_SWITCH_INTERVAL_S - 1e-12
                assert np.allclose(np.asarray(test.switch_times_s) * rate, np.round(np.asarray(test.switch_times_s) * rate), atol=1e-6)
    assert len(rates) >= 3 and switching <= {0, 1, 2} and len(switching) >= 2


def test_written_set_reads_back(tmp_path):
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.model.config import load_config

    # seed 2 draws 1024 Hz with 6 decimals: the tightest case for the reader's 1 % sampling tolerance
    truth, path = T.write_truth_set(2, tmp_path / "set", effects="free_play", measure_visibility=False)
    assert truth["sample_hz"] == 1024.0
    config = load_config(tmp_path / "set" / "config.toml")
    recordings = read_recording_set(tmp_path / "set", config=config)
    assert [r.name for r in recordings] == sorted(truth["recordings"])
    assert path.exists() and path.parent == tmp_path and truth["expected_names"] == ["discovered"]
    drawn = T.draw_set(2, effects="free_play", measure_visibility=False)
    by_name = {r.name: r for r in drawn.recordings}
    for recording in recordings:
        assert np.allclose(recording.t_s, by_name[recording.name].t_s, rtol=0, atol=1e-12)
        assert np.allclose(recording.force_N, by_name[recording.name].force_N, rtol=1e-8)


def test_lag_is_slew_limited_then_exponential():
    lag = T.SlewLimitedFieldLag(time_constant_s=5e-3, slew_rate_N_per_s=1.5e5)
    test = _test(values=(3.0, 1.0), times=(0.0, 0.3), duration=0.5)
    trace = _run(T.TruthModel(BASE, (lag,)), test, rate=10000.0)
    start, end = float(BASE.yield_force(3.0)), float(BASE.yield_force(1.0))
    after = trace.t_s - 0.3
    # slewing until (F_y - F_cmd) / tau falls to S, i.e. F_y - F_cmd = S tau; then exponential
    slewing_for = (start - end - lag.slew_rate_N_per_s * lag.time_constant_s) / lag.slew_rate_N_per_s
    slewing = (after >= 0) & (after <= slewing_for)
    assert np.allclose(trace.yield_force_N[slewing], start - lag.slew_rate_N_per_s * after[slewing], rtol=0, atol=1e-6)
    late = after > slewing_for + 1e-4
    expected = end + lag.slew_rate_N_per_s * lag.time_constant_s * np.exp(-(after[late] - slewing_for) / lag.time_constant_s)
    assert np.allclose(trace.yield_force_N[late], expected, rtol=1e-6)


def test_generator_shares_no_code_with_the_catalogue():
    import ast
    from pathlib import Path

    allowed = {"hybridsim.errors", "hybridsim.synthetic", "hybridsim.synthetic.truth_kernel", "hybridsim.model.config",
               "hybridsim.fitting.recordings"}
    for module in (T, K):
        tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                assert not name.startswith("hybridsim") or name in allowed, (module.__name__, name)


# --- the fluid mass split in two ---------------------------------------------------------------


SPLIT = T.SplitFluidMass(valve_mass_kg=1.5, joint_stiffness_N_m=2.5e6, joint_damping_N_s_m=250.0)


def _split_twin(test, sample_times):
    """The split-mass chain written out again (state x1, y, y'), by solve_ivp (DOP853, rtol 1e-10)."""
    omega = 2 * math.pi * test.frequency_Hz

    def rod(t):
        angle = omega * t + test.phase_rad
        return (test.amplitude_m * math.sin(angle), test.amplitude_m * omega * math.cos(angle),
                -test.amplitude_m * omega**2 * math.sin(angle))

    def joint(t, state):
        x, v, _ = rod(t)
        return SPLIT.joint_stiffness_N_m * (x - state[1]) + SPLIT.joint_damping_N_s_m * (v - state[2])

    def rhs(t, state, yield_force):
        spring = _twin_spring(state[1] - state[0], yield_force, None)
        return [_twin_inverse(spring, yield_force, BASE.damping_N_s_m, None), state[2],
                (joint(t, state) - spring) / SPLIT.valve_mass_kg]

    x0, v0, _ = rod(0.0)
    state = [x0, x0, v0]
    force = np.empty(sample_times.size)
    edges = [0.0, *test.switch_times_s[1:], float(sample_times[-1])]
    for a, b in zip(edges[:-1], edges[1:]):
        yield_force = float(BASE.yield_force(test.field_at(a + 1e-12)))
        solution = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-10, atol=[1e-14, 1e-14, 1e-11],
                             dense_output=True, args=(yield_force,), max_step=2e-4)
        inside = (sample_times >= a) & ((sample_times < b) | (b == edges[-1]))
        for i in np.flatnonzero(inside):
            t = float(sample_times[i])
            force[i] = joint(t, solution.sol(t)) + BASE.mass_kg * rod(t)[2]
        state = list(solution.y[:, -1])
    return force


def test_split_fluid_mass_is_the_two_mass_chain():
    # a field step (3 -> 1 kV/mm) rings the valve mass against the joint and the locked spring
    test = _test(values=(3.0, 1.0), times=(0.0, 0.3), duration=0.5)
    times = np.arange(0, 2001) / 4000.0
    trace = _run(T.TruthModel(BASE, (SPLIT,)), test, rate=4000.0)
    twin = _split_twin(test, times)
    peak = np.max(np.abs(twin))
    assert np.max(np.abs(trace.force_N - twin)) < 1e-6 * peak
    # and it is not the lumped model: the valve mass's own force is visible against the seed's
    plain = _run(T.TruthModel(BASE), test, rate=4000.0)
    assert np.max(np.abs(trace.force_N - plain.force_N)) > 1e-3 * peak


def test_split_fluid_mass_locked_is_the_closed_form_oscillator():
    # small motion at a high field: the valve stays locked (x1 = x1(0)), so the chain is the linear oscillator
    # m_v z'' + c_j z' + K z = k_j u + c_j u' with z = y - x1(0), u = x - x1(0), K = k_j + 2 k; its closed form
    # (steady state by the complex transfer function, plus the free ringing from z(0) = 0, z'(0) = v(0))
    test = _test(field=4.0, amplitude=2e-5, frequency=3.0, phase=0.4, duration=0.1)
    rate = 20000.0
    trace = _run(T.TruthModel(BASE, (SPLIT,)), test, rate=rate)
    t = trace.t_s
    m, c, kj = SPLIT.valve_mass_kg, SPLIT.joint_damping_N_s_m, SPLIT.joint_stiffness_N_m
    stiffness = kj + 2 * BASE.stiffness_N_m
    omega, amplitude, phase = 2 * math.pi * test.frequency_Hz, test.amplitude_m, test.phase_rad
    x1 = amplitude * math.sin(phase)
    gain = (kj + 1j * omega * c) / (stiffness - m * omega**2 + 1j * omega * c)
    steady = np.imag(gain * amplitude * np.exp(1j * (omega * t + phase))) - kj * x1 / stiffness
    steady_rate = np.real(gain * amplitude * omega * np.exp(1j * (omega * t + phase)))
    natural = math.sqrt(stiffness / m)
    zeta = c / (2 * m * natural)
    damped = natural * math.sqrt(1 - zeta**2)
    z0 = -steady[0]
    dz0 = amplitude * omega * math.cos(phase) - steady_rate[0]
    envelope = np.exp(-zeta * natural * t)
    ring_b = (dz0 + zeta * natural * z0) / damped
    free = envelope * (z0 * np.cos(damped * t) + ring_b * np.sin(damped * t))
    free_rate = envelope * ((-zeta * natural * z0 + damped * ring_b) * np.cos(damped * t)
                            + (-zeta * natural * ring_b - damped * z0) * np.sin(damped * t))
    z, dz = steady + free, steady_rate + free_rate
    u = amplitude * np.sin(omega * t + phase) - x1
    du = amplitude * omega * np.cos(omega * t + phase)
    expected = kj * (u - z) + c * (du - dz) - BASE.mass_kg * amplitude * omega**2 * np.sin(omega * t + phase)
    assert np.max(np.abs(trace.x1_velocity_m_s)) == 0.0  # locked throughout
    # the ringing is a real part of the answer: its force is ~1 % of the peak, 1e5 times the tolerance below
    assert np.max(np.abs(kj * free + c * free_rate)) > 1e-3 * np.max(np.abs(expected))
    assert np.max(np.abs(trace.force_N - expected)) < 1e-7 * np.max(np.abs(expected))


def test_a_yield_loss_drawn_beside_a_thermal_drift_stays_increasing_in_the_warmed_fluid():
    """The proof's seed-0 set of this pair (set seed 889014) once stopped in the generator: the warmed
    fluid's damping fell to 0.26 of the base, below the half the loss law was drawn to stay
    increasing at, and the generator refused its own draw.  The draw now keeps a margin for it."""
    from hybridsim.synthetic.proof import set_seed

    drawn = T.draw_set(set_seed(0, "exponential_yield_loss+two_node_thermal"),
                     effects=("exponential_yield_loss", "two_node_thermal"))
    assert [e["kind"] for e in drawn.truth["effects"]] == ["exponential_yield_loss", "two_node_thermal"]
    assert all(np.all(np.isfinite(r.force_N)) for r in drawn.recordings)
