"""The kernel architecture: an effect added through an existing hook, the summary slots, the delayed
channel's model times, and a field switch at the end time."""

import math

import numpy as np
import pytest

from hybridsim import FieldSchedule, SineMotion, effects, nominal_config, simulate
from hybridsim.effects import Effect, Parameter
from hybridsim.kernels import layout
from hybridsim.kernels.lock import run_lock_logic
from hybridsim.simulation.batch import forces_at_sample_times
from hybridsim.simulation.job import SAMPLE_TOLERANCE, prepare, skewed_times

CONFIG = nominal_config()
DAMPER = CONFIG.damper()
MOTION = SineMotion(8e-3, 2.0)

#: A toy effect defined here and nowhere else: a viscous piston force and a constant preload in
#: parallel with the fluid path, through the existing parallel-force hook.
TOY = Effect(
    name="toy_parallel_viscous",
    physics="A test-only dashpot and preload in parallel with the damper: F_p = F_0 + c_p v (closed form).",
    signature="a force proportional to the piston velocity, plus a constant",
    parameters=(
        Parameter("viscous_N_s_m", "N s/m", 0.0, 1e5, 500.0, "parallel viscous coefficient"),
        Parameter("preload_N", "N", -1e4, 1e4, 0.0, "constant parallel force"),
    ),
    route="kernel",
    slots={"parallel.viscous_N_s_m": "viscous_N_s_m", "parallel.preload_N": "preload_N"},
)


@pytest.fixture
def toy():
    effects.register(TOY)
    try:
        yield TOY
    finally:
        effects.REGISTRY.pop(TOY.name)


def test_a_toy_effect_through_the_parallel_hook_matches_its_closed_form(toy):
    viscous, preload = 800.0, 150.0
    schedule = FieldSchedule.square_wave(2.0, 0.0, 4.0, 2.0)
    seed = simulate(CONFIG, MOTION, schedule, duration_s=2.0, dt_s=1e-5)
    with_toy = simulate(CONFIG, MOTION, schedule, duration_s=2.0, dt_s=1e-5,
                        effects={toy.name: {"viscous_N_s_m": viscous, "preload_N": preload}})
    peak = np.max(np.abs(seed.force))
    # the parallel force leaves the fluid path alone and adds F_0 + c_p v to the piston force
    assert np.array_equal(with_toy.x1, seed.x1)
    np.testing.assert_allclose(with_toy.force - seed.force, preload + viscous * seed.v, rtol=0, atol=1e-12 * peak)
    # over the last full cycle the dashpot dissipates pi c_p omega X^2 and the preload none
    omega = 2 * math.pi * MOTION.frequency_Hz
    expected = math.pi * viscous * omega * MOTION.amplitude_m**2
    assert with_toy.loop_area_J - seed.loop_area_J == pytest.approx(expected, rel=1e-8)
    assert with_toy.newton_per_step == seed.newton_per_step  # the flow solves are the seed's


def test_registering_checks_slot_names_and_owners(toy):
    with pytest.raises(ValueError, match="no kernel slot"):
        effects.register(Effect("bad_slot", "x", "x", (TOY.parameters[0],), "kernel", slots={"parallel.nothing": "x"}))
    with pytest.raises(ValueError, match="belongs to seal_friction"):
        effects.register(Effect("bad_owner", "x", "x", (TOY.parameters[0],), "kernel",
                                slots={"parallel.coulomb_force_N": "viscous_N_s_m"}))
    assert "bad_slot" not in effects.names() and "bad_owner" not in effects.names()


def test_summary_slots_have_one_meaning_each():
    slots = {name: getattr(layout, name) for name in dir(layout) if name.startswith("SUM_")}
    assert len(set(slots.values())) == len(slots) and max(slots.values()) < layout.N_SUMMARY


@pytest.mark.parametrize("name", ["thermal_drift", "field_lag", "entrained_air", "fluid_inertia", "flow_yield_loss"])
def test_newton_per_step_counts_iterations_with_an_effect_on(name):
    """Slot 4 was the Newton count, the table extrapolations and the temperature rise: with an
    effect on, newton_per_step read 0 or a temperature.  It counts the flow-step solver's iterations
    now: with a lag or a temperature on the bilinear spring that is the seed's own flow solve (its
    predictor and Halley step: the seed path's count), with gas or a fluid mass the general solve's,
    which starts from the same kind of predictor (of the force) and stops on the error its step
    leaves: about the seed's count too (it was 2.8 and 2.9 per step, from the step start's force
    and with a second evaluation to confirm the first).  The yield loss's joint solve stops on its
    step's error too (1.94 per step when it confirmed each step with a second evaluation)."""
    size = {effects.get(name).size.name: effects.get(name).generator[effects.get(name).size.name]}
    result = simulate(CONFIG, MOTION, 2.0, duration_s=0.5, dt_s=1e-5, effects={name: size})
    seed = simulate(CONFIG, MOTION, 2.0, duration_s=0.5, dt_s=1e-5)
    if name in ("thermal_drift", "field_lag"):
        assert result.newton_per_step == pytest.approx(seed.newton_per_step, rel=0.05)
    else:
        assert 0.5 * seed.newton_per_step <= result.newton_per_step <= 1.3 * seed.newton_per_step


def test_temperature_rise_has_its_own_slot_and_equals_heat_over_capacity():
    """Without cooling the thermal hook's temperature rise is the dissipated energy over the heat
    capacity: the kernel's temperature (its own summary slot) against its dissipation channel."""
    capacity = 200.0
    assembly = effects.assemble({"thermal_drift": {"viscosity_temperature_coeff_per_K": 0.05,
                                                   "heat_capacity_J_per_K": capacity,
                                                   "cooling_conductance_W_per_K": 0.0}}, DAMPER)
    job = prepare(DAMPER, MOTION, 2.0, duration_s=1.0, dt_s=1e-5)
    out = np.zeros((job.sample_times.size, layout.N_OUT))
    summary = np.zeros(layout.N_SUMMARY)
    status, _, n_steps, _ = run_lock_logic(
        job.t_start, job.dt, *MOTION.kernel_arguments(), job.stop_t, job.stop_code, job.stop_yield_force,
        job.stop_damping, job.yield_force_initial, DAMPER.damping_N_s_m, DAMPER.stiffness_N_m, DAMPER.mass_kg, 0.0, math.inf,
        0.0, 8, 1, assembly.slots, out, np.zeros((64, layout.N_EVENT)), summary)
    assert status == layout.SUCCESS
    dissipated = out[-1, layout.OUT_DISSIPATION]
    assert dissipated > 10.0
    assert summary[layout.SUM_TEMPERATURE_RISE] == pytest.approx(dissipated / capacity, rel=1e-12)
    assert 0.5 < summary[layout.SUM_NEWTON_ITERATIONS] / n_steps < 2.0  # the flow solve's count, not a temperature


def test_skewed_times_are_valid_stops_for_every_rate_rounding_and_delay():
    """Issue 13: a 1 kHz recording with 3-decimal time stamps made every channel_skew refit fail --
    clipped copies of shifted times landed 4e-16 s apart, closer than the kernel takes as two stops."""
    dt = 1e-5
    tolerance = SAMPLE_TOLERANCE * dt
    delays = np.arange(-40, 41) * 2.5e-4
    checked = 0
    for rate in (500.0, 1000.0, 1024.0, 2000.0, 5000.0):
        for decimals in range(3, 8):
            stamps = np.round(np.arange(int(0.2 * rate) + 1) / rate + 0.3, decimals)
            stamps = stamps[np.concatenate([[True], np.diff(stamps) > 0])]
            t0, t1 = stamps[0], stamps[-1]
            for delay in delays:
                times, index = skewed_times(stamps, delay, t0, t1, tolerance)
                assert np.all(np.diff(times) > tolerance)
                assert times[0] >= t0 and times[-1] <= t1
                wanted = np.clip(stamps - delay, t0, t1)
                assert np.max(np.abs(times[index] - wanted)) <= tolerance
                checked += 1
    assert checked == 5 * 5 * delays.size


def test_a_channel_skew_refit_on_3_decimal_stamps_runs():
    stamps = np.round(np.arange(0, 301) / 1000.0, 3)
    schedule = FieldSchedule.constant(2.0)
    plain = forces_at_sample_times([DAMPER], MOTION, schedule, sample_times_s=stamps, dt_s=1e-5)[0]
    for samples in (-3, -1, 1, 2):  # whole samples: the shifted copies land (within rounding) on stamps
        delay = samples * 1e-3
        forces = forces_at_sample_times([(DAMPER, {"channel_skew": {"delay_s": delay}})], MOTION, schedule,
                                        sample_times_s=stamps, dt_s=1e-5)
        expected = plain[np.clip(np.arange(stamps.size) - samples, 0, stamps.size - 1)]
        np.testing.assert_allclose(forces[0], expected, rtol=0, atol=1e-9 * np.abs(plain).max())


def test_a_field_switch_at_the_end_time_applies_to_the_last_sample():
    """Issue 13: ``simulate --duration-s 0.75 --field-schedule "0:4,0.25:0,0.5:4,0.75:0"`` reported
    the old field's force at t = 0.75 s; right-continuous, the last sample has the new field.  The
    state is continuous, so the force jumps by the spring's F_y / 2 (seed eq. 6 in flow: k d +
    sign(d) F_y / 2 becomes k d), and the SciPy reference (its own integration) agrees."""
    schedule = FieldSchedule.parse("0:4,0.25:0,0.5:4,0.75:0")
    lock = simulate(CONFIG, MOTION, schedule, duration_s=0.75, dt_s=1e-5)
    reference = simulate(CONFIG, MOTION, schedule, duration_s=0.75, dt_s=1e-5, method="reference")
    assert lock.t[-1] == pytest.approx(0.75) and lock.field[-1] == 0.0 and lock.yield_force[-1] == 0.0
    assert lock.force[-1] == pytest.approx(reference.force[-1], rel=1e-6)
    before = simulate(CONFIG, MOTION, FieldSchedule.parse("0:4,0.25:0,0.5:4"), duration_s=0.75, dt_s=1e-5)
    assert np.array_equal(before.x1, lock.x1)
    jump = lock.force[-1] - before.force[-1]
    assert jump == pytest.approx(-np.sign(lock.force[-1]) * 0.5 * float(DAMPER.yield_force(4.0)), rel=1e-9)
