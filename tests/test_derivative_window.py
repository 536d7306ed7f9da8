"""The noise-matched differentiator: the displacement noise read off the recording, the window chosen from it.

Golden values are independent of the code under test: the noise standard deviation is the one the
test draws, and the best window is found by brute force against the exact derivative of the drawn
sinusoid (which the chooser never sees).
"""

import math

import numpy as np
import pytest

from hybridsim.model.inputs import derivative_window, displacement_noise_std, savgol, smooth_derivatives

AMPLITUDE_M = 8e-3


def _sinusoid(frequency_Hz, sample_Hz, duration_s, noise_fraction, seed):
    t = np.arange(int(duration_s * sample_Hz)) / sample_Hz
    omega = 2.0 * math.pi * frequency_Hz
    x = AMPLITUDE_M * np.sin(omega * t + 0.4)
    v = AMPLITUDE_M * omega * np.cos(omega * t + 0.4)
    noise = noise_fraction * AMPLITUDE_M * np.random.default_rng(seed).standard_normal(t.size)
    return t, x + noise, v


@pytest.mark.parametrize("frequency_Hz, sample_Hz, noise_fraction", [(2.0, 1000.0, 0.002), (4.7, 500.0, 0.001),
                                                                     (1.3, 2500.0, 0.003), (0.8, 5000.0, 0.0005)])
def test_the_displacement_noise_is_read_off_the_differences(frequency_Hz, sample_Hz, noise_fraction):
    t, x, _ = _sinusoid(frequency_Hz, sample_Hz, 3.0, noise_fraction, seed=7)
    # the MAD of n (correlated) sixth differences scatters by a few per cent at >= 1500 samples,
    # and the motion's own sixth difference is below 1e-6 of the noise here
    assert displacement_noise_std(x) == pytest.approx(noise_fraction * AMPLITUDE_M, rel=0.10)


def test_a_coarsely_sampled_motion_is_not_taken_for_noise():
    # 40 samples per period, as the measured MR set's 5 Hz tests: a third difference of the motion
    # alone would read as 1.8e-3 mm of noise on a 2 mm stroke
    t = np.arange(400) / 200.0
    x = 2e-3 * np.sin(2.0 * math.pi * 5.0 * t)
    assert displacement_noise_std(x) < 1e-4 * 2e-3


def _velocity_error(t, x, v, window, order, edge):
    """rms velocity error over the samples a fit uses (the first cycle, a fit's start-up window, aside)."""
    _, estimate, _ = smooth_derivatives(t, x, window=window, polyorder=order, edge_window=edge)
    return float(np.sqrt(np.mean((estimate - v)[t.size // 4:] ** 2)))


@pytest.mark.parametrize("noise_fraction", [0.0005, 0.002, 0.004])
def test_the_chosen_window_is_near_the_best_one_for_the_noise(noise_fraction):
    frequency_Hz, sample_Hz = 2.3, 1000.0
    t, x, v = _sinusoid(frequency_Hz, sample_Hz, 4.0, noise_fraction, seed=11)
    per_period = sample_Hz / frequency_Hz
    shortest, longest, edge = int(per_period / 10) | 1, int(per_period / 2) | 1, int(per_period / 3) | 1
    window, order = derivative_window(t, x, shortest=shortest, longest=longest)
    chosen = _velocity_error(t, x, v, window, order, min(window, edge))
    brute_force = min(_velocity_error(t, x, v, w, p, min(w, edge))
                      for p in (3, 5) for w in range(shortest, longest + 1, 6) if w > p + 1)
    fixed_tenth = _velocity_error(t, x, v, shortest, 3, None)
    # the prediction ignores the ends' shorter fit and the noise's own draw: within 30 % of the best
    assert chosen <= 1.3 * brute_force
    assert chosen <= fixed_tenth * 1.0001


def test_clean_displacement_keeps_its_shape():
    t, x, v = _sinusoid(2.0, 1000.0, 3.0, 0.0, seed=0)
    x = np.round(x / 3e-7) * 3e-7  # a 16-bit quantiser over 20 mm: the only noise
    window, order = derivative_window(t, x, shortest=49, longest=249)
    # no smoothing is called for, so the window stays well inside the half period, and the velocity
    # is within 1e-4 of its amplitude (the quantiser alone, differentiated over 49 samples, gives 3e-5)
    assert window < 125
    assert _velocity_error(t, x, v, window, order, min(window, 167)) < 1e-4 * AMPLITUDE_M * 2.0 * math.pi * 2.0


def test_noisy_displacement_gets_a_longer_window():
    t, x, _ = _sinusoid(2.0, 1000.0, 3.0, 0.003, seed=0)
    window, order = derivative_window(t, x, shortest=49, longest=249)
    assert window >= 150 and order == 5


@pytest.mark.parametrize("window, polyorder", [(7, 3), (181, 5), (1095, 5), (2001, 5), (401, 7)])
def test_the_local_polynomial_reproduces_a_polynomial_of_its_degree(window, polyorder):
    # closed form: a least-squares polynomial of degree p reproduces any polynomial of degree <= p,
    # its value and derivatives, at every sample, ends included (SciPy 1.17's savgol_coeffs does not
    # for a quintic over 1095 samples: its weights sum to 2e-10)
    dt = 4e-4
    t = np.arange(3 * window) * dt
    u = t / t[-1]
    coefficients = np.random.default_rng(window).normal(size=polyorder + 1)
    value = sum(c * u**k for k, c in enumerate(coefficients))
    slope = sum(k * c * u ** (k - 1) for k, c in enumerate(coefficients) if k) / t[-1]
    curvature = sum(k * (k - 1) * c * u ** (k - 2) for k, c in enumerate(coefficients) if k > 1) / t[-1] ** 2
    for derivative, exact in ((0, value), (1, slope), (2, curvature)):
        estimate = savgol(value, window, polyorder, derivative, dt)
        assert np.max(np.abs(estimate - exact)) <= 1e-9 * np.max(np.abs(exact)) + 1e-12


def test_short_windows_agree_with_scipy():
    from scipy.signal import savgol_filter

    x = np.random.default_rng(3).normal(size=500).cumsum()
    for window, polyorder, derivative in ((7, 3, 0), (21, 3, 1), (51, 5, 2), (101, 5, 1)):
        ours = savgol(x, window, polyorder, derivative, 1e-3)
        reference = savgol_filter(x, window, polyorder, deriv=derivative, delta=1e-3, mode="interp")
        assert np.max(np.abs(ours - reference)) <= 1e-8 * np.max(np.abs(reference))


def test_a_null_with_displacement_noise_is_fitted_near_its_floor_and_not_read_as_a_filter(tmp_path):
    """The truth generator's white null of proof seed 3 (1 kHz, displacement noise 0.26 % of the stroke).

    With the old fixed tenth-period cubic its baseline left 2.0x the force-noise floor (sum of
    squares) and a smoothing of the model force gained 12 %: ``recorder_filter`` passed.  The floor
    is the generator's own noise draw (truth file), not anything the fit computes.
    """
    from hybridsim.diagnosis.crossval import CV_GAIN
    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim.fitting.preparation import prepare_all
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.model.config import load_config
    from hybridsim.synthetic.proof import set_seed
    from hybridsim.synthetic.truth import write_truth_set

    truth, _ = write_truth_set(set_seed(3, "none/white"), tmp_path / "null", effects="none", coloured_noise=False)
    config = load_config(tmp_path / "null" / "config.toml")
    prepared = prepare_all(read_recording_set(tmp_path / "null", config=config))
    baseline = fit_recordings(prepared, config, threads=1)
    floor = sum(p.residual_weight**2 * truth["noise_energy_by_recording"][p.name]["noise_energy_offset_removed_N2"]
                * p.mask.mean() for p in prepared if p.name not in baseline.holdout)
    assert baseline.ssr < 1.3 * floor
    filtered = fit_recordings(prepared, config, start=baseline.damper, effects={"recorder_filter": {}},
                              holdout=baseline.holdout, threads=1)
    assert 1.0 - filtered.ssr / baseline.ssr < CV_GAIN
