"""preyield_hysteresis (issue 14): a smooth, field-following Bouc-Wen pre-yield element in parallel.

The element's closed-form stepping, and its creeping form's RK4, are checked against SciPy's
solve_ivp on the ODEs in time, written out here in plain Python (an independent integrator of the
same laws); the simulated
force is the seed's plus h F_y(u) zeta; the batch path used by the fits agrees with ``simulate``;
and the effect is recovered within 15 % from concealed synthetic data with the base parameters free.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hybridsim import FieldSchedule, SineMotion, effects, nominal_config, simulate
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.kernels import layout
from hybridsim.kernels.hysteresis import advance_state, creeping_states, hysteretic_states
from hybridsim.simulation.batch import forces_at_sample_times
from hybridsim.synthetic.generator import synthetic_recording

CONFIG = nominal_config()
NOMINAL = CONFIG.damper()
TRUTH = NOMINAL.replace(damping_N_s_m=0.5 * NOMINAL.damping_N_s_m, stiffness_N_m=0.3 * NOMINAL.stiffness_N_m,
                        yield_force_coeff_N=1.2 * NOMINAL.yield_force_coeff_N)
X = 8e-3


def _bouc_wen_in_time(t, x_of_t, v_of_t, yield_displacement, ratio):
    """Bouc-Wen (A = 1, n = 2, gamma + beta = 1, gamma - beta = ratio - 1) in time, by SciPy."""
    gamma, beta = 0.5 * ratio, 1.0 - 0.5 * ratio

    def rate(time, state):
        z, v = state[0], v_of_t(time)
        return [v / yield_displacement * (1.0 - gamma * math.copysign(1.0, v * z) * z * z - beta * z * z)]

    solution = solve_ivp(rate, (t[0], t[-1]), [0.0], t_eval=t, method="LSODA", rtol=1e-11, atol=1e-13, max_step=2e-4)
    return solution.y[0]


@pytest.mark.parametrize("ratio", [0.5, 1.0, 4.0])
def test_exact_stepping_matches_scipy_on_the_bouc_wen_ode(ratio):
    """A sine of 4 yield displacements' amplitude, sampled coarsely (100 per cycle): the closed form
    on the linear pieces against SciPy's LSODA on the ODE in time, with x(t) between samples the same
    linear interpolant (so the two solve the same problem)."""
    yield_displacement, omega = 2e-4, 2.0 * math.pi * 2.0
    t = np.linspace(0.0, 1.5, 301)
    x = 4 * yield_displacement * np.sin(omega * t) + 1e-4 * np.sin(3 * omega * t)
    velocity = np.diff(x) / np.diff(t)
    v_of_t = lambda time: velocity[min(np.searchsorted(t, time, side="right") - 1, velocity.size - 1)]  # noqa: E731
    reference = _bouc_wen_in_time(t, None, v_of_t, yield_displacement, ratio)
    states = np.zeros(t.size)
    assert hysteretic_states(np.ascontiguousarray(x), yield_displacement, ratio, states) == 0
    np.testing.assert_allclose(states, reference, rtol=0, atol=2e-6)
    assert np.max(np.abs(states)) < 1.0 and np.max(np.abs(states)) > 0.99  # saturates, never overshoots


def test_creeping_states_match_scipy_on_the_series_ode():
    """The slider in series with a pre-yield dashpot: zeta' = r g(zeta, sign(r zeta)), r = x'/d_y - lambda zeta,
    written out here for SciPy's LSODA; a decaying stroke at 5 Hz sampled at 5 ms (the measured set's
    hold-out rate), so the state relaxes while the piston comes to rest."""
    d, rho, creep = 2.5e-4, 10.0, 60.0
    t = np.arange(0.0, 1.0, 5e-3)
    x = 1.6e-3 * np.sin(2 * np.pi * 5 * t) * np.minimum(1.0, (1.0 - t) / 0.3)
    velocity = np.diff(x) / np.diff(t)

    def rate(time, state):
        z = state[0]
        net = velocity[min(np.searchsorted(t, time, side="right") - 1, velocity.size - 1)] / d - creep * z
        return [net * ((1.0 - z * z) if net * z >= 0.0 else (1.0 + (rho - 1.0) * z * z))]

    reference = solve_ivp(rate, (0.0, t[-1]), [0.0], t_eval=t, method="LSODA", rtol=1e-10, atol=1e-12, max_step=1e-4).y[0]
    states = np.zeros(t.size)
    assert creeping_states(t, x, d, rho, creep, states) == 0
    np.testing.assert_allclose(states, reference, rtol=0, atol=1e-6)
    held = np.zeros(t.size)
    hysteretic_states(x, d, rho, held)
    assert np.max(np.abs(held - states)) > 0.1  # the creep is visible: the state relaxes as the stroke dies
    # no creep is the exact stepping to the last bit
    creeping_states(t, x, d, rho, 0.0, states)
    assert np.array_equal(states, held)


def test_saturation_and_the_unloading_ratio_in_closed_form():
    """Loading from zero over L yield displacements gives tanh(L); just after a reversal from
    saturation the tangent is rho times the virgin one (1 / d_y)."""
    d, rho = 3e-4, 4.0
    assert advance_state(0.0, 2.0 * d, d, rho) == pytest.approx(math.tanh(2.0), rel=1e-14)
    assert advance_state(0.0, -2.0 * d, d, rho) == pytest.approx(-math.tanh(2.0), rel=1e-14)
    near_saturation = 1.0 - 1e-12
    step = 1e-9 * d
    tangent = (advance_state(near_saturation, -step, d, rho) - near_saturation) / -step
    assert tangent * d == pytest.approx(rho, rel=1e-5)
    assert advance_state(0.4, 0.0, d, rho) == 0.4
    assert advance_state(0.4, 1e-3, 0.0, rho) == 0.4  # no yield displacement: the state stays (never raises)


def test_simulated_force_is_the_seed_plus_the_element_following_the_field():
    share, d, rho, creep = 0.3, 3e-4, 3.0, 40.0
    motion = SineMotion(X, 2.0)
    schedule = FieldSchedule.square_wave(4.0, 1.0, 2.0, 2.0)
    values = {"yield_share": share, "yield_displacement_m": d, "unloading_ratio": rho, "creep_rate_per_s": creep}
    seed = simulate(TRUTH, motion, schedule, duration_s=2.0, dt_s=1e-5)
    with_element = simulate(TRUTH, motion, schedule, duration_s=2.0, dt_s=1e-5, effects={"preyield_hysteresis": values})
    assert np.array_equal(with_element.x1, seed.x1)  # the fluid path is untouched
    x_exact = X * np.sin(2.0 * math.pi * 2.0 * seed.t)
    states = np.zeros(seed.t.size)
    creeping_states(seed.t, x_exact, d, rho, creep, states)
    control = schedule.value_at(seed.t)
    expected = share * TRUTH.yield_force_coeff_N * np.abs(control) ** TRUTH.yield_exponent * states
    np.testing.assert_allclose(with_element.force - seed.force, expected, rtol=0, atol=1e-9 * np.max(np.abs(seed.force)))
    assert np.max(np.abs(expected)) > 0.25 * share * TRUTH.yield_force_coeff_N * 4.0  # visible at the high level
    # a zero share is the seed model to the last bit
    off = simulate(TRUTH, motion, schedule, duration_s=2.0, dt_s=1e-5, effects={"preyield_hysteresis": {**values, "yield_share": 0.0}})
    assert np.array_equal(off.force, seed.force)


def test_the_element_s_work_is_in_the_loop_area_and_the_running_work():
    """The element is damper physics: the loop area over the last cycle gains h F_y closed-integral
    zeta dx, computed here from SciPy's LSODA on the Bouc-Wen ODE in time at the exact sine velocity
    (trapezoids at 1e-5 s); the running work gains the same integral from the start."""
    share, d, rho, field = 0.3, 3e-4, 3.0, 3.0
    motion = SineMotion(X, 2.0)
    values = {"yield_share": share, "yield_displacement_m": d, "unloading_ratio": rho}
    seed = simulate(TRUTH, motion, field, duration_s=1.5, dt_s=1e-5)
    with_element = simulate(TRUTH, motion, field, duration_s=1.5, dt_s=1e-5, effects={"preyield_hysteresis": values})
    omega = 2.0 * math.pi * 2.0
    t = np.linspace(0.0, 1.5, 150001)
    zeta = _bouc_wen_in_time(t, None, lambda time: X * omega * math.cos(omega * time), d, rho)
    force = share * TRUTH.yield_force_coeff_N * field**TRUTH.yield_exponent * zeta
    power = force * X * omega * np.cos(omega * t)
    start, end = with_element.loop_window_s
    window = (t >= start - 1e-12) & (t <= end + 1e-12)
    loop = np.sum(0.5 * (power[window][1:] + power[window][:-1]) * np.diff(t[window]))
    assert loop > 0.05 * seed.loop_area_J  # a visible share of the damper's loop
    assert with_element.loop_area_J - seed.loop_area_J == pytest.approx(loop, rel=1e-4)
    total = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))
    added = with_element.samples[-1, layout.OUT_WORK] - seed.samples[-1, layout.OUT_WORK]  # the running work at the end
    assert added == pytest.approx(total, rel=1e-3)  # trapezoids between the 1 kHz samples


def test_the_fits_batch_path_agrees_with_simulate_with_filter_and_skew():
    motion = SineMotion(X, 2.0)
    t = np.arange(0.0, 1.5, 1e-3)
    active = {"preyield_hysteresis": effects.get("preyield_hysteresis").generator,
              "recorder_filter": {"window_periods": 0.1}, "channel_skew": {"delay_s": 2e-3}}
    single = simulate(TRUTH, motion, 3.0, duration_s=t[-1], dt_s=1e-5, sample_times_s=t, effects=active)
    batch = forces_at_sample_times([(TRUTH, active)], motion, FieldSchedule.constant(3.0), sample_times_s=t, dt_s=1e-5)[0]
    np.testing.assert_allclose(batch, single.force, rtol=0, atol=1e-9 * np.max(np.abs(single.force)))


def test_recovered_from_concealed_data_with_the_base_parameters_free():
    truth = effects.get("preyield_hysteresis").generator  # h = 0.3, d_y = 0.3 mm, rho = 3 (no creep: fixed)
    rng = np.random.default_rng(14)
    # strokes 4x and rates 6x apart: the element's shape is seen at small and large strokes alike
    tests = ((0.5, 2.0, X), (1.0, 4.0, 0.25 * X), (3.0, 4.0, 0.25 * X), (3.0, 2.0, X), (2.0, 4.0, X))
    recordings = [synthetic_recording(TRUTH, frequency_Hz=f, amplitude_m=a, field=e, duration_s=2.5 / f, rng=rng,
                                      effects={"preyield_hysteresis": truth}, name=f"{f:g}Hz_{e:g}kVmm_{a * 1e3:g}mm.csv")
                  for f, e, a in tests]
    holdout = [f"2Hz_4kVmm_{X * 1e3:g}mm.csv"]
    baseline = fit_recordings(recordings, CONFIG, holdout=holdout)
    fitted = fit_recordings(recordings, CONFIG, start=baseline.damper, effects={"preyield_hysteresis": {}}, holdout=holdout)
    for name, value in truth.items():
        assert fitted.params[f"effects.preyield_hysteresis.{name}"] == pytest.approx(value, rel=0.15), name
    for base in ("damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"):
        assert getattr(fitted.damper, base) == pytest.approx(getattr(TRUTH, base), rel=0.05)
    assert fitted.bic < baseline.bic - 10
    assert fitted.nrmse_holdout < baseline.nrmse_holdout
    assert fitted.nrmse_fit < 0.02  # the noise floor (1 % white force noise)
