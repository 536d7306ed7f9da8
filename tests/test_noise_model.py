"""The noise model kept blind to the motion harmonics (hybridsim.diagnosis.noise.NoiseModel.fit_off_harmonics).

Golden values come from dense linear algebra (the n x n covariance, the projector and the shift
written out as matrices) or from the spectrum's inverse Fourier transform, never from the code's
own FFT bookkeeping.  The battery draws its noise from seeded ``numpy.random.default_rng``.
"""

import math

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.signal import lfilter

from hybridsim.diagnosis.noise import (HarmonicBasis, NoiseModel, harmonic_basis, synchronous_energy,
                                       synchronous_energy_whole_fit)

MODELS = [NoiseModel(np.array([1.2, -0.3, 0.05]), 1.0), NoiseModel(np.array([0.995]), 0.01),
          NoiseModel(np.zeros(0), 2.0)]


@pytest.mark.parametrize("model", MODELS)
def test_the_autocovariance_is_the_inverse_transform_of_the_spectrum(model):
    n, grid = 400, 1 << 20  # a grid so fine that the wrapped tail (0.995^(2^20 - 400)) is nothing
    reference = np.real(np.fft.ifft(model.spectrum(np.arange(grid) / grid)))[:n]
    assert np.allclose(model.autocovariance(n), reference, rtol=0.0, atol=1e-9 * reference[0])


@pytest.mark.parametrize(("size", "cycles"), [(300, 2.7), (257, 2.0), (200, 0.0)])
def test_what_the_notch_takes_from_noise_is_the_dense_trace(size, cycles):
    # E[e' A_j e] / n for e = M r, r of covariance Sigma, is tr(A_j M Sigma M) / n (A_j the lag-j shift)
    model = MODELS[0]
    gamma = model.autocovariance(size)
    covariance = toeplitz(gamma)
    basis = HarmonicBasis(size, cycles / size)
    notch = np.eye(size) - basis.q @ basis.q.T
    loss = basis.lost_autocovariance(4)
    for lag in range(5):
        dense = np.trace(np.eye(size, k=lag) @ notch @ covariance @ notch) / size
        assert (size - lag) * gamma[lag] / size - loss[lag] @ gamma == pytest.approx(dense, rel=1e-10)
    if basis.harmonics:
        dense_chance = np.diag(basis.q[:, 1:].T @ covariance @ basis.q[:, 1:])
        assert np.allclose(basis.chance_weights() @ gamma, dense_chance, rtol=1e-10)


def _noise(rng, kind, size):
    """Unit-scale noise: white, AR(1) started stationary (lag-1 0.9 to 0.995), or the two summed."""
    if kind == "white":
        return rng.standard_normal(size)
    correlation = rng.uniform(0.9, 0.995)
    start = rng.standard_normal() / math.sqrt(1.0 - correlation**2)
    coloured = lfilter([1.0], [1.0, -correlation], rng.standard_normal(size), zi=[correlation * start])[0]
    coloured *= math.sqrt(1.0 - correlation**2)
    return coloured if kind == "ar1" else coloured + rng.uniform(0.05, 1.0) * rng.standard_normal(size)


def _battery(kind, seed, recordings=40):
    """Per recording: (energy, directions) new, old, and of an AR model fitted to the notched residual as is.

    Recordings of 500 to 2000 samples holding 2 to 6 motion cycles (non-integer): what matters to the
    estimator is the cycles per sample, and the notch's loss is largest on few cycles.  (The fuller
    battery, 2 to 20 cycles at 500 Hz to 3 kHz, is docs/noise/battery.py.)
    """
    rng = np.random.default_rng(seed)
    new, old, uncorrected = [], [], []
    for _ in range(recordings):
        size = int(rng.uniform(500, 2000))
        cycles_per_sample = rng.uniform(2.0, 6.0) / size
        r = _noise(rng, kind, size)
        new.append(synchronous_energy(r, cycles_per_sample))
        old.append(synchronous_energy_whole_fit(r, cycles_per_sample))
        basis = harmonic_basis(size, cycles_per_sample)
        model = NoiseModel.fit(r - basis.q @ (basis.q.T @ r))  # the notch without its lost power restored
        chance = basis.chance_weights() @ model.autocovariance(size)
        uncorrected.append((float(np.sum((basis.q[:, 1:].T @ r) ** 2 / chance)), 2.0 * basis.harmonics))
    return np.array(new), np.array(old), np.array(uncorrected)


def _pooled(parts):
    """Pooled energy per direction and its standard error over recordings (a ratio estimator's)."""
    energy, directions = parts[:, 0], parts[:, 1]
    mean = energy.sum() / directions.sum()
    return mean, math.sqrt(np.sum((energy - mean * directions) ** 2)) / directions.sum()


@pytest.mark.parametrize(("kind", "seed"), [("white", 1), ("ar1", 2), ("white+ar1", 3)])
def test_the_ratio_is_one_on_noise_alone(kind, seed):
    new, old, uncorrected = _battery(kind, seed)
    mean, standard_error = _pooled(new)
    # tolerance: three standard errors of the pooled energy per direction, plus the second-order term of
    # dividing by an estimated spectrum, E[1/S_hat] - 1/S ~ var(log S_hat) ~ (2 + 2 p) / n for an AR(p) fit
    # to n samples (p = 4, n >= 500: at most 0.02)
    tolerance = 3.0 * standard_error + 0.02
    assert abs(mean - 1.0) < tolerance, (mean, tolerance)
    # the same recordings with the notch's lost power left unrestored read higher, by many standard errors of
    # the paired difference: the bias the restoration removes
    difference = np.column_stack([uncorrected[:, 0] - new[:, 0], new[:, 1]])
    excess, excess_error = _pooled(difference)
    assert excess > 0.03 and excess > 5.0 * excess_error, (excess, excess_error)
    # the round-19 estimator (the noise model fitted to the whole residual) was near 1 on noise alone too
    assert abs(_pooled(old)[0] - 1.0) < tolerance + 0.03


def _ar1(rng, size, correlation):
    return lfilter([1.0], [1.0, -correlation], rng.standard_normal(size)) * math.sqrt(1.0 - correlation**2)


@pytest.mark.parametrize(("shape", "amplitude"), [("square", 1.0), ("cubic", 2.0)])
def test_a_small_cycle_repeating_structure_raises_the_ratio(shape, amplitude):
    # a Coulomb friction (square wave in the velocity) or a cubic stiffening beside AR(1) noise (lag-1 0.95) of
    # unit rms, ten recordings of 2000 samples and 6.3 cycles pooled; the noise puts ~34 times its white level at
    # the fundamental, so the structure is small against what the noise holds there
    rng = np.random.default_rng(11)
    size, cycles_per_sample = 2000, 6.3 / 2000
    phase = 2.0 * np.pi * cycles_per_sample * np.arange(size)
    structure = np.sign(np.cos(phase)) if shape == "square" else np.sin(phase) ** 3
    noise_alone = with_structure = directions = 0.0
    for _ in range(10):
        noise = _ar1(rng, size, 0.95)
        energy, count = synchronous_energy(noise, cycles_per_sample)
        noise_alone += energy
        with_structure += synchronous_energy(noise + amplitude * structure, cycles_per_sample)[0]
        directions += count
    assert math.sqrt(noise_alone / directions) < 1.15
    assert math.sqrt(with_structure / directions) > 1.3


def test_a_smooth_dominant_structure_is_not_absorbed_into_the_noise_model():
    # the measured MR set's failure: a smooth error several times the noise, mostly low-frequency power, that a
    # noise model fitted to the whole residual takes for noise (AR(1) noise, lag-1 0.99, unit rms)
    rng = np.random.default_rng(12)
    size, cycles_per_sample = 3000, 4.3 / 3000
    phase = 2.0 * np.pi * cycles_per_sample * np.arange(size)
    structure = 5.0 * (np.sin(phase) ** 3 + 0.3 * np.sign(np.cos(phase)) * np.sqrt(np.abs(np.cos(phase))))
    new = old = directions = 0.0
    for _ in range(10):
        residual = _ar1(rng, size, 0.99) + structure
        energy, count = synchronous_energy(residual, cycles_per_sample)
        new += energy
        old += synchronous_energy_whole_fit(residual, cycles_per_sample)[0]
        directions += count
    assert math.sqrt(new / directions) > 2.0
    assert math.sqrt(old / directions) < 1.6  # the whole-residual fit sees little of it


def test_a_smooth_moving_averaged_residual_keeps_a_proper_noise_model():
    """The measured MR set was smoothed by its source with a moving average over a tenth of the period.  On
    such noise the notched fit's fixed-point iteration could step outside the autocovariances (Yule-Walker
    roots at the unit circle); carried on with the roots shrunk, it ended in a near-integrated model whose
    innovation was 1e-14 of the variance, and one recording's ratio read 2e4 (the verdict said "4294x the
    coloured-noise floor").  Reference: the chance levels of the true covariance, in closed form from the
    filter (white noise through two 33-sample moving averages: the autocorrelation of their kernel), so the
    ratio it gives is what an exact noise model would give; the fitted model must read within a factor of
    1.5 of it on every trial (its spread across the eight is 0.7 to 1.3 of the true reading)."""
    rng = np.random.default_rng(5)
    window, size, cycles_per_sample = 33, 3700, 0.003  # 3 Hz at 1 ms, as the measured 3 Hz tests
    kernel = np.convolve(np.ones(window) / window, np.ones(window) / window)
    gamma = np.zeros(size)
    gamma[: kernel.size] = np.correlate(kernel, kernel, "full")[kernel.size - 1:]
    basis = harmonic_basis(size, cycles_per_sample)
    true_chance = basis.chance_weights() @ gamma
    for _ in range(8):
        smooth = np.convolve(np.convolve(rng.standard_normal(size + 2 * window), np.ones(window) / window, "valid"),
                             np.ones(window) / window, "valid")[:size]
        energy, directions = synchronous_energy(smooth, cycles_per_sample)
        exact = math.sqrt(np.sum((basis.q[:, 1:].T @ smooth) ** 2 / true_chance) / directions)
        assert 1.0 / 1.5 < math.sqrt(energy / directions) / exact < 1.5
        model = NoiseModel.fit_off_harmonics(smooth, cycles_per_sample)
        assert model.innovation_variance > 1e-8 * np.var(smooth)  # a proper one here: 7e-5 to 1e-3 of it
