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

Both fit the AR model off the motion harmonics
(:meth:`NoiseModel.fit_off_harmonics`): a model error that repeats with the
cycle is structure, not noise, and fitted to the whole residual a smooth,
dominant one would pass for low-frequency noise.  What the notch takes from
the noise itself is restored exactly, so the estimate stays unbiased on noise
alone (docs/design.md, "The noise model").
"""

from __future__ import annotations

import collections
import math

import numpy as np

#: Order of the autoregressive noise model (white, AR(1) and their sums -- the quantiser's white part
#: beside a coloured sensor -- are within reach of four coefficients).
AR_ORDER = 4
#: Harmonics of the motion frequency in the synchronous-energy test (fewer where the Nyquist limit comes first).
MAX_HARMONICS = 40
#: Stationarity margin: a fitted AR polynomial's roots are kept at most this close to the unit circle.
MAX_POLE_RADIUS = 0.9995
#: The notched fit (:meth:`NoiseModel.fit_off_harmonics`) repeats its Yule-Walker solve at most this often ...
FIXED_POINT_ITERATIONS = 50
#: ... and stops when the innovation variance (relative) and the coefficients move less than this.
FIXED_POINT_TOLERANCE = 1e-8
#: Bytes of harmonic bases kept for reuse (a set's recordings and their forecast tails: ~1.3 kB per sample each).
BASIS_CACHE_BYTES = 400e6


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
        """The AR(``order``) model of ``residual`` (its mean removed), shape (n,) with n > 2 order.

        Fitted to the whole residual: a structure in it counts as noise (see
        :meth:`fit_off_harmonics`, which the diagnosis uses).
        """
        r = np.asarray(residual, dtype=float)
        r = r - r.mean()
        n = r.size
        order = max(0, min(order, n // 3))
        autocovariance = np.array([float(r[: n - k] @ r[k:]) / n for k in range(order + 1)])
        return _yule_walker(autocovariance)

    @classmethod
    def fit_off_harmonics(cls, residual, cycles_per_sample, *, order=AR_ORDER, max_harmonics=MAX_HARMONICS,
                          basis=None):
        """The AR(``order``) model of the noise in ``residual``, blind to what repeats with the motion cycle.

        A model error that repeats every cycle lies on the motion harmonics; fitted to the whole
        residual, the AR spectrum would absorb it (a smooth, dominant error is mostly low-frequency
        power) and call it noise.  So the model is fitted to the *notched* residual
        ``e = M r``, ``M = I - Q Q^T``, with ``Q`` an orthonormal basis of the constant and
        ``cos, sin(2 pi k f t)``, ``k = 1 .. K`` (:func:`harmonic_basis`).  The notch also removes
        the noise's own power in those ``2 K + 1`` directions -- about a quarter of it on a
        two-cycle recording -- so the lag-``j`` autocovariance of ``e``,
        ``c_j = e^T A_j e / n`` (``A_j`` the lag-``j`` shift), has the expectation
        ``tr(A_j M Sigma M) / n`` under noise of covariance ``Sigma``, not ``gamma_j``.  The
        model is the one whose own expectation matches: the Yule-Walker equations are solved on
        ``c_j + gamma_j(theta) - tr(A_j M Sigma(theta) M) / n`` and repeated from the model
        found until it no longer moves (a moment estimator; on AR(p) noise its fixed point is
        the true model in expectation).  The mean removal of :meth:`fit` is part of the same
        correction (the constant is one of the notched directions).

        Parameters
        ----------
        residual : ndarray, shape (n,)
            In any unit; the model's variance is in that unit squared.
        cycles_per_sample : float
            Motion frequency over sample rate (no harmonic is notched when it is 0 or the
            recording too coarse for one).
        order : int, optional
        max_harmonics : int, optional
        basis : HarmonicBasis, optional
            :func:`harmonic_basis` of ``(n, cycles_per_sample, max_harmonics)``, if already built.

        Returns
        -------
        NoiseModel
        """
        r = np.asarray(residual, dtype=float)
        n = r.size
        order = max(0, min(order, n // 3))
        basis = harmonic_basis(n, cycles_per_sample, max_harmonics) if basis is None else basis
        notched = r - basis.q @ (basis.q.T @ r)
        observed = np.array([float(notched[: n - k] @ notched[k:]) / n for k in range(order + 1)])
        if observed[0] <= 0.0:
            return cls(np.zeros(0), 0.0)
        loss = basis.lost_autocovariance(order)
        model = _yule_walker(observed)
        for _ in range(FIXED_POINT_ITERATIONS):
            gamma = model.autocovariance(n)
            # expected notched autocovariance under the current model: (n - j) gamma_j / n minus what the
            # notch removes, a linear function of the whole autocovariance sequence
            expected = (n - np.arange(order + 1)) * gamma[: order + 1] / n - loss @ gamma
            corrected = observed + gamma[: order + 1] - expected
            following = _yule_walker(corrected, stationary_only=True) if corrected[0] > 0.0 else None
            if following is None:
                # the corrected lags are no autocovariance, or one at the stationarity margin (their
                # Yule-Walker roots reach MAX_POLE_RADIUS), or the solve failed: the iteration has left what
                # a noise model can be, so it stops, unconverged, at the last model that was one.
                # (Carried on, with the roots shrunk, it ended in a near-integrated model whose innovation
                # fell to 1e-14 of the variance, and chance levels 1e4 times too small, on a smooth residual.)
                break
            change = abs(following.innovation_variance - model.innovation_variance) / model.innovation_variance
            change += float(np.max(np.abs(following.coefficients - model.coefficients), initial=0.0))
            model = following
            if change < FIXED_POINT_TOLERANCE:
                break
        return model

    def autocovariance(self, lags):
        """The model's autocovariance at lags ``0 .. lags - 1`` (exact: Yule-Walker system, then the AR recursion)."""
        from scipy.signal import lfilter, lfiltic

        p = self.coefficients.size
        gamma = np.zeros(max(lags, p + 1))
        if p == 0:
            gamma[0] = self.innovation_variance
            return gamma[:lags]
        # gamma_j - sum_i a_i gamma_|j-i| = sigma^2 delta_j, j = 0 .. p: a (p + 1) x (p + 1) linear system
        system = np.eye(p + 1)
        for j in range(p + 1):
            for i, a in enumerate(self.coefficients, start=1):
                system[j, abs(j - i)] -= a
        right = np.zeros(p + 1)
        right[0] = self.innovation_variance
        gamma[: p + 1] = np.linalg.solve(system, right)
        if gamma.size > p + 1:
            denominator = np.concatenate([[1.0], -self.coefficients])
            state = lfiltic([1.0], denominator, gamma[p::-1][:p])
            gamma[p + 1:], _ = lfilter([1.0], denominator, np.zeros(gamma.size - p - 1), zi=state)
        return gamma[:lags]

    @property
    def lag1_correlation(self):
        """The model's lag-1 autocorrelation (0 for white noise)."""
        if self.coefficients.size == 0:
            return 0.0
        autocovariance = self.autocovariance(2)
        return float(autocovariance[1] / autocovariance[0])

    def spectrum(self, frequency):
        """Spectral density at ``frequency`` in cycles per sample (two-sided: ``var = int_-1/2^1/2 S df``)."""
        frequency = np.asarray(frequency, dtype=float)
        lags = np.arange(1, self.coefficients.size + 1)
        polynomial = 1.0 - np.exp(-2j * np.pi * np.multiply.outer(frequency, lags)) @ self.coefficients
        return self.innovation_variance / np.abs(polynomial) ** 2


def _yule_walker(autocovariance, *, stationary_only=False):
    """The AR(``len(autocovariance) - 1``) model whose Yule-Walker equations ``autocovariance`` (lags 0 .. p) solves.

    A root beyond :data:`MAX_POLE_RADIUS` is shrunk onto it.  With ``stationary_only`` such a
    solution gives None instead (the lags were no autocovariance, or one at the stationarity
    margin, where ``c_0 - a^T c`` of the shrunk coefficients is no innovation variance), and so does
    a solve that fails.
    """
    from scipy.linalg import solve_toeplitz

    variance = float(autocovariance[0])
    order = autocovariance.size - 1
    if variance <= 0.0 or order == 0:
        return None if stationary_only else NoiseModel(np.zeros(0), max(variance, 0.0))
    try:
        coefficients = solve_toeplitz(autocovariance[:order], autocovariance[1:])
    except np.linalg.LinAlgError:
        return None if stationary_only else NoiseModel(np.zeros(0), variance)
    if not np.all(np.isfinite(coefficients)):
        return None if stationary_only else NoiseModel(np.zeros(0), variance)
    shrunk = _shrunk_inside(coefficients)
    if stationary_only and shrunk is not coefficients:
        return None
    coefficients = shrunk
    innovation = max(float(autocovariance[0] - coefficients @ autocovariance[1:]), 1e-12 * variance)
    return NoiseModel(coefficients, innovation)


class HarmonicBasis:
    """An orthonormal basis of the constant and the motion harmonics on ``n`` samples, and what notching it costs noise.

    Attributes
    ----------
    q : ndarray, shape (n, 1 + 2 K)
        Column 0 the constant, then ``K`` cosines and ``K`` sines orthonormalised after it (QR).
    harmonics : int
        ``K`` (0 when the recording is too short or too coarsely sampled for one harmonic).
    """

    def __init__(self, size, cycles_per_sample, max_harmonics=MAX_HARMONICS):
        self.size = int(size)
        harmonics = 0
        if cycles_per_sample > 0.0:
            harmonics = int(min(max_harmonics, math.floor(0.45 / cycles_per_sample)))
            if harmonics < 1 or self.size < 4 * harmonics + 4 * AR_ORDER:
                harmonics = 0
        self.harmonics = harmonics
        phase = 2.0 * np.pi * cycles_per_sample * np.arange(self.size)
        k = np.arange(1, harmonics + 1)
        columns = np.hstack([np.ones((self.size, 1)), np.cos(np.outer(phase, k)), np.sin(np.outer(phase, k))])
        self.q, _ = np.linalg.qr(columns)
        from scipy.fft import next_fast_len

        # linear correlations of length-n columns need a transform of at least 2 n - 1 points
        self._transform_size = next_fast_len(2 * self.size - 1, real=True)
        self._lost = {}
        self._chance = None

    def _transform(self):
        """The columns' transforms on :attr:`_transform_size` points (not kept: twice the basis's own size)."""
        from scipy.fft import rfft

        return rfft(self.q, self._transform_size, axis=0)

    @property
    def nbytes(self):
        """Bytes held (the basis and the weights computed so far)."""
        weights = list(self._lost.values()) + ([] if self._chance is None else [self._chance])
        return self.q.nbytes + sum(w.nbytes for w in weights)

    def _lag_sums(self, correlation):
        """``D_l = c(l) + c(-l)`` (``D_0 = c(0)``), ``l = 0 .. n - 1``, from a circular correlation ``c``."""
        n = self.size
        sums = correlation[:n].copy()
        sums[1:] += correlation[::-1][: n - 1]
        return sums

    def lost_autocovariance(self, order):
        """``L``, shape (order + 1, n): the notch removes ``L[j] @ gamma`` from the expected lag-``j`` autocovariance.

        ``n E[c_j] = tr(M A_j M Sigma)`` and ``M A_j M = A_j - Q Q^T A_j - A_j Q Q^T + Q C_j Q^T``,
        ``C_j = Q^T A_j Q``.  For a term ``U V^T``, ``tr(U V^T Sigma) = sum_l gamma_l D_l`` with
        ``D_l`` the sum of the term's ``+l`` and ``-l`` diagonals, the summed cross-correlation of
        the columns of ``U`` and ``V`` (one FFT per column).
        """
        if order not in self._lost:
            from scipy.fft import irfft, rfft

            n, size, q = self.size, self._transform_size, self.q
            q_transform = self._transform()
            # a shift by j is a phase ramp on the transform, less the j rows that fall off the end
            delay = np.exp(-2j * np.pi * np.arange(q_transform.shape[0]) / size)[:, None]
            rows = [self._lag_sums(irfft(np.sum(np.abs(q_transform) ** 2, axis=1), size)) / n]  # M A_0 M = M
            for j in range(1, order + 1):
                mixing = q[: n - j].T @ q[j:]  # C_j
                head = np.exp(-2j * np.pi * np.outer(np.arange(q_transform.shape[0]), np.arange(j)) / size) @ q[:j]
                tail = (np.exp(-2j * np.pi * np.outer(np.arange(q_transform.shape[0]), np.arange(n - j, n)) / size)
                        @ q[n - j:])
                # Q Q^T A_j - Q C_j Q^T = Q (A_j^T Q - Q C_j^T)^T, row s of A_j^T Q holding Q[s - j]
                first = delay**j * (q_transform - tail) - rfft(q @ mixing.T, size, axis=0)
                # A_j Q Q^T, row t of A_j Q holding Q[t + j]
                second = delay ** (-j) * (q_transform - head)
                spectrum = np.sum(np.conj(q_transform) * first, axis=1) + np.sum(np.conj(second) * q_transform, axis=1)
                rows.append(self._lag_sums(irfft(spectrum, size)) / n)
            self._lost[order] = np.array(rows)
        return self._lost[order]

    def chance_weights(self):
        """``W``, shape (2 K, n): harmonic direction ``i`` holds ``W[i] @ gamma`` of noise of autocovariance ``gamma``.

        ``q_i^T Sigma q_i = sum_l gamma_l D_l(q_i q_i^T)``: each direction's exact chance level,
        leakage to the neighbouring frequencies included (a short recording's directions are not
        pure tones).
        """
        if self._chance is None:
            from scipy.fft import irfft

            transform = self._transform()[:, 1:]
            correlations = irfft(np.abs(transform) ** 2, self._transform_size, axis=0)
            self._chance = np.array([self._lag_sums(column) for column in correlations.T])
        return self._chance


_BASES = collections.OrderedDict()


def harmonic_basis(size, cycles_per_sample, max_harmonics=MAX_HARMONICS):
    """The :class:`HarmonicBasis` of ``size`` samples, kept while :data:`BASIS_CACHE_BYTES` allow.

    The cross-validation asks for the same units once per candidate; the least recently used
    bases are let go first (the newest is always kept).
    """
    key = (int(size), float(cycles_per_sample), int(max_harmonics))
    basis = _BASES.pop(key, None)
    if basis is None:
        basis = HarmonicBasis(size, cycles_per_sample, max_harmonics)
    _BASES[key] = basis
    while len(_BASES) > 1 and sum(b.nbytes for b in _BASES.values()) > BASIS_CACHE_BYTES:
        _BASES.popitem(last=False)
    return basis


def _shrunk_inside(coefficients):
    """AR coefficients whose characteristic roots lie inside :data:`MAX_POLE_RADIUS` (a near-unit root shrunk)."""
    roots = np.roots(np.concatenate([[1.0], -coefficients]))
    radius = np.abs(roots)
    if radius.size == 0 or np.max(radius) <= MAX_POLE_RADIUS:
        return coefficients
    roots = np.where(radius > MAX_POLE_RADIUS, roots / radius * MAX_POLE_RADIUS, roots)
    return -np.real(np.poly(roots))[1:]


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

    The residual is projected on an orthonormal basis of ``cos, sin(2 pi k f t)``, ``k = 1 .. K``
    (made orthogonal to the constant: the load-cell zero is no structure), and an AR(p) noise
    model is fitted to what the projection leaves, its lost degrees of freedom restored
    (:meth:`NoiseModel.fit_off_harmonics`): a structure on the harmonics does not enter the
    noise model.  Each direction's energy is divided by its own chance level under that model,
    ``q_i^T Sigma q_i`` (:meth:`HarmonicBasis.chance_weights`), so that each direction counts 1
    on average however coloured the noise, and the whole 2 K.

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
    basis = harmonic_basis(r.size, float(cycles_per_sample), max_harmonics)
    if basis.harmonics < 1:
        return 0.0, 0.0
    projection = basis.q[:, 1:].T @ r
    model = NoiseModel.fit_off_harmonics(r, cycles_per_sample, max_harmonics=max_harmonics, basis=basis)
    chance = basis.chance_weights() @ model.autocovariance(r.size)
    if not np.all(chance > 0.0):
        return 0.0, 0.0
    return float(np.sum(projection**2 / chance)), float(2 * basis.harmonics)


def synchronous_energy_whole_fit(residual, cycles_per_sample, *, max_harmonics=MAX_HARMONICS):
    """:func:`synchronous_energy` as it was to round 19: the AR model fitted to the whole residual (for comparison).

    The structure under test enters the noise model, and each direction's chance level is the
    spectrum at its harmonic (leakage ignored).  Kept for the measurements of docs/notes.md.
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
    model = NoiseModel.fit(r)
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
