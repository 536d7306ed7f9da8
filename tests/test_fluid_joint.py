"""fluid_inertia's mass behind a compliant joint: the technique-1 kernel's joint against independent
solutions (the truth generator's RK4 of its own equations, SciPy on the locked phase's linear ODE), its
two limits (no compliance: the mass at the valve; no mass: the seed model), its step control, and the
scan that finds it."""

import math

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, effects, nominal_config, simulate
from hybridsim.kernels import layout
from hybridsim.synthetic import truth

DAMPER = nominal_config().damper()
K = DAMPER.stiffness_N_m
JOINT_MASS = 2.0
SHARE = 0.4
ZETA = 0.1
# the joint holds the share of the locked damper's compliance 1 / 2k, each column the rest
JOINT_STIFFNESS = 2.0 * K / SHARE
COLUMN = K / (1.0 - SHARE)
JOINT_DAMPING = 2.0 * ZETA * math.sqrt((JOINT_STIFFNESS + 2.0 * COLUMN) * JOINT_MASS)
RING = math.sqrt((JOINT_STIFFNESS + 2.0 * COLUMN) / JOINT_MASS)


def _joint(mass=JOINT_MASS, share=SHARE, zeta=ZETA):
    return {"fluid_inertia": {"fluid_mass_kg": mass, "joint_compliance_share": share, "joint_damping_ratio": zeta}}


def _truth_force(test, times):
    """The truth generator's split fluid mass (its own RK4 at 2e-6 s, no lock logic: x1' = chi^-1), its
    columns ``k / (1 - s)`` each and its joint ``2 k / s``."""
    model = truth.TruthModel(truth.TrueBase.from_damper(DAMPER.replace(stiffness_N_m=COLUMN)),
                             (truth.SplitFluidMass(valve_mass_kg=JOINT_MASS, joint_stiffness_N_m=JOINT_STIFFNESS,
                                                   joint_damping_N_s_m=JOINT_DAMPING),))
    return truth.simulate_truth(model, test, sample_times_s=times, max_step_s=2e-6).force_N


@pytest.mark.parametrize("switching", [False, True], ids=["constant_field", "field_switches"])
def test_joint_converges_at_second_order_to_the_truth_generators_split_mass(switching):
    """Reference: the truth generator's own equations (``hybridsim.synthetic.truth_kernel``: the valve mass
    behind a linear joint, the bilinear column, x1' = chi^-1(kappa) with no lock logic), RK4 at 2e-6 s.
    An 8 mm, 2 Hz sine at 3 kV/mm (switched to 0 and back at 0.25 s and 0.5 s): the kernel's force error
    falls as the square of the step (measured on 1 s: 30.6, 7.6, 1.9, 0.48 N at 2e-4 to 2.5e-5 s with the
    switches), and at the step a fit takes (0.15 rad of the ringing per step) it is under 0.2 % of the peak."""
    duration = 0.6
    times = np.arange(0.0, duration, 1.0 / 5000.0)
    test = truth.TestSpec(name="joint", frequency_Hz=2.0, amplitude_m=8e-3, phase_rad=0.0, duration_s=duration,
                          switch_times_s=(0.0, 0.25, 0.5) if switching else (0.0,),
                          field_kV_mm=(3.0, 0.0, 3.0) if switching else (3.0,))
    reference = _truth_force(test, times)
    field = FieldSchedule([0.0, 0.25, 0.5], [3.0, 0.0, 3.0]) if switching else 3.0
    steps = (2e-4, 1e-4, 5e-5)
    errors = []
    for dt in steps:
        result = simulate(DAMPER, SineMotion(8e-3, 2.0), field, duration_s=duration, dt_s=dt, sample_times_s=times,
                          effects=_joint())
        errors.append(float(np.max(np.abs(result.force - reference))))
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.8 < order < 2.3, errors
    fit_step = 0.15 / RING
    result = simulate(DAMPER, SineMotion(8e-3, 2.0), field, duration_s=duration, dt_s=fit_step, sample_times_s=times,
                      effects=_joint())
    assert np.max(np.abs(result.force - reference)) < 2e-3 * np.max(np.abs(reference))
    # and the model differs from the seed model's by far more than that: the joint is not a small correction
    seed = simulate(DAMPER, SineMotion(8e-3, 2.0), field, duration_s=duration, dt_s=fit_step, sample_times_s=times)
    assert np.max(np.abs(seed.force - reference)) > 0.05 * np.max(np.abs(reference))


def test_joint_rings_through_the_locked_phase_as_the_linear_oscillator_does():
    """Reference: SciPy's DOP853 at rtol 1e-11 on the locked phase's linear ODE
    ``m y'' = k_j (x - y) + c_j (x' - y') - 2 k_c y`` (the valve never yields at this field and stroke;
    x1 = 0), force ``m_p a + k_j (x - y) + c_j (x' - y')``.  A 0.2 mm, 30 Hz sine: the mass rings at
    its own frequency on top of the forced response; the kernel follows it to 1e-4 of the peak at
    2e-5 s."""
    from scipy.integrate import solve_ivp

    amplitude, frequency, field = 2e-4, 30.0, 4.0
    assert 2.0 * K * amplitude * 1.5 < DAMPER.yield_force(field)  # locked throughout (a margin for the ringing)
    omega = 2.0 * math.pi * frequency
    joint_stiffness, joint_damping = JOINT_STIFFNESS, JOINT_DAMPING

    def rod(t):
        return amplitude * math.sin(omega * t), amplitude * omega * math.cos(omega * t)

    def rhs(t, state):
        x, v = rod(t)
        y, vy = state
        return [vy, (joint_stiffness * (x - y) + joint_damping * (v - vy) - 2.0 * COLUMN * y) / JOINT_MASS]

    times = np.arange(0.0, 0.1, 1.0 / 20000.0)
    solution = solve_ivp(rhs, (0.0, times[-1]), [0.0, amplitude * omega], method="DOP853", rtol=1e-11, atol=1e-15,
                         t_eval=times, max_step=1e-4)
    x = amplitude * np.sin(omega * times)
    v = amplitude * omega * np.cos(omega * times)
    a = -omega * omega * x
    reference = DAMPER.mass_kg * a + joint_stiffness * (x - solution.y[0]) + joint_damping * (v - solution.y[1])
    result = simulate(DAMPER, SineMotion(amplitude, frequency), field, duration_s=times[-1], dt_s=2e-5,
                      sample_times_s=times, effects=_joint())
    assert np.all(result.mode == layout.LOCKED)
    assert np.max(np.abs(result.force - reference)) < 1e-4 * np.max(np.abs(reference))
    # the ringing is there: the force is not the quasi-static locked spring's, 2k
    assert np.max(np.abs(reference - 2.0 * K * x)) > 0.02 * np.max(np.abs(reference))  # 3.9 %


def test_a_massless_joint_is_no_joint_the_effects_size_zero_is_the_seed_model():
    """The size 0 switches the effect off, a compliant joint included (a massless node is not a mass the
    trapezoid can step): the seed model, bit for bit."""
    motion = SineMotion(8e-3, 2.0)
    seed = simulate(DAMPER, motion, 2.0, duration_s=0.5, dt_s=1e-4, sample_hz=2000.0)
    massless = simulate(DAMPER, motion, 2.0, duration_s=0.5, dt_s=1e-4, sample_hz=2000.0, effects=_joint(mass=0.0))
    np.testing.assert_array_equal(massless.force, seed.force)


def test_no_compliance_is_the_mass_at_the_valve_to_the_bit():
    """A share of 0 (and anything up to ``layout.JOINT_RIGID_SHARE``, where a fit's start just inside the
    bound lands) is the catalogue's first form, the mass between spring and valve, bit for bit; and that
    form is not the joint's (the two places of the mass are different physics)."""
    motion = SineMotion(8e-3, 2.0)
    start = effects.get("fluid_inertia").complete({"fluid_mass_kg": 2.0})
    assert start["joint_compliance_share"] == 0.0
    plain = simulate(DAMPER, motion, 2.0, duration_s=0.5, dt_s=1e-4, sample_hz=2000.0,
                     effects={"fluid_inertia": {"fluid_mass_kg": 2.0}})
    margin = simulate(DAMPER, motion, 2.0, duration_s=0.5, dt_s=1e-4, sample_hz=2000.0,
                      effects={"fluid_inertia": {"fluid_mass_kg": 2.0, "joint_compliance_share": 2e-12}})
    np.testing.assert_array_equal(margin.force, plain.force)
    behind = simulate(DAMPER, motion, 2.0, duration_s=0.5, dt_s=1e-4, sample_hz=2000.0, effects=_joint(mass=2.0))
    assert np.max(np.abs(behind.force - plain.force)) > 0.05 * np.max(np.abs(plain.force))


def test_a_step_too_coarse_for_the_joints_ringing_is_reported():
    """Past a radian per step the ringing is damped, not followed: the result says so, with the step that
    would follow it; at a step that follows it, no warning."""
    coarse = simulate(DAMPER, SineMotion(8e-3, 2.0), 2.0, duration_s=0.1, dt_s=1.5 / RING, effects=_joint())
    assert coarse.status == 0 and any("rings at" in w and "damped, not followed" in w for w in coarse.warnings)
    fine = simulate(DAMPER, SineMotion(8e-3, 2.0), 2.0, duration_s=0.1, dt_s=0.5 / RING, effects=_joint())
    assert not any("rings at" in w for w in fine.warnings)


def test_a_fit_cuts_its_step_for_the_joints_ringing():
    assembly = effects.assemble({"fluid_inertia": effects.get("fluid_inertia").complete(_joint()["fluid_inertia"])},
                                DAMPER)
    ring = RING
    assert assembly.joint_ring_rate_rad_s == pytest.approx(ring, rel=1e-12)
    for dt in (1e-5, 1e-4, 1.0 / 3000.0, 2e-3):
        step = assembly.fit_step_s(dt)
        substeps = dt / step
        assert substeps == pytest.approx(round(substeps), abs=1e-9)
        assert ring * step <= effects.JOINT_STEP_RATE * (1 + 1e-12) or round(substeps) == effects.JOINT_MAX_SUBSTEPS
        assert round(substeps) == 1 or ring * dt / (round(substeps) - 1) > effects.JOINT_STEP_RATE  # the fewest
    at_valve = effects.assemble({"fluid_inertia": effects.get("fluid_inertia").complete({"fluid_mass_kg": 2.0})}, DAMPER)
    assert at_valve.joint_ring_rate_rad_s == 0.0 and at_valve.fit_step_s(1e-3) == 1e-3


def test_the_scan_sets_a_parameter_and_its_partners_together():
    """A scan value of a parameter with scan partners sets them all (``fitting.scan``): the best tuple wins."""
    from hybridsim.fitting.parameters import Parameter, Parameters
    from hybridsim.fitting.scan import scan_start

    parameters = Parameters([
        Parameter("mass", 0.0, 0.0, 10.0, effect="e", scan=((0.0, 0.0), (1.0, 0.5), (2.0, 0.25)), scan_partners=("share",)),
        Parameter("share", 0.0, 0.0, 2.0, effect="e"),
    ])

    class Objective:
        def __init__(self):
            self.parameters = parameters
            self.seen = []

        def residual(self, vector):
            self.seen.append(tuple(vector))
            return np.array([vector[0] - 2.0, vector[1] - 0.25])  # best at the third pair

        def jacobian(self, vector):
            return np.eye(2)

    objective = Objective()
    start = scan_start(objective, np.zeros(2), (np.zeros(2), np.array([10.0, 2.0])))
    assert tuple(start) == (2.0, 0.25)
    assert (1.0, 0.5) in objective.seen and (0.0, 0.0) in objective.seen


def test_a_fit_holds_what_the_form_its_scan_chose_does_not_use():
    """The mass at the valve (share 0) leaves the joint's share and damping ratio acting on nothing: a fit
    that starts there holds both (a difference in the share would step into the other form, and neither
    counts in an information criterion); a mass behind a joint frees all three; a scan frees all three."""
    from hybridsim.fitting.parameters import held_to_form, model_parameters

    effect = effects.get("fluid_inertia")
    at_valve = effect.complete({"fluid_mass_kg": 2.0})
    behind_joint = _joint()["fluid_inertia"]
    assert effect.held_by_form(at_valve) == ("joint_compliance_share", "joint_damping_ratio")
    assert effect.free_parameters(at_valve) == ("fluid_mass_kg",)
    assert effect.free_parameters(at_valve, forms_open=True) == tuple(p.name for p in effect.parameters)
    assert effect.held_by_form(behind_joint) == () and len(effect.free_parameters(behind_joint)) == 3
    # the share the kernel takes for none is the share a fit holds
    assert effect.held_by_form({**behind_joint, "joint_compliance_share": layout.JOINT_RIGID_SHARE})
    assert not effect.held_by_form({**behind_joint, "joint_compliance_share": 2 * layout.JOINT_RIGID_SHARE})

    for values, kept_names in ((at_valve, ["damping_N_s_m", "fluid_mass_kg"]),
                               (behind_joint, ["damping_N_s_m", *(p.name for p in effect.parameters)])):
        scanned = model_parameters(DAMPER, ["damping_N_s_m"], {"fluid_inertia": values}, forms_open=True)
        assert len(scanned.varying) == 4
        held, kept = held_to_form(scanned)
        assert [p.name for p in held.varying] == kept_names
        assert [scanned.varying[j].name for j in kept] == kept_names
        # the set the fold refits build from the fitted values is the fit's own
        fold_set = model_parameters(DAMPER, ["damping_N_s_m"], {"fluid_inertia": values})
        assert [(p.name, p.lower, p.upper) for p in fold_set.varying] == [(p.name, p.lower, p.upper) for p in held.varying]
    # a fit that chose the joint keeps to it: its share stays clear of the kernel's switch to the valve form
    joint_share = held_to_form(model_parameters(DAMPER, [], {"fluid_inertia": behind_joint}, forms_open=True))[0][
        "fluid_inertia", "joint_compliance_share"]
    assert joint_share.lower > layout.JOINT_RIGID_SHARE and joint_share.vary


def test_the_local_fit_after_a_scan_that_chose_the_valve_form_runs_without_the_joint(monkeypatch):
    """What ``fit_recordings`` hands the least-squares solver once the scan chose the mass at the valve:
    the vector, bounds and steps of the held set, the scan's steps and counts carried over."""
    from hybridsim.fitting import calibration
    from hybridsim.synthetic.generator import synthetic_recording

    class Captured(Exception):
        pass

    handed = {}

    def capture(objective, start, bounds, **options):
        handed.update(objective=objective, start=start, bounds=bounds)
        raise Captured

    monkeypatch.setattr(calibration, "solve", capture)
    recording = synthetic_recording(DAMPER, frequency_Hz=2.0, amplitude_m=8e-3, field=2.0, duration_s=1.0,
                                    sample_hz=1000.0, force_noise=0.0, effects={"fluid_inertia": {"fluid_mass_kg": 4.0}})
    with pytest.raises(Captured):
        calibration.fit_recordings([recording], nominal_config(), free=["damping_N_s_m"], updating=False, holdout=[],
                                   effects={"fluid_inertia": {}})
    objective = handed["objective"]
    assert [p.name for p in objective.parameters.varying] == ["damping_N_s_m", "fluid_mass_kg"]
    assert objective.parameters["fluid_inertia", "joint_compliance_share"].value == 0.0
    assert objective.parameters["fluid_inertia", "fluid_mass_kg"].value == 4.0  # the scan's pick: the truth
    lower, upper = handed["bounds"]
    assert handed["start"].size == lower.size == upper.size == objective.steps.size == 2
    assert np.all(lower <= handed["start"]) and np.all(handed["start"] <= upper)
    # the mass's difference step is the one set at the fit's start (0.05 kg), whether or not a scan held anything
    from hybridsim.fitting.parameters import EFFECT_RELATIVE_FD_STEP
    assert objective.steps[1] == pytest.approx(EFFECT_RELATIVE_FD_STEP * effects.get("fluid_inertia").size.start, rel=1e-12)
    # the scan evaluated every scan value on the same objective: its count goes on
    assert objective.nfev >= len(effects.get("fluid_inertia").size.scan)


@pytest.mark.parametrize("share", [0.1, 0.32])
def test_a_light_joint_at_a_step_it_cannot_follow_is_damped_to_its_resolved_solution(share):
    """A fit may try a 1 g joint mass (its bounds allow it).  Its ringing (40-50 kHz) is far beyond the
    16 sub-steps a fit cuts its step into; the trapezoidal rule left it undamped, and the column's
    linearisation error grew it: on this 1 Hz, 8 mm test with field switches every 0.25 s, peaks of
    9 933 N (share 0.1) and 3 846 N (0.32) against 1 984 N, and a proof set's fit went non-finite
    (exit 1).  Past a radian per step the theta method damps it.  Reference: the same model at a step
    that resolves the ringing (0.11 rad per step, 4e-7 s, the trapezoid's regime), where the ringing
    decays within 0.1 ms (damping ratio 0.1): at the samples, within 1e-3 of the peak (measured
    0.1 N and 0.37 N of 1 984 N)."""
    from hybridsim.simulation.batch import forces_at_sample_times

    times = np.arange(0.0, 2.0, 1e-3)
    motion = SineMotion(8e-3, 1.056)
    schedule = FieldSchedule([0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75], [0.0, 3.0, 0.0, 3.0, 0.0, 3.0, 0.0, 3.0])
    model = _joint(mass=1e-3, share=share, zeta=0.1)
    assembly = effects.assemble({"fluid_inertia": effects.get("fluid_inertia").complete(model["fluid_inertia"])}, DAMPER)
    dt = 1.0 / 3000.0
    assert assembly.joint_ring_rate_rad_s * assembly.fit_step_s(dt) > 3.0  # the fit's step cannot follow the ringing
    coarse = forces_at_sample_times([(DAMPER, model)], motion, schedule, sample_times_s=times, dt_s=dt)[0]
    fine_step = 4e-7
    assert assembly.joint_ring_rate_rad_s * fine_step < 0.15
    resolved = simulate(DAMPER, motion, schedule, sample_times_s=times, duration_s=times[-1], dt_s=fine_step, effects=model)
    assert np.max(np.abs(coarse - resolved.force)) < 1e-3 * np.max(np.abs(resolved.force))
