"""Two effects of real MR dampers (issue 14): the gas spring in parallel and pre-yield flow.

Each kernel form is checked against an independent computation (the closed form; SciPy on
the same ODE written here in plain Python), and each effect is recovered from concealed
synthetic data with the base parameters free."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hybridsim import FieldSchedule, SineMotion, nominal_config, simulate
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.synthetic.generator import synthetic_recording

CONFIG = nominal_config()
NOMINAL = CONFIG.damper()
TRUTH = NOMINAL.replace(damping_N_s_m=0.5 * NOMINAL.damping_N_s_m, stiffness_N_m=0.3 * NOMINAL.stiffness_N_m,
                        yield_force_coeff_N=1.2 * NOMINAL.yield_force_coeff_N)
X = 8e-3


def test_gas_spring_adds_its_closed_form_and_no_loop_area():
    motion = SineMotion(X, 2.0)
    schedule = FieldSchedule.square_wave(4.0, 0.0, 2.0, 2.0)
    stiffness, length, charge = 3000.0, 0.05, 120.0
    seed = simulate(TRUTH, motion, schedule, duration_s=2.0, dt_s=1e-5)
    gas = simulate(TRUTH, motion, schedule, duration_s=2.0, dt_s=1e-5,
                   effects={"gas_spring": {"stiffness_N_m": stiffness, "gas_length_m": length, "charge_force_N": charge}})
    n = 1.4
    closed_form = charge + stiffness * length / n * ((1.0 - seed.x / length) ** -n - 1.0)
    # a short gas column (x/L up to 0.16): the spring is visibly nonlinear, not k x
    assert np.max(np.abs(closed_form - charge - stiffness * seed.x)) > 0.05 * stiffness * X
    assert np.array_equal(gas.x1, seed.x1)  # the fluid path is untouched
    np.testing.assert_allclose(gas.force - seed.force, closed_form, rtol=0, atol=1e-12 * np.max(np.abs(seed.force)))
    # a gas spring stores and returns energy: the loop area is the seed's
    assert gas.loop_area_J == pytest.approx(seed.loop_area_J, rel=1e-10)


def _bilinear(d, fy, k):
    return 2.0 * k * d if abs(d) <= 0.5 * fy / k else k * d + math.copysign(0.5 * fy, d)


def _preyield_reference(damper, ratio, motion, schedule, times):
    """SciPy (DOP853, rtol 1e-11) on the pre-yield flow model, written out without the package.

    ``x1' = kappa / c_pre`` while ``|kappa| <= F_y`` (``c_pre = c / ratio``), and beyond yield
    ``x1' = s F_y / c_pre + (|kappa| - F_y)^2 (|kappa| + F_y / 2) / (c kappa^2)`` (Buckingham-Reiner),
    with the bilinear spring of seed eq. 6; the force is ``kappa(x - x1) + m x''``.  Integrated piecewise
    between the field switches (``F_y`` jumps there), from ``x1 = 0``.
    """
    c, k, m = damper.damping_N_s_m, damper.stiffness_N_m, damper.mass_kg
    c_pre = c / ratio
    omega = 2.0 * math.pi * motion.frequency_Hz

    def rhs(t, state, fy):
        kappa = _bilinear(X * math.sin(omega * t) - state[0], fy, k)
        if abs(kappa) <= fy:
            return [kappa / c_pre]
        magnitude = abs(kappa)
        return [math.copysign(fy / c_pre + (magnitude - fy) ** 2 * (magnitude + 0.5 * fy) / (c * magnitude**2), kappa)]

    edges = list(schedule.times_s) + [times[-1] + 1e-9]
    x1 = [0.0]
    pieces = []
    for start, end, field in zip(edges[:-1], edges[1:], schedule.values):
        fy = damper.yield_force_coeff_N * abs(field) ** damper.yield_exponent
        solution = solve_ivp(rhs, (start, end), x1, method="DOP853", rtol=1e-11, atol=1e-15, dense_output=True, args=(fy,))
        pieces.append((start, end, fy, solution.sol))
        x1 = [solution.y[0, -1]]
    force = np.empty(times.size)
    for i, t in enumerate(times):
        # right-continuous: a sample at a switch belongs to the new field
        start, end, fy, sol = next(p for p in pieces if p[0] <= t < p[1])
        kappa = _bilinear(X * math.sin(omega * t) - sol(t)[0], fy, k)
        force[i] = kappa - m * omega**2 * X * math.sin(omega * t)
    return force


@pytest.mark.parametrize("ratio", [0.01, 0.05])
def test_preyield_flow_matches_scipy_on_the_same_ode(ratio):
    """Field steps between two non-zero levels keep the creep active on both sides of every switch."""
    motion = SineMotion(X, 2.0)
    schedule = FieldSchedule.square_wave(4.0, 2.0, 2.0, 1.5)
    kernel = simulate(TRUTH, motion, schedule, duration_s=1.5, dt_s=1e-5, effects={"preyield_flow": {"viscosity_ratio": ratio}})
    seed = simulate(TRUTH, motion, schedule, duration_s=1.5, dt_s=1e-5)
    reference = _preyield_reference(TRUTH, ratio, motion, schedule, kernel.t)
    peak = np.max(np.abs(reference))
    # the effect is large against the tolerance: the creep changes the force by a quarter of the peak or more
    assert np.max(np.abs(seed.force - reference)) > 0.25 * peak
    # second order: measured 3e-7 of the peak at dt = 1e-5 s (1e-6 at 2e-5 s); 2e-6 is the kernel's
    # discretisation with room, far below the effect
    assert np.max(np.abs(kernel.force - reference)) < 2e-6 * peak
    # the locked damper creeps: x1 moves between successive locked samples (the seed holds it frozen)
    both_locked = (kernel.mode[:-1] == 0) & (kernel.mode[1:] == 0)
    assert np.count_nonzero(both_locked) > 50 and np.all(np.diff(kernel.x1)[both_locked] != 0.0)
    assert np.all(np.diff(seed.x1)[(seed.mode[:-1] == 0) & (seed.mode[1:] == 0)] == 0.0)


def test_preyield_flow_converges_at_second_order():
    motion = SineMotion(X, 4.0)
    schedule = FieldSchedule.square_wave(4.0, 2.0, 4.0, 0.5)
    steps = (4e-5, 2e-5, 1e-5)
    forces = [simulate(TRUTH, motion, schedule, duration_s=0.5, dt_s=dt, effects={"preyield_flow": {"viscosity_ratio": 0.02}}).force
              for dt in steps]
    first, second = np.max(np.abs(forces[0] - forces[1])), np.max(np.abs(forces[1] - forces[2]))
    assert 1.7 < math.log2(first / second) < 2.4


def _recordings(concealed, rng):
    recordings = [synthetic_recording(TRUTH, frequency_Hz=f, amplitude_m=X, field=e, duration_s=2.5 / f, rng=rng,
                                      effects=concealed, name=f"{f:g}Hz_{e:g}kVmm.csv")
                  for f, e in ((1.0, 1.0), (2.0, 2.0), (3.0, 4.0), (2.0, 4.0))]
    return recordings


@pytest.mark.parametrize("name, size, value", [("gas_spring", "stiffness_N_m", 3000.0),
                                               ("preyield_flow", "viscosity_ratio", 0.02)])
def test_recovered_from_concealed_data_with_the_base_parameters_free(name, size, value):
    rng = np.random.default_rng(14)
    recordings = _recordings({name: {size: value}}, rng)
    baseline = fit_recordings(recordings, CONFIG, holdout=["2Hz_4kVmm.csv"])
    fitted = fit_recordings(recordings, CONFIG, start=baseline.damper, effects={name: {}}, holdout=["2Hz_4kVmm.csv"])
    assert fitted.params[f"effects.{name}.{size}"] == pytest.approx(value, rel=0.15)
    for base in ("damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"):
        assert getattr(fitted.damper, base) == pytest.approx(getattr(TRUTH, base), rel=0.05)
    assert fitted.bic < baseline.bic - 10
    assert fitted.nrmse_holdout < baseline.nrmse_holdout


def test_preyield_flow_on_the_general_path_agrees_with_the_seed_solver():
    """A vanishing gas (a volume fraction of 1e-12) puts the flow step on the general path's flow solve
    (the gas spring's; a lag or a temperature alone keeps the seed's flow solve on the bilinear spring):
    the creep and the shifted Bingham flow there must give the seed solver's answer (the same
    discretisation)."""
    motion = SineMotion(X, 2.0)
    schedule = FieldSchedule.square_wave(4.0, 2.0, 2.0, 1.0)
    options = dict(duration_s=1.0, dt_s=1e-5)
    creep = {"preyield_flow": {"viscosity_ratio": 0.02}}
    seed_solver = simulate(TRUTH, motion, schedule, effects=creep, **options)
    general = simulate(TRUTH, motion, schedule, effects={**creep, "entrained_air": {"gas_fraction": 1e-12}},
                       **options)
    assert general.newton_per_step != seed_solver.newton_per_step  # not the same solver
    peak = np.max(np.abs(seed_solver.force))
    assert np.max(np.abs(general.force - seed_solver.force)) < 1e-7 * peak
    assert [e.to_mode for e in general.events] == [e.to_mode for e in seed_solver.events]
