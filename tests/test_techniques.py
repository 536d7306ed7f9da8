"""Technique 1 (lock logic) and technique 2 (inverse function): anchors, cross-check, convergence.

Closed-form anchors first; then lock vs inverse at the seed's conditions; then
observed orders from dt halving against the SciPy reference at tight tolerance.
"""

import math

import numpy as np
import pytest

from hybridsim.simulation import status as codes
from hybridsim.model.config import nominal_config
from hybridsim.errors import InputError, NumericalError
from hybridsim.model.inputs import FieldSchedule, SampledMotion, SineMotion
from hybridsim.model.params import DamperParameters
from hybridsim.simulation.methods import compare, simulate
from twins import inverse_twin, lock_logic_twin

CONFIG = nominal_config()
DAMPER = CONFIG.damper()
X = 8e-3  # the seed's amplitude, m


def fig19_schedule(duration=1.5):
    """Seed Fig. 19: 0 <-> 4 kV/mm, on for one 4 Hz cycle, off for one."""
    return FieldSchedule.square_wave(4.0, 0.0, 4.0, duration)


# --- closed-form anchors -------------------------------------------------------------------------


def maxwell_loop_area(c, k, omega, amplitude):
    """Steady cycle of a Newtonian dashpot c in series with a linear spring k (E = 0).

    Complex stiffness Z = i w c k / (k + i w c), loop area = pi X^2 Im Z
    = pi X^2 w c / (1 + (w c / k)^2); -> pi c w X^2 as k -> infinity.
    """
    return math.pi * amplitude**2 * omega * c / (1.0 + (omega * c / k) ** 2)


def maxwell_force(t, c, k, m, omega, amplitude):
    """Force of the E = 0 model from rest (x1(0) = 0), x = X sin(w t): exact, transient included.

    c x1' = k (x - x1) with lambda = k / c: x1 = X lambda / (lambda^2 + w^2)
    (lambda sin w t - w cos w t + w e^{-lambda t});  F = k (x - x1) + m x''.
    """
    lam = k / c
    x1 = amplitude * lam / (lam**2 + omega**2) * (lam * np.sin(omega * t) - omega * np.cos(omega * t) + omega * np.exp(-lam * t))
    x = amplitude * np.sin(omega * t)
    return k * (x - x1) - m * amplitude * omega**2 * np.sin(omega * t)


@pytest.mark.parametrize("method", ["lock", "inverse", "reference"])
def test_newtonian_loop_area_closed_form(method):
    omega = 2 * math.pi * 2.0
    result = simulate(CONFIG, SineMotion(X, 2.0), 0.0, method=method, duration_s=1.0, dt_s=1e-5)
    exact = maxwell_loop_area(DAMPER.damping_N_s_m, DAMPER.stiffness_N_m, omega, X)
    assert result.loop_area_J == pytest.approx(exact, rel=1e-7)


@pytest.mark.parametrize("method", ["lock", "inverse"])
def test_newtonian_stiff_spring_gives_pi_c_omega_x2(method):
    # docs/design.md section 3 anchor: E = 0, k large -> pi c w X^2 within 1e-4
    stiff = DAMPER.replace(stiffness_N_m=1000 * DAMPER.stiffness_N_m)
    dt = 1e-5 if method == "lock" else 2e-6  # RK4 needs k dt / c <= 2.5
    result = simulate(stiff, SineMotion(X, 2.0), 0.0, method=method, duration_s=0.55, dt_s=dt, loop_window_s=(0.05, 0.55))
    omega = 2 * math.pi * 2.0
    assert result.loop_area_J == pytest.approx(math.pi * DAMPER.damping_N_s_m * omega * X**2, rel=1e-4)


def test_newtonian_force_trace_closed_form():
    # The trapezoidal rule's error on the start-up transient e^{-lambda t} peaks near
    # (lambda dt)^2 / (12 e) of its size: ~3e-6 at dt = 1e-5; halving dt quarters it.
    omega = 2 * math.pi * 3.0
    errors = []
    for dt in (2e-5, 1e-5):
        result = simulate(CONFIG, SineMotion(X, 3.0), 0.0, method="lock", duration_s=0.7, dt_s=dt)
        exact = maxwell_force(result.t, DAMPER.damping_N_s_m, DAMPER.stiffness_N_m, DAMPER.mass_kg, omega, X)
        errors.append(np.max(np.abs(result.force - exact)) / np.max(np.abs(exact)))
    assert errors[1] < 1e-5
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)


def test_rigid_plastic_parallelogram():
    # mu -> 0: 4 F_y X - 2 F_y^2 / k; the Bingham excess force vanishes like sqrt(c), so the
    # error must fall by ~sqrt(10) per decade of c and be under 1e-3 at c = 0.01 N s/m
    k = 1.0e6
    fy = float(DAMPER.yield_force(2.0))
    exact = 4 * fy * X - 2 * fy**2 / k
    errors = []
    for c in (1.0, 0.1, 0.01):
        plastic = DAMPER.replace(damping_N_s_m=c, stiffness_N_m=k)
        result = simulate(plastic, SineMotion(X, 2.0), 2.0, method="lock", duration_s=1.0, dt_s=1e-5)
        errors.append(result.loop_area_J / exact - 1.0)
    assert all(e > 0 for e in errors)
    assert errors[-1] < 1e-3
    slope = np.polyfit(np.log([1.0, 0.1, 0.01]), np.log(errors), 1)[0]
    assert slope == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize("frequency, field", [(1.0, 2.0), (2.0, 0.0), (3.0, 5.0), (4.0, 3.0)])
@pytest.mark.parametrize("method", ["lock", "inverse"])
def test_loop_area_equals_dissipation(method, frequency, field):
    result = simulate(CONFIG, SineMotion(X, frequency), field, method=method, duration_s=2.0 / frequency, dt_s=1e-5)
    assert result.loop_area_J == pytest.approx(result.dissipated_J, rel=1e-4)
    # the kernel's step-resolution integral, not a 1 kHz trapezoid (which is off by more)
    assert result.loop_area_J > 0


# --- cross-check at the seed's conditions --------------------------------------------------------


@pytest.mark.parametrize("frequency", [1.0, 2.0, 3.0, 4.0])
@pytest.mark.parametrize("field", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
def test_lock_and_inverse_agree_at_seed_conditions(frequency, field):
    both = compare(CONFIG, SineMotion(X, frequency), field, with_reference=False, duration_s=2.0 / frequency, dt_s=1e-5)
    assert both.loop_area_rel_diff < 1e-4
    assert both.force_max_abs_diff_N < 2e-3 * np.max(np.abs(both.inverse.force))
    assert [(e.from_mode, e.to_mode) for e in both.lock.events] == [(e.from_mode, e.to_mode) for e in both.inverse.events]
    times_lock = np.array([e.t_s for e in both.lock.events])
    times_inverse = np.array([e.t_s for e in both.inverse.events])
    assert np.max(np.abs(times_lock - times_inverse), initial=0.0) < 1e-6


def test_lock_inverse_reference_agree_with_field_steps():
    both = compare(CONFIG, SineMotion(X, 4.0), fig19_schedule(), duration_s=1.5, dt_s=1e-5)
    peak = np.max(np.abs(both.reference.force))
    assert both.loop_area_rel_diff < 1e-4
    assert both.force_max_abs_diff_N < 2e-3 * peak
    for result in (both.lock, both.inverse):
        assert np.max(np.abs(result.force - both.reference.force)) < 2e-3 * peak
        assert result.loop_area_J == pytest.approx(both.reference.loop_area_J, rel=1e-6)
        assert len(result.events) == len(both.reference.events)
    causes = {e.cause for e in both.lock.events}
    assert causes == {"unlock", "flow_reversal", "field_step"}


def test_dynamic_hedstrom_lock_and_inverse_match_the_reference():
    """The flow_yield_loss physics (dynamic Hedstrom, seed section 6) through technique 1's bracketed
    Newton in v and technique 2's Newton inverse, against the SciPy reference at rtol 1e-11."""
    lossy = CONFIG.damper().replace(hedstrom_loss=0.25, hedstrom_transition_speed_m_s=0.05)
    both = compare(lossy, SineMotion(X, 4.0), fig19_schedule(), duration_s=1.5, dt_s=1e-5)
    peak = np.max(np.abs(both.reference.force))
    for result in (both.lock, both.inverse):
        assert np.max(np.abs(result.force - both.reference.force)) < 2e-3 * peak
        assert result.loop_area_J == pytest.approx(both.reference.loop_area_J, rel=1e-5)
    # the loss is visible: the chains break down at speed, the peak force falls
    ideal = simulate(CONFIG, SineMotion(X, 4.0), fig19_schedule(), duration_s=1.5, dt_s=1e-5)
    assert ideal.peak_force_N > 1.1 * both.lock.peak_force_N


# --- convergence orders --------------------------------------------------------------------------

STEPS = np.array([4e-4, 2e-4, 1e-4, 5e-5])


def observed_orders(field, frequency, duration, method, **options):
    motion = SineMotion(X, frequency)
    reference = simulate(CONFIG, motion, field, method="reference", duration_s=duration, reference_rtol=1e-12)
    ref_times = np.array([e.t_s for e in reference.events])
    rows = []
    for dt in STEPS:
        result = simulate(CONFIG, motion, field, method=method, duration_s=duration, dt_s=dt, **options)
        times = np.array([e.t_s for e in result.events])
        assert times.size == ref_times.size
        rows.append(
            (
                abs(result.loop_area_J / reference.loop_area_J - 1),
                np.max(np.abs(result.force - reference.force)) / np.max(np.abs(reference.force)),
                np.max(np.abs(times - ref_times)),
            )
        )
    rows = np.array(rows)
    orders = [np.polyfit(np.log(STEPS), np.log(rows[:, j]), 1)[0] for j in range(3)]
    return dict(zip(("area", "force", "events"), orders)), rows


@pytest.mark.parametrize("field, frequency", [(2.0, 2.0), ("fig19", 4.0)])
def test_technique_1_is_second_order_with_event_location(field, frequency):
    field = fig19_schedule(1.0) if field == "fig19" else field
    orders, rows = observed_orders(field, frequency, 1.0, "lock")
    for name in ("area", "force", "events"):
        assert 1.8 < orders[name] < 2.3, (name, orders)
    # at dt = 5e-5 the errors are far below the cross-check tolerances
    assert rows[-1, 0] < 1e-6 and rows[-1, 1] < 1e-4


def test_technique_1_event_times_first_order_without_location():
    orders, _ = observed_orders(fig19_schedule(1.0), 4.0, 1.0, "lock", locate_events=False)
    assert 0.6 < orders["events"] < 1.3
    assert orders["area"] > 1.8  # chi^-1 has zero gradient at yield: a late switch costs O(dt^3) locally


def test_technique_2_order_with_kink():
    orders, _ = observed_orders(fig19_schedule(1.0), 4.0, 1.0, "inverse")
    # the kink of the right-hand side at |kappa| = F_y limits RK4: about 3 for force and area
    assert orders["force"] > 2.5
    assert orders["area"] > 2.5
    orders_constant, _ = observed_orders(2.0, 2.0, 1.0, "inverse")
    assert orders_constant["force"] > 2.4
    assert orders_constant["area"] > 1.8


# --- event residuals, twins ----------------------------------------------------------------------


@pytest.mark.parametrize("method", ["lock", "inverse"])
def test_event_residuals(method):
    result = simulate(CONFIG, SineMotion(X, 4.0), fig19_schedule(1.0), method=method, duration_s=1.0, dt_s=1e-5)
    motion = SineMotion(X, 4.0)
    schedule = fig19_schedule(1.0)
    checked = 0
    for event in result.events:
        if event.cause == "field_step":
            continue
        x, _, _ = motion.evaluate(event.t_s)
        fy = float(DAMPER.yield_force(schedule.value_at(event.t_s)))
        spring = 2 * DAMPER.stiffness_N_m * (float(x) - event.x1_m)  # locked branch at the boundary
        tolerance = 1e-6 if method == "lock" else 2e-2  # technique 2 locates on its Hermite interpolant
        assert abs(abs(spring) - fy) < tolerance * max(fy, 1.0), event
        checked += 1
    assert checked >= 8


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kernels_match_plain_python_twins(seed):
    rng = np.random.default_rng(seed)
    c = float(rng.uniform(500, 6000))
    k = float(rng.uniform(3e5, 4e6))
    m = float(rng.uniform(0, 5))
    fy = float(rng.uniform(0, 2000)) if seed != 3 else 0.0
    amplitude = float(rng.uniform(2e-3, 1e-2))
    frequency = float(rng.uniform(1, 5))
    dt, duration = 2e-4, 0.4
    damper = DamperParameters(damping_N_s_m=c, yield_force_coeff_N=fy, yield_exponent=1.0, stiffness_N_m=k, mass_kg=m)
    motion = SineMotion(amplitude, frequency)
    times, forces, work, events = lock_logic_twin(c, k, m, fy, amplitude, frequency, dt, duration)
    kernel = simulate(damper, motion, 1.0, method="lock", duration_s=duration, dt_s=dt,
                      sample_times_s=np.array(times), loop_window_s=(0.0, duration))
    peak = np.max(np.abs(forces))
    assert np.max(np.abs(kernel.force - np.array(forces))) < 1e-9 * peak
    assert kernel.loop_area_J == pytest.approx(work, rel=1e-10)
    assert [(e.from_mode, e.to_mode) for e in kernel.events] == [(a, b) for _, a, b in events]
    assert np.allclose([e.t_s for e in kernel.events], [t for t, _, _ in events], rtol=0, atol=1e-12)
    times, forces, work = inverse_twin(c, k, m, fy, amplitude, frequency, dt, duration)
    kernel = simulate(damper, motion, 1.0, method="inverse", duration_s=duration, dt_s=dt,
                      sample_times_s=np.array(times), loop_window_s=(0.0, duration))
    assert np.max(np.abs(kernel.force - np.array(forces))) < 1e-10 * peak
    assert kernel.loop_area_J == pytest.approx(work, rel=1e-12)


# --- lookup table, sampled motion ----------------------------------------------------------------


def test_lookup_table_error_measured_and_small():
    from hybridsim.simulation.lookup import build_inverse_table, table_error

    table = build_inverse_table(DAMPER, control_max=5.0, force_max_N=8000.0)
    error = table_error(table, DAMPER)
    # the table is built from the forward function; its interpolation error against the
    # exact inverse is measured, not assumed: on grid fields it is tiny, between grid
    # fields the kink at F_y interpolated across fields dominates
    assert error["grid_rows_max_abs_m_s"] < 1e-4
    assert error["max_rel_to_peak"] < 0.05
    result_table = simulate(CONFIG, SineMotion(X, 2.0), 2.0, method="inverse", inverse="table", table=table, duration_s=1.0, dt_s=1e-5)
    result_exact = simulate(CONFIG, SineMotion(X, 2.0), 2.0, method="inverse", duration_s=1.0, dt_s=1e-5)
    assert result_table.loop_area_J == pytest.approx(result_exact.loop_area_J, rel=1e-4)
    assert np.max(np.abs(result_table.force - result_exact.force)) < 2e-3 * np.max(np.abs(result_exact.force))


@pytest.mark.parametrize("table", ["even", "rounded", "jittered", "uneven", "two samples", "three samples",
                                   "four samples"])
def test_interval_search_matches_bisection(table):
    """The guessed-index search gives the plain bisection's index on any table: numpy's
    ``searchsorted(..., 'right') - 1``, clamped, for a number, and 0 for a NaN time."""
    from hybridsim.kernels.motion import _find_interval

    rng = np.random.default_rng(7)
    times = {
        "even": np.arange(2001) / 1000.0,
        "rounded": np.round(np.arange(3001) / 1024.0, 4),  # 1024 Hz written with 4 decimals: uneven steps
        "jittered": np.arange(1500) * 2e-3 + rng.uniform(-4e-4, 4e-4, 1500),
        "uneven": np.cumsum(rng.exponential(1e-3, 800) + 1e-6),  # the guess is far off: bisection takes over
        "two samples": np.array([0.0, 1e-3]),
        "three samples": np.array([0.0, 1e-3, 5e-3]),
        "four samples": np.array([0.0, 1e-3, 1.5e-3, 5e-3]),
    }[table]
    assert np.all(np.diff(times) > 0.0)
    span = times[-1] - times[0]
    queries = np.concatenate([
        times, times[:-1] + 0.5 * np.diff(times),  # every sample time and every midpoint
        rng.uniform(times[0] - 0.1 * span, times[-1] + 0.1 * span, 5000),  # beyond both ends too
        [times[0] - 1.0, times[-1] + 1.0, np.nextafter(times[-1], -np.inf), np.nextafter(times[0], np.inf),
         -np.inf, np.inf],
    ])
    expected = np.clip(np.searchsorted(times, queries, side="right") - 1, 0, times.size - 2)
    found = np.array([_find_interval(times, q) for q in queries])
    np.testing.assert_array_equal(found, expected)
    # as the plain bisection answered a NaN time; compiled, int(NaN) would not raise, so the Python too
    for search in (_find_interval, getattr(_find_interval, "py_func", _find_interval)):
        assert search(times, math.nan) == 0


def test_sampled_motion_reproduces_sine():
    t = np.arange(0, 1.0 + 1e-12, 1e-3)
    sine = SineMotion(X, 2.0)
    x, v, a = sine.evaluate(t)
    exact_samples = SampledMotion.exact(t, x, v, a)
    smoothed = SampledMotion.from_samples(t, x)
    reference = simulate(CONFIG, sine, 2.0, method="lock", duration_s=1.0, dt_s=1e-5)
    for motion, tolerance in ((exact_samples, 2e-3), (smoothed, 5e-3)):
        result = simulate(CONFIG, motion, 2.0, method="lock", duration_s=1.0, dt_s=1e-5, loop_window_s=(0.5, 1.0))
        assert result.loop_area_J == pytest.approx(reference.loop_area_J, rel=tolerance)
        assert np.max(np.abs(result.force - reference.force)) < 2 * tolerance * np.max(np.abs(reference.force))


@pytest.mark.parametrize("change, key, message", [
    (lambda t, x: (t[:1], x[:1]), "t_s", "at least 2 samples"),
    (lambda t, x: (np.where(np.arange(t.size) == 7, np.nan, t), x), "t_s", "not finite at index 7"),
    (lambda t, x: (t, np.where(np.arange(x.size) == 3, np.inf, x)), "x_m", "not finite at index 3"),
    (lambda t, x: (np.where(np.arange(t.size) == 5, t[4], t), x), "t_s", r"strictly increasing: t_s\[5\]"),
    (lambda t, x: (t[::-1].copy(), x), "t_s", "strictly increasing"),
    (lambda t, x: (t, x[:-1]), "t_s", "one length"),
    (lambda t, x: (t.reshape(2, -1), x.reshape(2, -1)), "t_s", "1-D"),
])
def test_a_sampled_motion_table_is_checked(change, key, message):
    """The kernels read the table unchecked (interval search, Hermite): a bad table is refused at
    construction, naming the array and the index, for ``exact`` as for ``from_samples``."""
    t = np.arange(0.0, 0.02, 1e-3)
    t_bad, x_bad = change(t, np.sin(t))
    for build in (lambda: SampledMotion.exact(t_bad, x_bad, np.zeros(x_bad.shape), np.zeros(x_bad.shape)),
                  lambda: SampledMotion(np.asarray(t_bad, float), np.asarray(x_bad, float), np.zeros(x_bad.shape),
                                        np.zeros(x_bad.shape))):
        with pytest.raises(InputError, match=message) as caught:
            build()
        assert caught.value.key == key


# --- trouble is reported, never hung on ----------------------------------------------------------


def test_step_too_large_for_rk4_is_refused():
    with pytest.raises(InputError, match="too large for stability") as caught:
        simulate(CONFIG, SineMotion(X, 2.0), 2.0, method="inverse", duration_s=1.0, dt_s=4e-3)
    assert caught.value.key == "dt"


def test_step_too_large_for_the_motion_is_refused():
    with pytest.raises(InputError, match="steps per motion period"):
        simulate(CONFIG, SineMotion(X, 4.0), 2.0, method="lock", duration_s=1.0, dt_s=1e-2)


def test_thousand_switches_per_second_refused():
    times = np.arange(0, 1.0, 1e-3)
    schedule = FieldSchedule(times, np.where(np.arange(times.size) % 2 == 0, 2.0, 0.0))
    with pytest.raises(InputError, match="switches per second"):
        simulate(CONFIG, SineMotion(X, 2.0), schedule, method="lock", duration_s=1.0, dt_s=1e-5)


def test_field_beyond_fluid_range_refused():
    with pytest.raises(InputError, match="beyond the fluid's rated range"):
        simulate(CONFIG, SineMotion(X, 2.0), 50.0, method="lock", duration_s=1.0)


def test_chattering_reported_not_hung():
    # zero field: every flow reversal is an instantaneous lock + unlock (two switches in one
    # step); allowing one switch per step must stop with a clear chattering status
    with pytest.raises(NumericalError, match="chattering") as caught:
        simulate(CONFIG, SineMotion(X, 2.0), 0.0, method="lock", duration_s=1.0, dt_s=1e-5, max_switches_per_step=1)
    assert caught.value.status == codes.CHATTERING
    assert 0.0 < caught.value.time_s < 1.0
    partial = simulate(CONFIG, SineMotion(X, 2.0), 0.0, method="lock", duration_s=1.0, dt_s=1e-5,
                       max_switches_per_step=1, check=False)
    assert partial.status == codes.CHATTERING


def test_unknown_keyword_raises():
    with pytest.raises(TypeError):
        simulate(CONFIG, SineMotion(X, 2.0), 2.0, duration_s=1.0, timestep=1e-5)


# --- regression of the loop area against golden values from the SciPy reference -----------------

GOLDEN = __import__("json").loads((__import__("pathlib").Path(__file__).parent / "golden" / "loop_areas.json").read_text())


@pytest.mark.parametrize("row", GOLDEN["rows"], ids=lambda r: f"{r['frequency_Hz']}Hz-{r['field_kV_per_mm']}")
@pytest.mark.parametrize("method", ["lock", "inverse"])
def test_loop_area_regression(method, row):
    # golden values: tests/golden/make_loop_areas.py (scipy reference at rtol 1e-12, not the code under test)
    field = fig19_schedule(1.5) if row["field_kV_per_mm"] == "fig19" else row["field_kV_per_mm"]
    result = simulate(CONFIG, SineMotion(X, row["frequency_Hz"]), field, method=method, duration_s=row["duration_s"], dt_s=1e-5)
    assert list(result.loop_window_s) == pytest.approx(row["loop_window_s"], abs=1e-12)
    assert result.loop_area_J == pytest.approx(row["loop_area_J"], rel=1e-6)
