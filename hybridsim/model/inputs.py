"""Prescribed inputs: piston motion and control (field) schedules.

Motions are evaluated inside the kernels from a code and a parameter array:

* :class:`SineMotion` -- ``x = offset + X sin(2 pi f t + phase)``, exact
  velocity and acceleration;
* :class:`SampledMotion` -- motion from recorded samples.  Velocity and
  acceleration come from a **Savitzky-Golay smoothing differentiator** (a cubic
  fitted over a sliding window, default 21 samples = 21 ms at 1 kHz; the
  seed's rig measured displacement, not velocity; a recording matches window and
  order to its displacement noise, :func:`derivative_window`).  Between samples the kernel
  uses the cubic Hermite interpolant of the smoothed displacement and its
  derivative, and interpolates acceleration linearly.

Schedules are piecewise constant and **right-continuous**: the value listed
at a switching time already holds at that time.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from hybridsim.errors import InputError

from hybridsim.kernels.motion import MOTION_SAMPLED, MOTION_SINE  # noqa: E402  (the kernels' motion codes)

#: Shortest interval between field switches the model accepts, s.  The seed
#: model's yield stress follows the field instantly; ER/MR fluids respond in
#: about a millisecond, so faster switching is outside what the model describes.
MIN_SWITCH_INTERVAL_S = 2e-3
_NO_SWITCHES = np.zeros(0)


@dataclass(frozen=True)
class SineMotion:
    """Sinusoidal piston displacement ``offset + X sin(2 pi f t + phase)``.

    Attributes
    ----------
    amplitude_m : float
        ``X``, m (the seed: 8 mm).
    frequency_Hz : float
        ``f``, Hz.
    phase_rad : float
        Phase, rad.
    offset_m : float
        Mean position, m.
    """

    amplitude_m: float
    frequency_Hz: float
    phase_rad: float = 0.0
    offset_m: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.amplitude_m) and self.amplitude_m >= 0.0):
            raise InputError(f"amplitude must be finite and >= 0, got {self.amplitude_m}", key="amplitude")
        if not (math.isfinite(self.frequency_Hz) and self.frequency_Hz > 0.0):
            raise InputError(f"frequency must be finite and > 0, got {self.frequency_Hz}", key="frequency")
        # built once: a simulation call should not pay for them (the kernels never write to them)
        params = np.array([self.amplitude_m, 2.0 * math.pi * self.frequency_Hz, self.phase_rad, self.offset_m], dtype=np.float64)
        empty = np.zeros(2)
        object.__setattr__(self, "_kernel_arguments", (MOTION_SINE, params, empty, empty, empty, empty))

    code = MOTION_SINE

    @property
    def period_s(self):
        return 1.0 / self.frequency_Hz

    def kernel_arguments(self):
        """(code, params, table_t, table_x, table_v, table_a) for the kernels."""
        return self._kernel_arguments

    def evaluate(self, t):
        """Displacement (m), velocity (m/s), acceleration (m/s^2) at times ``t``."""
        t = np.asarray(t, dtype=float)
        omega = 2.0 * math.pi * self.frequency_Hz
        phase = omega * t + self.phase_rad
        x = self.offset_m + self.amplitude_m * np.sin(phase)
        return x, self.amplitude_m * omega * np.cos(phase), -self.amplitude_m * omega**2 * np.sin(phase)


#: Polynomial orders the noise-matched differentiator chooses from (:func:`derivative_window`).
DERIVATIVE_ORDERS = (3, 5)
#: Window lengths tried between the shortest and the longest, geometrically spaced.
DERIVATIVE_WINDOW_CANDIDATES = 24
#: A spectral bin counts as motion (not noise) above ``log(_SIGNAL_BIN_FACTOR n_bins)`` times the
#: noise level: the largest of ``n_bins`` noise-only bins stays below it with probability ~0.999.
_SIGNAL_BIN_FACTOR = 1000.0
#: Order of the differences :func:`displacement_noise_std` reads the noise from.
NOISE_DIFFERENCE_ORDER = 6


def displacement_noise_std(x):
    """Standard deviation of the white measurement noise on ``x``, from its sixth differences, m.

    White noise of variance ``s^2`` gives sixth differences of variance ``C(12, 6) s^2 = 924 s^2``,
    while a smooth motion's sixth difference is ``X (2 pi f dt)^6``: 5e-7 of the amplitude even
    at 40 samples per period (third differences leave 9e-4 there, more than a rig's noise).  The
    median absolute deviation keeps a field step or a glitch from counting as noise.  Noise that
    was low-passed before it was recorded shows here only by what is left of it at the highest
    frequencies, which is what a further smoothing could remove.

    Parameters
    ----------
    x : ndarray, shape (n,), n > 6
        Evenly sampled displacement, m.
    """
    differences = np.diff(np.asarray(x, dtype=float), NOISE_DIFFERENCE_ORDER)
    deviation = np.median(np.abs(differences - np.median(differences)))
    gain = math.comb(2 * NOISE_DIFFERENCE_ORDER, NOISE_DIFFERENCE_ORDER)
    return float(1.482602218505602 * deviation / math.sqrt(gain))


def derivative_window(t, x, *, shortest, longest):
    """The Savitzky-Golay window and order whose velocity is predicted nearest the truth.

    For each candidate (order in :data:`DERIVATIVE_ORDERS`, odd windows from ``shortest`` to
    ``longest``) the velocity's mean square error is predicted as the filter's bias on the
    recording's own motion spectrum -- ``sum_f |H(f) - i 2 pi f|^2 S(f)``, with ``S`` the tapered
    periodogram of ``x`` where it stands clearly above the noise -- plus its noise gain,
    ``s^2 sum_j h_j^2`` for the displacement noise ``s`` of :func:`displacement_noise_std`.  The
    smallest wins.  Noisy displacement so gets a longer window (a fixed one lets the noise
    drive the model's force: an errors-in-variables error that a fit then reads as physics);
    clean displacement keeps a short one.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Evenly spaced times (s) and displacements (m).
    shortest, longest : int
        Odd window bounds, samples.

    Returns
    -------
    window, polyorder : int
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.size
    longest = min(longest, n if n % 2 == 1 else n - 1)
    shortest = min(shortest, longest)
    dt = (t[-1] - t[0]) / (n - 1)
    noise = displacement_noise_std(x)
    taper = np.hanning(n)
    taper_energy = float(taper @ taper)
    power = np.abs(np.fft.rfft((x - x.mean()) * taper)) ** 2 / taper_energy
    level = noise**2 * math.log(_SIGNAL_BIN_FACTOR * power.size)
    # each bin's share of the motion's variance (noise-only bins left out: their excess is chance)
    share = np.where(power > level, power - noise**2, 0.0) * 2.0 / n
    omega = 2.0 * math.pi * np.fft.rfftfreq(n, dt)
    windows = sorted({int(w) | 1 for w in np.geomspace(shortest, longest, DERIVATIVE_WINDOW_CANDIDATES)} | {shortest | 1})
    best, best_error = (shortest | 1, DERIVATIVE_ORDERS[0]), math.inf
    for order in DERIVATIVE_ORDERS:
        for window in windows:
            if window <= order + 1 or window > longest:
                continue
            weights = savgol_weights(window, order, 1, dt)
            # the centred filter's response sum_j h_j exp(i omega (j - m) dt), on the periodogram's bins
            response = np.conj(np.fft.rfft(weights, n)) * np.exp(-1j * omega * (window // 2) * dt)
            error = float(np.sum(np.abs(response - 1j * omega) ** 2 * share) + noise**2 * float(weights @ weights))
            if error < best_error:
                best, best_error = (window, order), error
    return best


def _local_polynomial_operators(window, polyorder):
    """Least-squares operators of a polynomial fitted over ``window`` samples, positions scaled to [-1, 1].

    Returns ``(solve, positions)``: ``solve @ y`` gives the polynomial's coefficients in the scaled
    position ``u = (j - m) / m`` (``m = window // 2``) for samples ``y`` of the window.  Scaling the
    positions keeps the fit well conditioned: SciPy's ``savgol_coeffs`` builds it on integer
    positions and loses every digit for a quintic over ~1000 samples (1.17: weights summing to
    2e-10 instead of 1).
    """
    half = window // 2
    positions = (np.arange(window) - half) / half
    vandermonde = positions[:, None] ** np.arange(polyorder + 1)
    q, r = np.linalg.qr(vandermonde)
    return np.linalg.solve(r, q.T), positions


def _derivative_rows(points, polyorder, derivative):
    """Rows that take polynomial coefficients (in ``u``) to the ``derivative``-th ``u``-derivative at ``points``."""
    powers = np.arange(polyorder + 1)
    factor = np.ones(polyorder + 1)
    for k in range(derivative):
        factor = factor * (powers - k)
    exponent = np.maximum(powers - derivative, 0)
    return np.where(powers >= derivative, factor * np.asarray(points, dtype=float)[:, None] ** exponent, 0.0)


def savgol_weights(window, polyorder, derivative, dt):
    """Centred Savitzky-Golay weights (``estimate_k = weights @ y[k - m : k + m + 1]``), well conditioned.

    Parameters
    ----------
    window, polyorder, derivative : int
        Odd window (samples), polynomial degree, order of the derivative.
    dt : float
        Sample interval, s; the weights of a derivative of order d carry 1/s^d.
    """
    solve, _ = _local_polynomial_operators(window, polyorder)
    rows = _derivative_rows([0.0], polyorder, derivative)
    return (rows @ solve)[0] / ((window // 2) * dt) ** derivative


def savgol(x, window, polyorder, derivative, dt):
    """The Savitzky-Golay estimate of ``x`` or its derivative at every sample, well conditioned.

    Centred fits inside; in the ``window // 2`` samples at each end the first (last) window's
    polynomial evaluated there, as SciPy's ``mode="interp"``.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    half = window // 2
    solve, positions = _local_polynomial_operators(window, polyorder)
    scale = (half * dt) ** derivative
    rows = _derivative_rows(positions, polyorder, derivative)
    centre = rows[half] @ solve
    out = np.empty(n)
    out[half:n - half] = np.correlate(x, centre, mode="valid") / scale
    out[:half] = (rows[:half] @ (solve @ x[:window])) / scale
    out[n - half:] = (rows[half + 1:] @ (solve @ x[n - window:])) / scale
    return out


def smooth_derivatives(t, x, *, window=21, polyorder=3, edge_window=None):
    """Smoothed displacement, velocity and acceleration from evenly sampled ``x``.

    Savitzky-Golay smoothing differentiator: a polynomial of ``polyorder``
    least-squares fitted over ``window`` samples around each point (near the ends
    the first or last window's polynomial, as SciPy's ``mode="interp"``; computed
    on scaled positions, :func:`savgol`).  For white noise of standard
    deviation ``s`` on ``x`` the velocity noise is about ``s / (dt window^1.5)``.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Evenly spaced times (s) and displacements (m).
    window : int
        Odd number of samples in the fitting window.
    polyorder : int
        Degree of the local polynomial.
    edge_window : int, optional
        A shorter window (same order) for the ``window // 2`` samples at each end, where
        ``window`` cannot centre; None: ``window`` throughout (SciPy's ``mode="interp"``).

    Returns
    -------
    x_smooth, v, a : ndarray, shape (n,)
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = t.size
    if n < 4:
        raise InputError("need at least 4 samples to differentiate a motion")
    dt = (t[-1] - t[0]) / (n - 1)
    window = min(window, n if n % 2 == 1 else n - 1)
    if window <= polyorder:
        polyorder = window - 1
    x_smooth, v, a = (savgol(x, window, polyorder, derivative, dt) for derivative in (0, 1, 2))
    if edge_window is not None and edge_window < window:
        # where the long window cannot centre its polynomial extrapolates (2e-2 of a sinusoid's velocity
        # amplitude at the end for a quintic over half a period): the shorter fit takes over there
        half = window // 2
        for smoothed, derivative in ((x_smooth, 0), (v, 1), (a, 2)):
            short = savgol(x, edge_window, min(polyorder, edge_window - 1), derivative, dt)
            smoothed[:half] = short[:half]
            smoothed[-half:] = short[-half:]
    return x_smooth, v, a


@dataclass(frozen=True)
class SampledMotion:
    """Motion given by samples (a recording), differentiated once on construction.

    Build with :meth:`from_samples`; attributes are the smoothed arrays.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    v_m_s: np.ndarray
    a_m_s2: np.ndarray

    code = MOTION_SAMPLED

    def __post_init__(self):
        # the kernels' interval search and Hermite read the table unchecked: a NaN, a repeated or
        # falling time, or arrays of different lengths would give wrong motion, not an error
        names = ("t_s", "x_m", "v_m_s", "a_m_s2")
        arrays = [np.asarray(getattr(self, name)) for name in names]
        for name, array in zip(names, arrays):
            if array.ndim != 1:
                raise InputError(f"a sampled motion's {name} must be 1-D, got shape {array.shape}", key=name)
        if len({array.size for array in arrays}) != 1:
            raise InputError("a sampled motion's t_s, x_m, v_m_s and a_m_s2 must have one length, got "
                             + ", ".join(str(array.size) for array in arrays), key="t_s")
        if arrays[0].size < 2:
            raise InputError(f"a sampled motion needs at least 2 samples, got {arrays[0].size}", key="t_s")
        for name, array in zip(names, arrays):
            bad = np.flatnonzero(~np.isfinite(array))
            if bad.size:
                raise InputError(f"a sampled motion's {name} is not finite at index {bad[0]} ({array[bad[0]]!r})", key=name)
        falling = np.flatnonzero(np.diff(arrays[0]) <= 0.0)
        if falling.size:
            i = falling[0]
            raise InputError(f"a sampled motion's times must be strictly increasing: t_s[{i + 1}] = {arrays[0][i + 1]!r} "
                             f"after t_s[{i}] = {arrays[0][i]!r}", key="t_s")

    @classmethod
    def from_samples(cls, t_s, x_m, *, window=21, polyorder=3, edge_window=None):
        """Differentiate recorded displacement (see :func:`smooth_derivatives`)."""
        t = np.ascontiguousarray(t_s, dtype=np.float64)
        x_smooth, v, a = smooth_derivatives(t, x_m, window=window, polyorder=polyorder, edge_window=edge_window)
        return cls(t, np.ascontiguousarray(x_smooth), np.ascontiguousarray(v), np.ascontiguousarray(a))

    @classmethod
    def exact(cls, t_s, x_m, v_m_s, a_m_s2):
        """Samples whose derivatives are known (no smoothing)."""
        as_array = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        return cls(as_array(t_s), as_array(x_m), as_array(v_m_s), as_array(a_m_s2))

    @property
    def period_s(self):
        return None

    def kernel_arguments(self):
        return MOTION_SAMPLED, np.zeros(4), self.t_s, self.x_m, self.v_m_s, self.a_m_s2

    def evaluate(self, t):
        """Hermite-interpolated displacement and velocity, linear acceleration, at ``t``."""
        from hybridsim.kernels.motion import motion_state

        t = np.atleast_1d(np.asarray(t, dtype=float))
        code, params, tt, xx, vv, aa = self.kernel_arguments()
        out = np.array([motion_state(ti, code, params, tt, xx, vv, aa) for ti in t])
        return out[:, 0], out[:, 1], out[:, 2]


class FieldSchedule:
    """A piecewise-constant, right-continuous control schedule (field in kV/mm, or current).

    Parameters
    ----------
    times_s : sequence of float
        Switching times, strictly increasing; the first must be <= the start
        of any simulation that uses the schedule.
    values : sequence of float
        The control value held from each time to the next.
    recorded : bool
        The schedule comes from a recording's control column: its switches are
        data, so the switching-rate check of :meth:`check` does not apply.
    guarded : sequence of bool, optional
        One flag per time: True where the change at that time is a real switch
        (a step of the control), False where it is a stair of a ramp followed at
        the sample clock (see :func:`hybridsim.model.control_signal.interpret_control`).
        The first entry (the initial value, no switch) is ignored.  Default:
        every change is a real switch.  The simulation's steps-per-switch guard
        applies to the real switches only (:meth:`guarded_switch_times`).
    """

    def __init__(self, times_s, values, *, recorded=False, guarded=None):
        times = np.asarray(times_s, dtype=float)
        values = np.asarray(values, dtype=float)
        if times.ndim != 1 or times.size == 0 or times.shape != values.shape:
            raise InputError("a field schedule needs as many values as times, at least one", key="field")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise InputError("field schedule times and values must be finite", key="field")
        if np.any(np.diff(times) <= 0.0):
            raise InputError("field schedule times must be strictly increasing", key="field")
        self.times_s = times
        self.values = values
        self.recorded = recorded
        gaps = np.diff(times)
        self.min_interval_s = float(gaps.min()) if gaps.size else math.inf
        self.max_abs_value = float(np.max(np.abs(values)))
        self._times_list = times.tolist()
        self._values_list = values.tolist()
        if guarded is None:
            guarded_flags = np.ones(times.size, dtype=bool)
        else:
            guarded_flags = np.asarray(guarded)
            if guarded_flags.shape != times.shape or guarded_flags.dtype != np.bool_:
                raise InputError("a field schedule's guarded flags must be one boolean per time")
            guarded_flags = guarded_flags.copy()
        guarded_flags[0] = True  # the initial value is no switch; keep the flag meaningless but defined
        guarded_flags.setflags(write=False)
        self.guarded = guarded_flags
        real = times[1:][guarded_flags[1:]]
        # the same measure as min_interval_s, over the real switches only (the first time stands for the start)
        real_gaps = np.diff(np.concatenate([times[:1], real]))
        self.min_guarded_interval_s = float(real_gaps.min()) if real_gaps.size else math.inf

    @classmethod
    def constant(cls, value):
        """The same value from t = 0 on."""
        return cls([0.0], [value])

    @classmethod
    def parse(cls, text):
        """Parse ``"0:4,1.0:0,1.25:4"`` (``time_s:value`` pairs)."""
        times, values = [], []
        for number, item in enumerate(text.split(","), start=1):
            parts = item.strip().split(":")
            if len(parts) != 2:
                raise InputError(f"item {number} {item.strip()!r} is not time_s:kV_per_mm", key="--field-schedule")
            try:
                times.append(float(parts[0]))
                values.append(float(parts[1]))
            except ValueError:
                raise InputError(f"item {number} {item.strip()!r} is not two numbers", key="--field-schedule") from None
        try:
            return cls(times, values)
        except InputError as error:
            raise InputError(error.reason, key="--field-schedule") from None

    @classmethod
    def square_wave(cls, high, low, frequency_Hz, duration_s, *, cycles_on=1, cycles_off=1, start_high=True):
        """The seed's Fig. 19 pattern: ``high`` for ``cycles_on`` motion cycles, then ``low``.

        At 4 Hz with one cycle on and one off the field switches every 0.25 s.
        """
        period = 1.0 / frequency_Hz
        times, values = [0.0], [high if start_high else low]
        t, state = 0.0, start_high
        while True:
            t += (cycles_on if state else cycles_off) * period
            if t >= duration_s:
                break
            state = not state
            times.append(t)
            values.append(high if state else low)
        return cls(times, values)

    def value_at(self, t):
        """Control value at times ``t`` (right-continuous)."""
        if isinstance(t, float):
            return self._values_list[max(bisect.bisect_right(self._times_list, t) - 1, 0)]
        index = np.searchsorted(self.times_s, np.asarray(t, dtype=float), side="right") - 1
        return self.values[np.clip(index, 0, None)]

    def switches_within(self, t_start, t_end):
        """(times, values) of the switches strictly after ``t_start`` and before ``t_end``."""
        if self.times_s.size == 1:
            return _NO_SWITCHES, _NO_SWITCHES
        inside = (self.times_s > t_start) & (self.times_s < t_end)
        return self.times_s[inside], self.values[inside]

    def guarded_switch_times(self, t_start=-math.inf, t_end=math.inf):
        """Times (s) of the real switches strictly after ``t_start`` and before ``t_end``.

        Ramp stairs (``guarded`` False) are left out: they are a ramp followed at
        the sample clock, not steps the integrator must resolve one by one.
        """
        if self.times_s.size == 1:
            return _NO_SWITCHES
        times = self.times_s[1:][self.guarded[1:]]
        return times[(times > t_start) & (times < t_end)]

    def check(self, t_start, *, key="field"):
        """Refuse schedules that start late or switch faster than the model describes."""
        if self.times_s[0] > t_start:
            raise InputError(
                f"the schedule starts at {self.times_s[0]} s, after the simulation start {t_start} s: "
                "give the value from the start (nothing is assumed before it)",
                key=key,
            )
        if self.min_interval_s < MIN_SWITCH_INTERVAL_S and not self.recorded:
            gaps = np.diff(self.times_s)
            i = int(np.argmin(gaps))
            raise InputError(
                f"switches {gaps.min() * 1e3:.3g} ms apart (at {self.times_s[i]} s and {self.times_s[i + 1]} s): "
                f"the model's yield stress follows the field instantly, which holds only for switching "
                f"slower than about one per {MIN_SWITCH_INTERVAL_S * 1e3:g} ms "
                f"(at most {1 / MIN_SWITCH_INTERVAL_S:g} switches per second)",
                key=key,
            )

    def __repr__(self):
        pairs = ",".join(f"{t:g}:{v:g}" for t, v in zip(self.times_s, self.values))
        return f"FieldSchedule({pairs!r})"
