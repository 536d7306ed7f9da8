"""The peer models (Bouc-Wen, Spencer's modified Bouc-Wen): closed form, an independent ODE
solver at tight tolerance, stiff literature parameters, and recovery by the fit."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, solve_ivp

from hybridsim.errors import NumericalError
from hybridsim.kernels import peers as kernel
from hybridsim.peers import PEERS, fit_peer, peer_forces

#: Spencer et al. 1997's identified values (their table: c0a 21.0 N s/cm, c0b 3.50 N s/(cm V), k0 46.9 N/cm,
#: c1a 283 N s/cm, c1b 2.95 N s/(cm V), k1 5.00 N/cm, alpha_a 140 N/cm, alpha_b 695 N/(cm V), gamma = beta
#: 363 cm^-2, A 301, n 2, eta 190 1/s), converted to SI (N/m, N s/m, 1/m^2, 1/s).
SPENCER_1997 = {
    kernel.P_ALPHA_A: 1.4e4, kernel.P_ALPHA_B: 6.95e4, kernel.P_C0_A: 2.1e3, kernel.P_C0_B: 3.5e2,
    kernel.P_C1_A: 2.83e4, kernel.P_C1_B: 2.95e2, kernel.P_K0: 4.69e3, kernel.P_K1: 5.0e2,
    kernel.P_GAMMA: 3.63e6, kernel.P_BETA: 3.63e6, kernel.P_A: 301.0, kernel.P_N: 2.0, kernel.P_ETA: 190.0,
}


def _vector(values):
    vector = np.zeros(kernel.N_PEER_PARAMETERS)
    for slot, value in values.items():
        vector[slot] = value
    return vector


def _sine(frequency=2.0, amplitude=5e-3, sample_hz=1000.0, duration=2.0):
    t = np.arange(0.0, duration, 1.0 / sample_hz)
    omega = 2 * math.pi * frequency
    return t, amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t)


def _reference(model, t, x, v, command, vector):
    """solve_ivp (DOP853, rtol 1e-11) on the kernel's inputs: x, v linear between samples, command held."""
    filtered = vector[kernel.P_ETA] > 0

    def held(time):
        return command[min(np.searchsorted(t, time, side="right") - 1, t.size - 1)]

    def rates(time, state):
        z, y, u = state
        xs, vs = np.interp(time, t, x), np.interp(time, t, v)
        u = u if filtered else held(time)
        alpha = vector[kernel.P_ALPHA_A] + vector[kernel.P_ALPHA_B] * u
        c0 = vector[kernel.P_C0_A] + vector[kernel.P_C0_B] * u
        if model == kernel.PEER_BOUC_WEN:
            y_rate, relative = 0.0, vs
        else:
            c1 = vector[kernel.P_C1_A] + vector[kernel.P_C1_B] * u
            y_rate = (alpha * z + c0 * vs + vector[kernel.P_K0] * (xs - y)) / (c0 + c1)
            relative = vs - y_rate
        z_rate = (-vector[kernel.P_GAMMA] * abs(relative) * z * abs(z) - vector[kernel.P_BETA] * relative * z * z
                  + vector[kernel.P_A] * relative)
        u_rate = vector[kernel.P_ETA] * (held(time) - u) if filtered else 0.0
        return [z_rate, y_rate, u_rate]

    forces = np.empty(t.size)
    state = np.array([0.0, x[0], command[0]])
    for k in range(t.size):
        if k:
            # one interval at a time: the command's jumps fall on samples, never inside a solver step
            solution = solve_ivp(rates, (t[k - 1], t[k]), state, method="DOP853", rtol=1e-11, atol=1e-14)
            state = solution.y[:, -1]
        z, y, u = state
        u = u if filtered else command[k]
        alpha = vector[kernel.P_ALPHA_A] + vector[kernel.P_ALPHA_B] * u
        c0 = vector[kernel.P_C0_A] + vector[kernel.P_C0_B] * u
        if model == kernel.PEER_BOUC_WEN:
            forces[k] = c0 * v[k] + vector[kernel.P_K0] * x[k] + alpha * z
        else:
            c1 = vector[kernel.P_C1_A] + vector[kernel.P_C1_B] * u
            y_rate = (alpha * z + c0 * v[k] + vector[kernel.P_K0] * (x[k] - y)) / (c0 + c1)
            forces[k] = c1 * y_rate + vector[kernel.P_K1] * x[k]
    return forces


def test_bouc_wen_without_hysteresis_is_a_linear_spring_damper_in_closed_form():
    # gamma = beta = 0: z' = A v, so z = A * (trapezoidal integral of the piecewise-linear velocity),
    # which RK4 integrates exactly; F = c0 v + k0 x + alpha z
    t, x, v = _sine()
    command = np.full(t.size, 0.5)
    vector = _vector({kernel.P_ALPHA_A: 2e4, kernel.P_ALPHA_B: 4e4, kernel.P_C0_A: 800.0, kernel.P_C0_B: 1200.0,
                      kernel.P_K0: 3e3, kernel.P_A: 7.0, kernel.P_N: 2.0})
    force = np.empty(t.size)
    status, _ = kernel.run_peer(kernel.PEER_BOUC_WEN, t, x, v, command, vector, force)
    assert status == kernel.PEER_SUCCESS
    z = 7.0 * cumulative_trapezoid(v, t, initial=0.0)
    expected = (800.0 + 1200.0 * 0.5) * v + 3e3 * x + (2e4 + 4e4 * 0.5) * z
    assert np.max(np.abs(force - expected)) <= 1e-11 * np.max(np.abs(expected))


@pytest.mark.parametrize("model", [kernel.PEER_BOUC_WEN, kernel.PEER_SPENCER])
def test_stiff_literature_parameters_match_an_independent_solver(model):
    # Spencer 1997's values at 1 kHz: h lambda reaches ~4 (beyond RK4's 2.78), so sub-steps are needed;
    # a command step from 0 to 1 V at 0.5 s exercises the filter
    t, x, v = _sine(frequency=2.5, amplitude=1e-2, duration=1.0)
    command = np.where(t >= 0.5, 1.0, 0.0)
    vector = _vector(SPENCER_1997)
    force = np.empty(t.size)
    status, substeps = kernel.run_peer(model, t, x, v, command, vector, force)
    assert status == kernel.PEER_SUCCESS
    assert substeps > 2 * t.size  # the stiffness bound did cut the intervals
    reference = _reference(model, t, x, v, command, vector)
    # RK4 at h lambda <= 0.5: fourth order, error ~ (0.5)^5 / 120 of the fast mode per sub-step
    assert np.max(np.abs(force - reference)) <= 2e-4 * np.max(np.abs(reference))


def test_sub_steps_converge_at_fourth_order_where_the_rates_are_smooth():
    # a motion that never reverses keeps z' smooth (|v| and |z| have no kink), so RK4's order shows;
    # at reversals the kinks of |v| and |z| cap it at first order, with errors of ~1e-6 of the peak
    t = np.arange(0.0, 0.3, 1e-3)
    x = 0.05 * t + 3e-3 * np.sin(4 * math.pi * t)
    v = 0.05 + 12e-3 * math.pi * np.cos(4 * math.pi * t)
    command = np.full(t.size, 0.5)
    vector = _vector(SPENCER_1997)
    reference = _reference(kernel.PEER_BOUC_WEN, t, x, v, command, vector)
    errors = []
    rates = (0.5, 0.25, 0.125)
    for rate in rates:
        saved = kernel.SUBSTEP_RATE
        force = np.empty(t.size)
        # the plain-Python body of the kernel at a chosen sub-step size (numba freezes globals)
        kernel.SUBSTEP_RATE = rate
        try:
            status, _ = kernel.run_peer.py_func(kernel.PEER_BOUC_WEN, t, x, v, command, vector, force)
        finally:
            kernel.SUBSTEP_RATE = saved
        assert status == kernel.PEER_SUCCESS
        errors.append(np.max(np.abs(force - reference)))
    order = np.polyfit(np.log(rates), np.log(errors), 1)[0]
    assert 3.5 <= order <= 4.6, (errors, order)


def test_a_state_too_stiff_for_the_sub_step_limit_is_reported():
    t, x, v = _sine()
    vector = _vector({**SPENCER_1997, kernel.P_GAMMA: 1e16, kernel.P_BETA: 1e16, kernel.P_A: 1e9})
    force = np.empty(t.size)
    status, _ = kernel.run_peer(kernel.PEER_BOUC_WEN, t, x, v, np.zeros(t.size), vector, force)
    assert status == kernel.PEER_TOO_STIFF


@dataclass(frozen=True)
class _Recording:
    t_s: np.ndarray
    force_N: np.ndarray
    control: np.ndarray


@dataclass(frozen=True)
class _Motion:
    x_m: np.ndarray
    v_m_s: np.ndarray


@dataclass(frozen=True)
class _Prepared:
    name: str
    recording: _Recording
    motion: _Motion
    mask: np.ndarray


def test_the_fit_recovers_a_bouc_wen_damper_from_data_made_by_an_independent_solver():
    truth = {kernel.P_ALPHA_A: 4e5, kernel.P_ALPHA_B: 2e6, kernel.P_C0_A: 900.0, kernel.P_C0_B: 6000.0,
             kernel.P_K0: 400.0, kernel.P_GAMMA: 1.5e6, kernel.P_BETA: 5e5, kernel.P_A: 1.0, kernel.P_N: 2.0}
    rng = np.random.default_rng(7)
    prepared = []
    for frequency, amplitude in ((1.3, 8e-3), (3.1, 3e-3)):
        for current in (0.0, 0.5, 1.0):
            t, x, v = _sine(frequency=frequency, amplitude=amplitude, sample_hz=500.0, duration=3.0 / frequency + 0.5)
            command = np.full(t.size, current)
            clean = _reference(kernel.PEER_BOUC_WEN, t, x, v, command, _vector(truth)) + 25.0  # a load-cell offset
            noise = 0.01 * np.sqrt(np.mean(clean**2)) * rng.standard_normal(t.size)
            prepared.append(_Prepared(f"{frequency}Hz{current}A", _Recording(t, clean + noise, command),
                                      _Motion(x, v), t >= 1.0 / frequency))
    holdout = ["3.1Hz0.5A"]
    fit = fit_peer(prepared, "bouc_wen", holdout=holdout)
    names = {p.slot: p.name for p in PEERS["bouc_wen"].free}
    for slot in (kernel.P_ALPHA_A, kernel.P_ALPHA_B, kernel.P_C0_B, kernel.P_GAMMA):
        assert fit.params[names[slot]] == pytest.approx(truth[slot], rel=0.1), names[slot]
    assert fit.nrmse_fit < 0.0125 and fit.nrmse_holdout < 0.0125  # the 1 % noise floor, not more
    assert all(offset == pytest.approx(25.0, abs=5.0) for offset in fit.force_offsets_N.values())
    forces = peer_forces("bouc_wen", fit.params, prepared[0])
    assert np.allclose(forces + fit.force_offsets_N[prepared[0].name], fit.forces[prepared[0].name])


def test_a_line_in_the_control_with_a_negative_intercept_is_followed_through_two_er_field_levels():
    # An ER fluid's yield grows faster than linearly (E^1.5): through two field levels the line of alpha
    # meets zero above E = 0.  Two positive coefficients could not follow it (the intercept stopped on
    # its bound: NRMSE 0.31 on a two-level ER set, 0.03 at either level alone).  Data from SciPy's
    # solver (_reference), 1 % noise; the field never reaches the line's zero.
    truth = {kernel.P_ALPHA_A: -3e5, kernel.P_ALPHA_B: 6e5, kernel.P_C0_A: 1500.0, kernel.P_C0_B: 100.0,
             kernel.P_K0: 400.0, kernel.P_GAMMA: 1.5e6, kernel.P_BETA: 5e5, kernel.P_A: 1.0, kernel.P_N: 2.0}
    rng = np.random.default_rng(11)
    prepared = []
    for frequency, amplitude in ((1.3, 8e-3), (3.1, 3e-3)):
        for field in (1.0, 4.0):
            t, x, v = _sine(frequency=frequency, amplitude=amplitude, sample_hz=500.0, duration=3.0 / frequency + 0.5)
            command = np.full(t.size, field)
            clean = _reference(kernel.PEER_BOUC_WEN, t, x, v, command, _vector(truth))
            noise = 0.01 * np.sqrt(np.mean(clean**2)) * rng.standard_normal(t.size)
            prepared.append(_Prepared(f"{frequency}Hz{field}kVmm", _Recording(t, clean + noise, command),
                                      _Motion(x, v), t >= 1.0 / frequency))
    fit = fit_peer(prepared, "bouc_wen", holdout=["3.1Hz1.0kVmm"])
    alpha = lambda field: fit.params["alpha_a_N_m"] + fit.params["alpha_b_N_m_per_unit"] * field  # noqa: E731
    for field in (1.0, 4.0):
        assert alpha(field) == pytest.approx(truth[kernel.P_ALPHA_A] + truth[kernel.P_ALPHA_B] * field, rel=0.1)
    assert fit.params["alpha_a_N_m"] < 0.0
    assert fit.nrmse_fit < 0.0125 and fit.nrmse_holdout < 0.0125
    assert all(error is not None and error > 0.0 for error in fit.stderr.values())


def test_the_control_line_maps_coefficients_to_end_values_and_back_with_its_jacobian():
    from hybridsim.peers.fit import _ControlLine, _Samples

    free = PEERS["spencer"].free
    names = [p.name for p in free]
    samples = [_Samples("a", np.zeros(2), np.zeros(2), np.zeros(2), np.array([0.5, 0.5]), np.zeros(2), np.ones(2, bool)),
               _Samples("b", np.zeros(2), np.zeros(2), np.zeros(2), np.array([3.0, 2.0]), np.zeros(2), np.ones(2, bool))]
    line = _ControlLine.of(free, samples)
    assert (line.u_low, line.u_high) == (0.5, 3.0)
    paired = {(names[a], names[b]) for a, b in line.pairs}
    assert paired == {("alpha_a_N_m", "alpha_b_N_m_per_unit"), ("c0_a_N_s_m", "c0_b_N_s_m_per_unit"),
                      ("c1_a_N_s_m", "c1_b_N_s_m_per_unit")}
    coefficients = np.linspace(-2.0, 7.0, len(free))
    variables = line.to_variables(coefficients)
    a, b = names.index("alpha_a_N_m"), names.index("alpha_b_N_m_per_unit")
    # by hand: the line's values at u = 0.5 and u = 3
    assert variables[a] == pytest.approx(coefficients[a] + 0.5 * coefficients[b])
    assert variables[b] == pytest.approx(coefficients[a] + 3.0 * coefficients[b])
    np.testing.assert_allclose(line.to_coefficients(variables), coefficients, rtol=1e-12, atol=1e-12)
    # the Jacobian against central differences of the (linear) inverse map
    numeric = np.empty((len(free), len(free)))
    for column in range(len(free)):
        step = np.zeros(len(free))
        step[column] = 1e-3
        numeric[:, column] = (np.array(line.to_coefficients(np.array(variables) + step))
                              - np.array(line.to_coefficients(np.array(variables) - step))) / 2e-3
    np.testing.assert_allclose(line.coefficient_jacobian(variables), numeric, rtol=1e-9, atol=1e-12)
    # one control level: the coefficients stay as they are
    assert _ControlLine.of(free, samples[:1]).pairs == ()


def test_the_batch_kernel_gives_each_pair_the_serial_kernels_forces_bit_for_bit():
    """The fits run every (parameter vector, recording) pair in one parallel call: each pair's force
    must be the serial kernel's exactly, statuses included (a too-stiff vector among good ones)."""
    from hybridsim.peers.fit import _Batch, _Samples

    recordings = []
    for index, (frequency, amplitude, rate) in enumerate(((2.0, 5e-3, 1000.0), (4.7, 2e-3, 2000.0), (0.9, 8e-3, 500.0))):
        t, x, v = _sine(frequency, amplitude, rate, duration=1.0)
        command = np.where(np.sin(2 * math.pi * 1.5 * t) > 0, 1.0, 0.0)
        recordings.append(_Samples(f"r{index}", t, x, v, command, np.zeros(t.size), np.ones(t.size, bool)))
    batch = _Batch(recordings)
    stiff = {**SPENCER_1997, kernel.P_GAMMA: 1e16, kernel.P_BETA: 1e16}
    vectors = np.array([_vector(SPENCER_1997), _vector({**SPENCER_1997, kernel.P_ETA: 0.0}), _vector(stiff)])
    for model in (kernel.PEER_BOUC_WEN, kernel.PEER_SPENCER):
        code = type("Model", (), {"code": model})
        force, status = batch.forces(code, vectors)
        for row, vector in enumerate(vectors):
            for index, s in enumerate(recordings):
                serial = np.empty(s.t.size)
                serial_status, _ = kernel.run_peer(model, s.t, s.x, s.v, s.command, vector, serial)
                assert status[row, index] == serial_status
                if serial_status == kernel.PEER_SUCCESS:
                    np.testing.assert_array_equal(batch.part(force[row], index), serial)
        assert np.all(status[:2] == kernel.PEER_SUCCESS) and np.all(status[2] == kernel.PEER_TOO_STIFF)


def test_forward_difference_steps_are_scipys_inside_the_bounds():
    """The batched Jacobian takes SciPy's own two-point steps (its private ``approx_derivative`` is
    the reference): at zero, at both bounds, where a step must turn back, and where the box is
    narrower than the step."""
    from scipy.optimize._numdiff import approx_derivative

    from hybridsim.peers.fit import forward_difference_jacobian, forward_difference_steps

    def fun(theta):
        return np.array([np.sin(theta[0]) * theta[1], np.exp(theta[2]) - theta[3] ** 3, theta.sum(), theta[4] ** 2])

    def batched(points):
        assert all(lower[i] <= p[i] <= upper[i] for p in points for i in range(p.size))  # every step inside the box
        return [fun(p) for p in points]

    x0 = np.array([0.0, 1.0 - 1e-9, -2.5, 3.0, 0.0])
    lower = np.array([-1.0, -1.0, -2.5, 3.0 - 2e-7, 0.0])
    upper = np.array([1.0, 1.0, 0.0, 3.0 + 1e-7, 1e-9])
    f0 = fun(x0)
    expected = approx_derivative(fun, x0, method="2-point", rel_step=1e-6, f0=f0, bounds=(lower, upper))
    np.testing.assert_array_equal(forward_difference_jacobian(batched, x0, f0, lower, upper, 1e-6), expected)
    unbounded = approx_derivative(fun, x0, method="2-point", rel_step=1e-6, f0=f0)
    lower, upper = np.full(5, -np.inf), np.full(5, np.inf)
    assert np.all(forward_difference_steps(x0, lower, upper, 1e-6) != 0.0)
    np.testing.assert_array_equal(forward_difference_jacobian(batched, x0, f0, lower, upper, 1e-6), unbounded)


def test_a_noisy_command_column_around_zero_field_fits_like_the_clean_one():
    # a zero level read with noise puts the lowest control below 0: the line's start there must stay
    # positive (a log of a negative start stopped the fit, and with it the diagnosis)
    import dataclasses

    from hybridsim import nominal_config
    from hybridsim.fitting.preparation import prepare_recording
    from hybridsim.synthetic.generator import synthetic_recording

    damper = nominal_config().damper()
    rng = np.random.default_rng(5)
    clean, noisy = [], []
    for field in (0.0, 4.0, 8.0):
        recording = synthetic_recording(damper, frequency_Hz=1.5, amplitude_m=8e-3, field=field, duration_s=2.5,
                                        sample_hz=500.0, rng=rng, name=f"{field}kV.csv")
        clean.append(prepare_recording(recording))
        command = recording.control + 0.01 * rng.standard_normal(recording.control.size)
        noisy.append(prepare_recording(dataclasses.replace(recording, control=command)))
    assert min(float(p.recording.control.min()) for p in noisy) < 0.0
    reference = fit_peer(clean, "bouc_wen", holdout=[])
    fit = fit_peer(noisy, "bouc_wen", holdout=[])
    assert fit.nrmse_fit == pytest.approx(reference.nrmse_fit, rel=0.1)


def test_the_lines_stay_positive_at_a_held_out_control_outside_the_fit_levels():
    # the lines span every recording the peer is run on: fitted at 2 and 4 kV/mm, run at 0 on the hold-out
    # (spanning the fit recordings only, alpha(0) came out at -2.4e6 N/m and the hold-out NRMSE at 3.5)
    from hybridsim import nominal_config
    from hybridsim.fitting.preparation import prepare_recording
    from hybridsim.synthetic.generator import synthetic_recording

    damper = nominal_config().damper()
    rng = np.random.default_rng(3)
    prepared = [prepare_recording(synthetic_recording(damper, frequency_Hz=1.5, amplitude_m=8e-3, field=field,
                                                      duration_s=2.5, sample_hz=500.0, rng=rng, name=f"{field}kV.csv"))
                for field in (0.0, 2.0, 4.0)]
    fit = fit_peer(prepared, "bouc_wen", holdout=["0.0kV.csv"])
    assert fit.params["alpha_a_N_m"] > 0.0 and fit.params["c0_a_N_s_m"] > 0.0
    assert fit.nrmse["0.0kV.csv"] <= 1.0 + 1e-9
