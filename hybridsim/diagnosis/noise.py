"""A coloured-noise model of a residual: AR(p) fitted per recording, its spectrum, and the two tests built on it.

Rig force noise is strongly coloured (lag-1 correlation near 0.99 on real
recordings, so the effective sample count is about 1/300 of the sample
count).  A white-noise floor then calls the noise itself "structure", and a
sum of squared differences treats thousands of correlated samples as
independent.  Both judgements here take the noise's own colour instead:

* :func:`quadratic_form` -- ``d^T Sigma d`` for the AR(p) covariance ``Sigma``:
  the chance variance of ``sum_t noise_t d_t``, the term by which a changed
  prediction ``d`` changes a squared error (the cross-validation rule of
  :mod:`hybridsim.diagnosis.crossval`).
* :func:`coloured_structure_ratio` -- the residual's motion-synchronous energy
  (its projection on the harmonics of the motion frequency, the part a damper
  model's error repeats every cycle) over what AR(p) noise of the residual's own
  spectrum would put there by chance.  About 1 for coloured noise.
"""

from __future__ import annotations

import math

import numpy as np

#: Order of the autoregressive noise model (white, AR(1) and their sums -- the quantiser's white part
#: beside a coloured sensor -- are within reach of four coefficients).
AR_ORDER = 4
#: Harmonics of the motion frequency in the synchronous-energy test (fewer where the Nyquist limit comes first).
MAX_HARMONICS = 40
#: Stationarity margin: a fitted AR polynomial's roots are kept at most this close to the unit circle.
MAX_POLE_RADIUS = 0.9995


class NoiseModel:
    """AR(p) noise ``e_t = sum_j a_j e_(t-j) + w_t``, ``w`` white of variance ``innovation_variance``.

    Fitted by Yule-Walker (:meth:`fit`), which always gives a stationary model.

    Attributes
    ----------
    coefficients : ndarray, shape (p,)
        ``a_1 .. a_p``.
    innovation_variance : float
        Variance of ``w``, in the residual's units squared.
    """

    def __init__(self, coefficients, innovation_variance):
        self.coefficients = np.asarray(coefficients, dtype=float)
        self.innovation_variance = float(innovation_variance)

    @classmethod
    def fit(cls, residual, *, order=AR_ORDER):
        """The AR(``order``) model of ``residual`` (its mean removed), shape (n,) with n > 2 order."""
        from scipy.linalg import solve_toeplitz

        r = np.asarray(residual, dtype=float)
        r = r - r.mean()
        n = r.size
        order = max(0, min(order, n // 3))
        variance = float(r @ r) / n
        if variance <= 0.0 or order == 0:
            return cls(np.zeros(0), variance)
        autocovariance = np.array([float(r[: n - k] @ r[k:]) / n for k in range(order + 1)])
        coefficients = solve_toeplitz(autocovariance[:order], autocovariance[1:])
        coefficients = _shrunk_inside(coefficients)
        innovation = max(float(autocovariance[0] - coefficients @ autocovariance[1:]), 1e-12 * variance)
        return cls(coefficients, innovation)

    @property
    def lag1_correlation(self):
        """The model's lag-1 autocorrelation (0 for white noise)."""
        if self.coefficients.size == 0:
            return 0.0
        autocovariance = _autocovariance(self, 2, 4096)
        return float(autocovariance[1] / autocovariance[0])

    def spectrum(self, frequency):
        """Spectral density at ``frequency`` in cycles per sample (two-sided: ``var = int_-1/2^1/2 S df``)."""
        frequency = np.asarray(frequency, dtype=float)
        lags = np.arange(1, self.coefficients.size + 1)
        polynomial = 1.0 - np.exp(-2j * np.pi * np.multiply.outer(frequency, lags)) @ self.coefficients
        return self.innovation_variance / np.abs(polynomial) ** 2


def _shrunk_inside(coefficients):
    """AR coefficients whose characteristic roots lie inside :data:`MAX_POLE_RADIUS` (a near-unit root shrunk)."""
    roots = np.roots(np.concatenate([[1.0], -coefficients]))
    radius = np.abs(roots)
    if radius.size == 0 or np.max(radius) <= MAX_POLE_RADIUS:
        return coefficients
    roots = np.where(radius > MAX_POLE_RADIUS, roots / radius * MAX_POLE_RADIUS, roots)
    return -np.real(np.poly(roots))[1:]


def _autocovariance(model, lags, grid):
    """The model's autocovariance at lags ``0 .. lags - 1`` from its spectrum on ``grid`` frequencies."""
    spectrum = model.spectrum(np.arange(grid) / grid)
    return np.real(np.fft.ifft(spectrum))[:lags]


def quadratic_form(model, change):
    """``d^T Sigma d`` for the model's covariance ``Sigma``: the variance of ``sum_t e_t d_t``.

    Computed in the frequency domain, ``sum_k |D(f_k)|^2 S(f_k) / M`` on a grid of ``M >= 4 n``
    frequencies (the autocovariance wraps beyond ``M - n`` lags, where an AR model inside
    :data:`MAX_POLE_RADIUS` has decayed), so it costs an FFT, not an n x n matrix.

    Parameters
    ----------
    model : NoiseModel
    change : ndarray, shape (n,)
    """
    change = np.asarray(change, dtype=float)
    size = 1 << max(4, int(math.ceil(math.log2(4 * max(change.size, 1)))))
    transform = np.fft.rfft(change, size)
    spectrum = model.spectrum(np.arange(transform.size) / size)
    weights = np.full(transform.size, 2.0)
    weights[0] = 1.0
    if size % 2 == 0:
        weights[-1] = 1.0
    return float(np.sum(weights * np.abs(transform) ** 2 * spectrum) / size)


def synchronous_energy(residual, cycles_per_sample, *, max_harmonics=MAX_HARMONICS):
    """The residual's whitened energy on the motion harmonics, and its chance level under its own AR noise.

    The residual is projected (least squares) on ``cos, sin(2 pi k f t)``, ``k = 1 .. K``, and an
    AR(p) noise model is fitted to the residual (a smooth spectrum: a structure concentrated on the
    harmonics raises it little).  For
    stationary noise of spectrum ``S`` each orthonormal direction at ``f`` holds ``S(f)`` on
    average, so the energy at harmonic ``k`` over ``S(k f)`` -- the whitened energy -- is about 2
    per harmonic: each harmonic counts alike, however coloured the noise.

    Parameters
    ----------
    residual : ndarray, shape (n,)
    cycles_per_sample : float
        Motion frequency over sample rate.

    Returns
    -------
    whitened, directions : float
        The whitened energy and its chance level (the number of directions, 2 K); 0, 0 when the
        recording is too short or too coarsely sampled for one harmonic.
    """
    r = np.asarray(residual, dtype=float)
    r = r - r.mean()
    harmonics = int(min(max_harmonics, math.floor(0.45 / cycles_per_sample)))
    if harmonics < 1 or r.size < 4 * harmonics + 4 * AR_ORDER:
        return 0.0, 0.0
    phase = 2.0 * np.pi * cycles_per_sample * np.arange(r.size)
    k = np.arange(1, harmonics + 1)
    basis = np.hstack([np.cos(np.outer(phase, k)), np.sin(np.outer(phase, k))])
    q, _ = np.linalg.qr(basis)
    projection = q.T @ r
    # fitted to the whole residual: what the projection leaves has lost its power at exactly the
    # harmonics (a 25 % low bias on a two-cycle recording); the structure's own share of the fit
    # only raises the chance level, which errs towards "noise"
    model = NoiseModel.fit(r)
    # q spans the same plane per harmonic as (cos, sin) only approximately (QR mixes them), so the
    # chance level of each direction is the spectrum weighted by where its energy lies
    frequency_weights = basis.T @ q
    frequency_weights = frequency_weights**2 / np.sum(frequency_weights**2, axis=0)
    chance = np.concatenate([model.spectrum(k * cycles_per_sample)] * 2) @ frequency_weights
    return float(np.sum(projection**2 / chance)), float(2 * harmonics)


def coloured_structure_ratio(fit, prepared):
    """rms of the fit residual's whitened motion-synchronous part over its chance level under AR noise, pooled.

    About 1 when the residual is coloured noise (each recording's noise model its own); a model
    error that repeats every motion cycle (a missing friction, stiffening, yield loss ...) raises
    it.  Every harmonic of every recording counts alike (:func:`synchronous_energy`).

    Parameters
    ----------
    fit : FitResult
    prepared : list of PreparedRecording
    """
    whitened = directions = 0.0
    for p in prepared:
        residual = p.residual_N(fit.forces[p.name])
        part, count = synchronous_energy(residual, p.recording.frequency_Hz * p.recording.sample_interval_s)
        whitened += part
        directions += count
    return math.sqrt(whitened / directions) if directions > 0 else float("nan")
