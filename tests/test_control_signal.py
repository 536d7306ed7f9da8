"""A logged control column read as a measured signal (hybridsim.model.control_signal)."""

import numpy as np
import pytest

import hybridsim
from hybridsim.errors import InputError
from hybridsim.fitting.recordings import read_recording, write_recording
from hybridsim.model.control_signal import deadband_sigmas, interpret_control
from hybridsim.model.inputs import FieldSchedule

SAMPLE_HZ = 3000.0
NOISE = 3e-3  # V (or A): the logged command's noise standard deviation
HIGH = 2.25


def todays_schedule(t, control):
    """The schedule as Recording.schedule() built it before control columns were read as signals."""
    changes = np.flatnonzero(np.diff(control) != 0.0) + 1
    times = np.concatenate([[t[0]], t[changes]])
    values = np.concatenate([[control[0]], control[changes]])
    return times, values


def square_command(n, half_period_samples):
    return np.where((np.arange(n) // half_period_samples) % 2 == 1, HIGH, 0.0)


def random_on_off_command(n, rng, shortest=4, longest=60):
    levels, state = [], 0
    while len(levels) < n:
        levels += [HIGH * state] * int(rng.integers(shortest, longest))
        state = 1 - state
    return np.array(levels[:n])


def assert_levels_within_standard_error(signal, t, truth):
    """Each plateau's level is within 5 standard errors (sigma / sqrt(samples)) of the true level."""
    schedule = signal.schedule()
    ends = np.concatenate([schedule.times_s[1:], [np.inf]])
    for start, end, level in zip(schedule.times_s, ends, schedule.values):
        on_plateau = (t >= start) & (t < end)
        true_levels = np.unique(truth[on_plateau])
        assert true_levels.size == 1
        assert abs(level - true_levels[0]) <= 5.0 * NOISE / np.sqrt(on_plateau.sum())


@pytest.mark.parametrize("pattern", ["square", "random"])
def test_noisy_two_level_command_gives_the_clean_switches(pattern):
    rng = np.random.default_rng(14)
    n = 30000  # 10 s at 3 kHz
    t = np.arange(n) / SAMPLE_HZ
    truth = square_command(n, 20) if pattern == "square" else random_on_off_command(n, rng)
    signal = interpret_control(t, truth + rng.normal(0.0, NOISE, n))
    clean_times, _ = todays_schedule(t, truth)
    assert np.array_equal(signal.times_s, clean_times)  # the very samples of the clean command's switches
    assert signal.guarded.all() and not signal.ramps and not signal.overshoots
    assert len(signal.steps) == clean_times.size - 1
    assert abs(signal.noise_std - NOISE) < 0.03 * NOISE
    assert_levels_within_standard_error(signal, t, truth)


def _recording(tmp_path, control, *, name="command.csv"):
    """A 5 Hz sine test at 3 kHz with ``control`` as its field column (kV/mm, the nominal config's unit)."""
    n = control.size
    t = np.arange(n) / SAMPLE_HZ
    x = 0.005 * np.sin(2 * np.pi * 5.0 * t)
    path = tmp_path / name
    write_recording(path, t, x, np.zeros(n) + 100.0 * np.sin(2 * np.pi * 5.0 * t + 0.3), control,
                    metadata={"frequency_Hz": 5.0}, digits=12)
    return read_recording(path)


def _simulate(recording, schedule):
    dt = recording.sample_interval_s / 2.0
    return hybridsim.simulate(hybridsim.nominal_config(), recording.motion(), schedule,
                              duration_s=recording.t_s[-1] - recording.t_s[0], t_start_s=recording.t_s[0],
                              dt_s=dt, sample_times_s=recording.t_s)


def test_noisy_command_simulates_like_the_clean_command(tmp_path):
    rng = np.random.default_rng(3)
    n = 3000
    truth = random_on_off_command(n, rng, shortest=8, longest=200)
    noisy = _recording(tmp_path, truth + rng.normal(0.0, NOISE, n), name="noisy.csv")
    clean = _recording(tmp_path, truth, name="clean.csv")
    with pytest.raises(InputError, match="shorter than 4 steps"):
        # what the noise did before: every sample's mV change a field switch
        _simulate(noisy, FieldSchedule(*todays_schedule(noisy.t_s, noisy.control), recorded=True))
    force_noisy = _simulate(noisy, noisy.schedule()).force
    force_clean = _simulate(clean, clean.schedule()).force
    # the levels differ by their standard error (~1e-3 V of 2.25 V): the forces by as little
    assert np.max(np.abs(force_noisy - force_clean)) <= 2e-3 * np.max(np.abs(force_clean))


def test_a_ramped_command_is_followed():
    rng = np.random.default_rng(5)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    # 0 -> 1 A over 20 ms from 0.2 s, flat, back to 0 over 30 ms from 0.6 s
    truth = np.clip((t - 0.2) / 0.02, 0.0, 1.0) - np.clip((t - 0.6) / 0.03, 0.0, 1.0)
    signal = interpret_control(t, truth + rng.normal(0.0, NOISE, n))
    followed = signal.schedule().value_at(t)
    assert np.max(np.abs(followed - truth)) <= 3.0 * NOISE
    assert len(signal.ramps) == 2 and not signal.steps
    (up_start, up_end, up_from, up_to), (down_start, down_end, down_from, down_to) = signal.ramps
    sample = 1.0 / SAMPLE_HZ
    assert abs(up_start - 0.2) < sample and abs(up_end - 0.22) < sample
    assert abs(down_start - 0.6) < sample and abs(down_end - 0.63) < sample
    assert abs(up_to - 1.0) < 5 * NOISE and abs(down_to) < 5 * NOISE
    # the stairs are no real switches: nothing for the steps-per-switch guard
    assert not signal.guarded[1:].any()
    schedule = signal.schedule()
    assert schedule.times_s.size > 40
    assert schedule.guarded_switch_times().size == 0
    assert schedule.min_guarded_interval_s == np.inf


def test_a_step_after_a_ramp_stays_guarded():
    rng = np.random.default_rng(6)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    truth = np.clip((t - 0.2) / 0.02, 0.0, 1.0) + np.where(t >= 0.5, HIGH, 0.0)
    signal = interpret_control(t, truth + rng.normal(0.0, NOISE, n))
    schedule = signal.schedule()
    assert np.array_equal(schedule.guarded_switch_times(), [t[1500]])
    assert len(signal.ramps) == 1 and len(signal.steps) == 1
    assert np.max(np.abs(schedule.value_at(t) - truth)) <= 3.0 * NOISE


@pytest.mark.parametrize("kind", ["constant", "two_level", "multi_level", "clean_ramp"])
def test_a_clean_column_gives_todays_schedule_bit_for_bit(kind):
    rng = np.random.default_rng(7)
    n = 5000
    t = np.arange(n) / SAMPLE_HZ + 0.125
    if kind == "constant":
        control = np.full(n, 0.5)
    elif kind == "two_level":
        control = square_command(n, 750)
    elif kind == "multi_level":
        control = np.repeat(rng.uniform(0.0, 3.0, 50), n // 50)
    else:
        control = np.clip((t - 0.5) / 0.02, 0.0, 1.0) * 0.8
    times, values = todays_schedule(t, control)
    signal = interpret_control(t, control)
    assert signal.clean and signal.noise_std == 0.0
    assert signal.times_s.tobytes() == times.tobytes()
    assert signal.values.tobytes() == values.tobytes()
    if kind == "clean_ramp":
        assert len(signal.ramps) == 1 and not signal.guarded[1:].all()
    else:
        assert signal.guarded.all()


def test_the_bundled_recordings_keep_their_schedules():
    from hybridsim.fitting.recordings import read_recording_set
    from pathlib import Path

    for recording in read_recording_set(Path(hybridsim.__file__).parent / "data" / "mr_damper_utfsm"):
        times, values = todays_schedule(recording.t_s, recording.control)
        schedule = recording.schedule()
        assert schedule.recorded
        assert schedule.times_s.tobytes() == times.tobytes() and schedule.values.tobytes() == values.tobytes()
        assert "no noise" in recording.control_signal().summary


def test_pure_noise_gives_one_level_over_a_million_samples():
    rng = np.random.default_rng(11)
    n = 1_000_000
    t = np.arange(n) / SAMPLE_HZ
    signal = interpret_control(t, 1.0 + rng.normal(0.0, NOISE, n))
    assert signal.times_s.size == 1 and not signal.steps and not signal.ramps
    assert abs(signal.values[0] - 1.0) <= 5.0 * NOISE / np.sqrt(n)
    assert abs(signal.noise_std - NOISE) < 0.01 * NOISE
    # the deadband is set so that noise crosses it with probability 1e-3 over the record
    assert signal.deadband_sigmas == pytest.approx(deadband_sigmas(n))
    assert 6.0 < signal.deadband_sigmas < 6.3


def test_an_overshoot_after_a_step_makes_no_extra_switch():
    rng = np.random.default_rng(8)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    after = np.maximum(np.arange(n) - 1500, 0)
    # the driver rings: 13 % overshoot, decaying over a few samples
    ringing = np.where(np.arange(n) >= 1500, 0.3 * np.exp(-after / 3.0) * np.cos(0.8 * after), 0.0)
    truth = np.where(np.arange(n) >= 1500, HIGH, 0.0)
    signal = interpret_control(t, truth + ringing + rng.normal(0.0, NOISE, n))
    assert np.array_equal(signal.times_s, [t[0], t[1500]])
    assert signal.guarded.all()
    assert len(signal.overshoots) == 1
    step_time, peak, _ = signal.overshoots[0]
    assert step_time == t[1500] and peak == pytest.approx(HIGH + 0.3, abs=5 * NOISE)
    assert abs(signal.values[1] - HIGH) < 5 * NOISE / np.sqrt(1400)


def test_a_truly_too_fast_schedule_is_still_refused(tmp_path):
    rng = np.random.default_rng(9)
    n = 3000
    truth = np.where(np.arange(n) % 2 == 1, 2.0, 0.0)  # 0 / 2 V: a real switch at every sample
    recording = _recording(tmp_path, truth + rng.normal(0.0, NOISE, n))
    signal = recording.control_signal()
    assert signal.times_s.size == n and signal.guarded.all()
    assert abs(signal.noise_std - NOISE) < 0.1 * NOISE
    schedule = recording.schedule()
    assert schedule.guarded_switch_times().size == n - 1
    with pytest.raises(InputError, match="shorter than 4 steps"):
        _simulate(recording, schedule)


def test_field_schedule_guarded_flags():
    plain = FieldSchedule([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    assert plain.guarded.all() and np.array_equal(plain.guarded_switch_times(), [1.0, 2.0])
    assert plain.min_guarded_interval_s == plain.min_interval_s == 1.0
    stairs = FieldSchedule([0.0, 1.0, 1.1, 1.2, 3.0], [0, 1, 2, 3, 0], guarded=[True, False, False, False, True])
    assert np.array_equal(stairs.guarded_switch_times(), [3.0])
    assert np.array_equal(stairs.guarded_switch_times(0.0, 2.5), [])
    assert stairs.min_guarded_interval_s == 3.0 and stairs.min_interval_s == pytest.approx(0.1)
    with pytest.raises(InputError, match="guarded"):
        FieldSchedule([0.0, 1.0], [0.0, 1.0], guarded=[True])
    with pytest.raises(InputError, match="guarded"):
        FieldSchedule([0.0, 1.0], [0.0, 1.0], guarded=[1, 0])


def test_bad_options_are_refused():
    t = np.arange(10) / SAMPLE_HZ
    with pytest.raises(InputError):
        interpret_control(t, np.zeros(9))
    with pytest.raises(InputError):
        interpret_control(t, np.zeros(10), false_switch_probability=2.0)
    with pytest.raises(InputError):
        interpret_control(t, np.zeros(10), noise_std=-1.0)
    with pytest.raises(TypeError):
        interpret_control(t, np.zeros(10), deadband=1.0)


def test_an_edge_between_samples_steps_at_the_first_sample_past_the_midpoint():
    rng = np.random.default_rng(12)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    truth = np.where(np.arange(n) >= 1500, HIGH, 0.0)
    logged = truth.copy()
    logged[1500] = 0.3 * HIGH   # the edge fell late in sample 1500's aperture: still short of the midpoint
    logged[2500:] = 0.0
    logged[2500] = 0.2 * HIGH   # falling early in sample 2500's aperture: already past the midpoint
    signal = interpret_control(t, logged + rng.normal(0.0, NOISE, n))
    assert np.array_equal(signal.times_s, [t[0], t[1501], t[2500]])
    assert signal.guarded.all() and not signal.ramps


@pytest.mark.parametrize("time_constant_samples", [5.0, 20.0])
def test_a_first_order_driver_response_is_followed_not_switched(time_constant_samples):
    rng = np.random.default_rng(13)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    after = np.maximum(np.arange(n) - 1500, 0)
    truth = np.where(np.arange(n) >= 1500, 1.0 - np.exp(-after / time_constant_samples), 0.0)
    signal = interpret_control(t, truth + rng.normal(0.0, NOISE, n))
    assert len(signal.ramps) == 1 and not signal.steps and not signal.guarded[1:].any()
    followed = signal.schedule().value_at(t)
    assert np.all(np.diff(followed) >= 0.0)  # the approach is followed monotonically
    # within the deadband and the noise where the approach enters the new plateau
    assert np.max(np.abs(followed - truth)) <= 2.5 * signal.deadband


def test_a_ramped_recording_simulates_through_the_guard_and_follows_the_ramp(tmp_path):
    # the 4-steps-per-switch guard sees only real switches: a ramp's stairs at every sample pass at
    # dt = half a sample, and the force follows the staircase the clean ramp gives (a test of the
    # guard patch in hybridsim.simulation.job)
    rng = np.random.default_rng(8)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    truth = 2.0 * (np.clip((t - 0.2) / 0.02, 0.0, 1.0) - np.clip((t - 0.6) / 0.03, 0.0, 1.0))
    noisy = _recording(tmp_path, truth + rng.normal(0.0, NOISE, n), name="ramp.csv")
    exact = _recording(tmp_path, truth, name="ramp_exact.csv")
    with pytest.raises(InputError, match="shorter than 4 steps"):
        # every stair guarded, as a hand-written schedule would be
        _simulate(noisy, FieldSchedule(*todays_schedule(noisy.t_s, noisy.control), recorded=True))
    force = _simulate(noisy, noisy.schedule()).force
    stairs = exact.schedule()
    force_exact = _simulate(exact, FieldSchedule(stairs.times_s, stairs.values, recorded=True,
                                                 guarded=np.zeros(stairs.times_s.size, dtype=bool))).force
    assert np.max(np.abs(force - force_exact)) <= 1e-2 * np.max(np.abs(force_exact))


def test_a_noisy_constant_column_is_a_constant_level(tmp_path):
    # the calibration groups and steps by control level: noise about one level must not hide it
    rng = np.random.default_rng(11)
    n = 3000
    recording = _recording(tmp_path, 1.5 + rng.normal(0.0, NOISE, n), name="constant.csv")
    assert recording.control_level == pytest.approx(1.5, abs=5.0 * NOISE / np.sqrt(n))
    switching = _recording(tmp_path, square_command(n, 300) + rng.normal(0.0, NOISE, n), name="switching.csv")
    assert switching.control_level is None


def test_the_stairs_of_a_ramp_open_no_field_step_window(tmp_path):
    # locate's "after_field_step" regime is opened by real switches only, not by each stair of a ramp
    from hybridsim.diagnosis.locate import regimes_of
    from hybridsim.fitting.preparation import prepare_recording

    rng = np.random.default_rng(12)
    n = 3000
    t = np.arange(n) / SAMPLE_HZ
    ramp = 2.0 * np.clip((t - 0.2) / 0.02, 0.0, 1.0)
    stepped = np.where(t >= 0.5, 2.0, 0.0)
    damper = hybridsim.nominal_config().damper()
    windows = {}
    for name, control in (("ramp", ramp), ("step", stepped)):
        recording = _recording(tmp_path, control + rng.normal(0.0, NOISE, n), name=f"{name}.csv")
        windows[name] = regimes_of(prepare_recording(recording), damper)["after_field_step"]
    assert not windows["ramp"].any()
    # the one real step opens its window: 0.05 s or a tenth of the 0.2 s period from t = 0.5 s
    assert windows["step"].any() and np.all(t[windows["step"]] >= 0.5 - 1e-9)
