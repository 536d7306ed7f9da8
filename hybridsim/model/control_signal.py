"""A logged control column read as a measured signal (docs/design.md section 4).

A recording's control column (coil current, driver voltage, field) carries a
few mV or mA of noise at every sample, ramps where the driver slews and
overshoots after a step.  :func:`interpret_control` turns it into the clean
piecewise schedule the kernels take:

* **noise** -- the standard deviation ``sigma`` is estimated from the first
  differences, ``1.4826 * median(|diff|) / sqrt(2)`` (the median absolute
  deviation of the differences about zero, the true difference on a flat
  stretch; white noise of std ``sigma`` gives differences of std
  ``sqrt(2) sigma``).  Steps and ramps are a minority of the differences, so
  the median ignores them.  The first estimate takes the smallest over lags 1
  to :data:`NOISE_LAGS` (a column switching every sample is not noise); it is
  then repeated on the first differences inside the plateaus found (the flat
  stretches) and the column segmented again with it.
* **deadband** -- ``k sigma`` with ``k`` chosen so that white noise crosses it
  with probability :data:`FALSE_SWITCH_PROBABILITY` over the whole record:
  each sample is tested once against its plateau's running mean, so
  ``k = Phi^-1(1 - p / 2)`` with ``p = FALSE_SWITCH_PROBABILITY / n`` (and at
  least :data:`MIN_DEADBAND_SIGMAS`); ``k = 6.1`` for a million samples.  The
  test against a mean of ``m`` samples widens it by ``sqrt(1 + 1/m)``.
* **plateaus** -- runs of samples within the deadband of their running mean;
  the level is the mean of the run's samples, not the noisy sample.
* **transitions** -- between two plateaus (a new plateau starts where
  :data:`SETTLE_SAMPLES` consecutive samples lie within the deadband of their
  mean) the samples are read, in this order, as

  1. a **ramp** (a driver's slew): at least :data:`MIN_RAMP_SAMPLES` samples on
     a straight line within the deadband, moving from the old level towards
     the new one.  The line is least-squares fitted, extended to where it meets
     the neighbouring levels, and followed as a staircase at the sample clock
     (the values on the line, clipped to the levels).  Its stairs are not real
     switches (``guarded`` False);
  2. a **step with settling**: the samples cross the midpoint between the
     levels once, within fewer than :data:`MIN_RAMP_SAMPLES` samples (an edge
     that straddles a sample, a fast slew), and overshoot the new level by at
     most the step's size.  The
     step is placed at the first sample past the midpoint (right-continuous:
     that sample carries the new level); the samples around it are absorbed
     into the two plateaus and an overshoot beyond the deadband is reported;
  3. a **monotone approach** that is no straight line (a first-order driver):
     followed as straight pieces, split where the line fits worst, stairs not
     guarded;
  4. otherwise **real fast switching**: the samples are split into short runs,
     each a level of its own with a real switch at its first sample, so a
     schedule that truly switches faster than the step allows is still refused.

A column without noise (``sigma`` = 0: a constant, or exact levels as written by
a formula) is taken as it is: every change is a switch at its sample, the same
times and values, bit for bit, as reading every change as a switch.  Only runs
of at least :data:`MIN_RAMP_SAMPLES` equal changes in one direction are marked
as ramp stairs there.

Limitations: a ramp slower than about one deadband per :data:`SETTLE_SAMPLES`
samples is not told from a plateau over so short a window; it is followed as
small real steps (each about a deadband high).  A column quantised coarser than
its noise (more than half of its sample-to-sample differences exactly zero) has
``sigma`` = 0 and is taken as clean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridsim.errors import InputError

#: Probability that white noise alone makes one false switch anywhere in the record.
FALSE_SWITCH_PROBABILITY = 1e-3
#: Smallest deadband in noise standard deviations (short records).
MIN_DEADBAND_SIGMAS = 4.0
#: Consecutive samples within the deadband of their mean that start a new plateau.
SETTLE_SAMPLES = 4
#: Longest plateau that may be a piece of a ramp (see _merge_moving_plateaus); slower ramps are followed
#: as small real steps.
MAX_MOVING_PLATEAU_SAMPLES = 64
#: Slope significance (standard errors) that makes such a plateau a piece of a ramp.
MOVING_SLOPE_SIGMAS = 3.0
#: Fewest samples of a transition read as a ramp.
MIN_RAMP_SAMPLES = 3
#: Lags (samples) of the differences the first noise estimate takes the smallest of.
NOISE_LAGS = 3
#: Scale from the median absolute deviation to the standard deviation of Gaussian noise.
MAD_TO_STD = 1.4826

_NO_EVENTS = ()


@dataclass(frozen=True)
class ControlSignal:
    """A control column read as a measured signal (see the module docstring).

    Attributes
    ----------
    times_s, values : ndarray, shape (m,)
        The clean right-continuous schedule: ``values[i]`` holds from
        ``times_s[i]`` on (the first time is the record's start), in the
        column's unit.
    guarded : ndarray of bool, shape (m,)
        True where the change at ``times_s[i]`` is a real switch, False for a
        ramp's stairs (the first entry stands for the start).
    noise_std : float
        Estimated noise standard deviation, in the column's unit.
    deadband : float
        Departure from a plateau's mean taken as a real change, in the column's unit.
    deadband_sigmas : float
        ``deadband / noise_std``.
    steps : tuple of (float, float, float)
        Real switches: (time s, level before, level after).
    ramps : tuple of (float, float, float, float)
        (start s, end s, level at start, level at end) of each ramp followed.
    overshoots : tuple of (float, float, float)
        (step time s, peak value, settling time s) of each step whose samples
        overshot the new level by more than the deadband (absorbed into it).
    clean : bool
        The column has no noise and was taken as it is.
    """

    times_s: np.ndarray
    values: np.ndarray
    guarded: np.ndarray
    noise_std: float
    deadband: float
    deadband_sigmas: float
    steps: tuple = _NO_EVENTS
    ramps: tuple = _NO_EVENTS
    overshoots: tuple = _NO_EVENTS
    clean: bool = False

    def schedule(self):
        """The clean schedule as a recorded :class:`~hybridsim.model.inputs.FieldSchedule`."""
        from hybridsim.model.inputs import FieldSchedule

        return FieldSchedule(self.times_s, self.values, recorded=True, guarded=self.guarded)

    @property
    def summary(self):
        """One line: noise, deadband, levels, steps, ramps, overshoots."""
        levels = np.unique(self.values)
        level_text = (f"{self.values.size} plateaus and stairs" if levels.size > 4
                      else "levels " + ", ".join(f"{v:.6g}" for v in levels))
        if self.clean:
            noise_text = "no noise (taken as recorded)"
        else:
            noise_text = (f"noise std {self.noise_std:.3g}, deadband {self.deadband:.3g} "
                          f"({self.deadband_sigmas:.2f} sigma)")
        return (f"control: {noise_text}; {level_text}; {len(self.steps)} steps, "
                f"{len(self.ramps)} ramps, {len(self.overshoots)} overshoots")


def deadband_sigmas(samples, *, false_switch_probability=FALSE_SWITCH_PROBABILITY):
    """Deadband in noise standard deviations for a record of ``samples`` samples.

    Each sample is tested once; a two-sided Gaussian tail of
    ``false_switch_probability / samples`` per sample gives at most
    ``false_switch_probability`` expected false switches over the record.
    """
    from scipy.special import ndtri  # here, not at import: scipy.special alone costs ~0.3 s to import

    per_sample = false_switch_probability / max(int(samples), 1)
    return max(float(ndtri(1.0 - 0.5 * per_sample)), MIN_DEADBAND_SIGMAS)


def estimate_noise_std(values, *, flat=None):
    """Noise standard deviation of a column from its first differences (see the module docstring).

    Parameters
    ----------
    values : ndarray, shape (n,)
    flat : ndarray of bool, shape (n - 1,), optional
        First differences to use (both samples on one plateau).  Without it the
        estimate is the smallest over the differences at lags 1 to
        :data:`NOISE_LAGS`: a column that truly switches every sample (or every
        other) has large lag-1 (or lag-2) differences that are no noise, while
        its differences at the period of the switching are noise alone.
    """
    values = np.asarray(values, dtype=float)
    if flat is not None:
        differences = np.diff(values)[flat]
        if differences.size == 0:
            return 0.0
        return MAD_TO_STD * float(np.median(np.abs(differences))) / math.sqrt(2.0)
    estimates = [MAD_TO_STD * float(np.median(np.abs(values[lag:] - values[:-lag]))) / math.sqrt(2.0)
                 for lag in range(1, NOISE_LAGS + 1) if values.size > lag]
    return min(estimates) if estimates else 0.0


def interpret_control(t_s, values, *, false_switch_probability=FALSE_SWITCH_PROBABILITY, noise_std=None):
    """Read a logged control column as steps, ramps and plateaus with noise.

    Parameters
    ----------
    t_s : ndarray, shape (n,)
        Sample times, s, strictly increasing.
    values : ndarray, shape (n,)
        The control column, in its unit (A, V or kV/mm).
    false_switch_probability : float
        Expected number of false switches that noise alone may cause over the
        record; sets the deadband (:func:`deadband_sigmas`).
    noise_std : float, optional
        The noise standard deviation if known (e.g. from the logger's data
        sheet); default estimated from the column.

    Returns
    -------
    ControlSignal
    """
    t = np.ascontiguousarray(t_s, dtype=float)
    x = np.ascontiguousarray(values, dtype=float)
    if t.ndim != 1 or t.shape != x.shape or t.size == 0:
        raise InputError("a control column needs as many values as times, at least one")
    if not (math.isfinite(false_switch_probability) and 0.0 < false_switch_probability < 1.0):
        raise InputError(f"false_switch_probability must be in (0, 1), got {false_switch_probability}",
                         key="false_switch_probability")
    if noise_std is not None and not (math.isfinite(noise_std) and noise_std >= 0.0):
        raise InputError(f"noise_std must be finite and >= 0, got {noise_std}", key="noise_std")
    k = deadband_sigmas(x.size, false_switch_probability=false_switch_probability)
    sigma = estimate_noise_std(x) if noise_std is None else float(noise_std)
    if sigma == 0.0:
        return _clean_column(t, x, k)
    reading = _read_noisy(t, x, sigma * k, k)
    if noise_std is None:
        refined = estimate_noise_std(x, flat=reading.flat_differences)
        if refined > 0.0 and refined != sigma:
            sigma = refined
            reading = _read_noisy(t, x, sigma * k, k)
    changes = np.flatnonzero(np.diff(reading.clean) != 0.0) + 1
    times = np.concatenate([t[:1], t[changes]])
    levels = np.concatenate([reading.clean[:1], reading.clean[changes]])
    guarded = np.concatenate([[True], ~reading.stair[changes]])
    steps = tuple((float(t[i]), float(reading.clean[i - 1]), float(reading.clean[i])) for i in changes if not reading.stair[i])
    return ControlSignal(times, levels, guarded, sigma, sigma * k, k, steps, tuple(reading.ramps),
                         tuple(reading.overshoots), clean=False)


def _clean_column(t, x, k):
    """A column without noise: every change a switch at its sample (ramps of equal changes marked as stairs)."""
    changes = np.flatnonzero(np.diff(x) != 0.0) + 1
    times = np.concatenate([[t[0]], t[changes]])
    levels = np.concatenate([[x[0]], x[changes]])
    stair = np.zeros(x.size, dtype=bool)
    ramps = []
    differences = np.diff(x)
    start = 0
    while start < differences.size:
        stop = start + 1
        if differences[start] != 0.0:
            reference = differences[start]
            while stop < differences.size and abs(differences[stop] - reference) <= 1e-9 * abs(reference):
                stop += 1
        if stop - start >= MIN_RAMP_SAMPLES and differences[start] != 0.0:
            # samples start+1 .. stop are on the ramp; the change into each is a stair
            stair[start + 1:stop + 1] = True
            ramps.append((float(t[start]), float(t[stop]), float(x[start]), float(x[stop])))
        start = stop
    guarded = np.concatenate([[True], ~stair[changes]])
    steps = tuple((float(t[i]), float(x[i - 1]), float(x[i])) for i in changes if not stair[i])
    return ControlSignal(times, levels, guarded, 0.0, 0.0, k, steps, tuple(ramps), _NO_EVENTS, clean=True)


@dataclass
class _Reading:
    clean: np.ndarray          # the clean value at each sample
    stair: np.ndarray          # True where the change into the sample is a ramp stair
    flat_differences: np.ndarray  # differences with both samples on one plateau (own samples)
    ramps: list
    overshoots: list


def _grow_plateau(x, start, deadband):
    """First index after ``start`` whose sample leaves the deadband of the running mean (or len(x))."""
    n = x.size
    total, count, k = 0.0, 0, start
    chunk_size = 64
    while k < n:
        chunk = x[k:k + chunk_size]
        sums = total + np.cumsum(chunk)
        counts = count + np.arange(1, chunk.size + 1)
        before_sum = np.concatenate([[total], sums[:-1]])
        before_count = counts - 1
        if count == 0:
            before_sum[0], before_count[0] = chunk[0], 1  # the first sample starts the plateau
        mean_before = before_sum / before_count
        limit = deadband * np.sqrt(1.0 + 1.0 / before_count)
        out = np.abs(chunk - mean_before) > limit
        if count == 0:
            out[0] = False
        if out.any():
            return k + int(np.argmax(out))
        total, count, k = float(sums[-1]), int(counts[-1]), k + chunk.size
        chunk_size = min(chunk_size * 2, 1 << 16)
    return n


def _settle_index(x, start, deadband):
    """First index >= ``start`` that begins SETTLE_SAMPLES samples within the deadband of their mean (or None)."""
    n = x.size
    k = start
    chunk_size = 64
    while k + SETTLE_SAMPLES <= n:
        stop = min(n, k + chunk_size + SETTLE_SAMPLES - 1)
        windows = np.lib.stride_tricks.sliding_window_view(x[k:stop], SETTLE_SAMPLES)
        spread = np.max(np.abs(windows - windows.mean(axis=1, keepdims=True)), axis=1)
        settled = spread <= deadband
        if settled.any():
            return k + int(np.argmax(settled))
        k += windows.shape[0]
        chunk_size = min(chunk_size * 2, 1 << 16)
    return None


def _segments(x, deadband):
    """Alternating plateaus and transitions: a list of (kind, start, stop) with kind 'plateau' or 'transition'."""
    segments = []
    start, n = 0, x.size
    while start < n:
        stop = _grow_plateau(x, start, deadband)
        segments.append(("plateau", start, stop))
        if stop >= n:
            break
        settle = _settle_index(x, stop, deadband)
        if settle is None:
            segments.append(("transition", stop, n))
            break
        if settle > stop:
            segments.append(("transition", stop, settle))
        start = settle
    return segments


def _merge_moving_plateaus(segments, t, x, sigma):
    """Turn short plateaus that move steadily into parts of the transitions around them.

    A ramp of a few deadbands per settle window can pass the settle test here
    and there and so look like short plateaus between short transitions.  A
    plateau of at most :data:`MAX_MOVING_PLATEAU_SAMPLES` samples whose fitted
    slope is beyond :data:`MOVING_SLOPE_SIGMAS` of its standard errors is a
    piece of the ramp: it is merged with its neighbouring transitions, to be
    read as one.  A real short plateau taken for moving by chance (0.3 %) is
    split out again: it is no line and no single step, so the transition is
    read as fast switching, its runs each a level.  Plateaus of
    one or two samples between transitions are merged too (their slope
    cannot be judged; a transition of fast switching splits them out again).
    The first plateau stays, as the level the record starts from.
    """
    merged = [segments[0]]
    for kind, start, stop in segments[1:]:
        moving = False
        if kind == "plateau" and stop - start <= MAX_MOVING_PLATEAU_SAMPLES:
            if stop - start < 3:
                moving = True
            else:
                times = t[start:stop]
                slope, _, _, _ = _fit_line(times, x[start:stop])
                slope_error = sigma / math.sqrt(float(np.sum((times - times.mean()) ** 2)))
                moving = abs(slope) > MOVING_SLOPE_SIGMAS * slope_error
        if moving:
            kind = "transition"
        if kind == "transition" and merged[-1][0] == "transition":
            merged[-1] = ("transition", merged[-1][1], stop)
        else:
            merged.append((kind, start, stop))
    return merged


def _fit_line(t, x):
    """Least-squares line through (t, x): (slope, value at the mean time, mean time, max |residual|)."""
    centre = float(t.mean())
    offset = t - centre
    slope = float(np.dot(offset, x - x.mean()) / np.dot(offset, offset))
    intercept = float(x.mean())
    residual = x - (intercept + slope * offset)
    return slope, intercept, centre, float(np.max(np.abs(residual)))


def _read_noisy(t, x, deadband, deadband_in_sigmas):
    """Segment a noisy column and read each transition (see the module docstring)."""
    segments = _merge_moving_plateaus(_segments(x, deadband), t, x, deadband / deadband_in_sigmas)
    n = x.size
    owner = np.full(n, -1)       # plateau id of each sample (-1: a ramp's sample)
    own = np.zeros(n, dtype=bool)  # the sample counts in its plateau's mean
    stair = np.zeros(n, dtype=bool)
    ramp_value = np.zeros(n)
    plateau_count = 0
    plateau_ids = []              # id per segment index (None for transitions)
    for kind, start, stop in segments:
        if kind == "plateau":
            owner[start:stop] = plateau_count
            own[start:stop] = True
            plateau_ids.append(plateau_count)
            plateau_count += 1
        else:
            plateau_ids.append(None)

    def plateau_mean(segment_index):
        # a plateau's own samples lie within its segment (ramps may have taken some of its ends)
        _, first, end = segments[segment_index]
        members = own[first:end] & (owner[first:end] == plateau_ids[segment_index])
        return float(x[first:end][members].mean())

    ramps, overshoots = [], []
    for index, (kind, start, stop) in enumerate(segments):
        if kind != "transition":
            continue
        before = plateau_ids[index - 1]
        after = plateau_ids[index + 1] if index + 1 < len(segments) else None
        old_level = plateau_mean(index - 1)
        new_level = plateau_mean(index + 1) if after is not None else None
        bounds = (segments[index - 1][1], segments[index + 1][2] if after is not None else x.size)
        if _read_ramp(t, x, start, stop, old_level, new_level, before, after, bounds, deadband,
                      owner, own, stair, ramp_value, ramps):
            continue
        if new_level is not None and _read_settling_step(t, x, start, stop, old_level, new_level, before, after,
                                                         deadband, owner, overshoots):
            continue
        if new_level is not None and _read_monotone_approach(t, x, start, stop, old_level, new_level, deadband,
                                                             owner, own, stair, ramp_value, ramps):
            continue
        # real fast switching: short runs, each a level of its own
        run_start = start
        while run_start < stop:
            run_stop = min(_grow_plateau(x, run_start, deadband), stop)
            owner[run_start:run_stop] = plateau_count
            own[run_start:run_stop] = True
            plateau_count += 1
            run_start = run_stop

    members = own & (owner >= 0)
    sums = np.bincount(owner[members], weights=x[members], minlength=plateau_count)
    counts = np.bincount(owner[members], minlength=plateau_count).astype(float)
    _merge_indistinct_neighbours(owner, sums, counts, deadband)
    means = sums / np.maximum(counts, 1.0)
    clean = np.where(owner >= 0, means[np.maximum(owner, 0)], ramp_value)
    flat = own[1:] & own[:-1] & (owner[1:] == owner[:-1]) & (owner[1:] >= 0)
    return _Reading(clean, stair, flat, ramps, overshoots)


def _merge_indistinct_neighbours(owner, sums, counts, deadband):
    """Merge neighbouring plateaus whose means lie within the deadband of each other (in place).

    A plateau can end early where a settling transient (ringing after a step)
    met the settle test before it died out; the level after it is the same
    level by the very test that grows a plateau, so it is one plateau.
    """
    starts = np.concatenate([[0], np.flatnonzero(np.diff(owner) != 0) + 1])
    run_owner = owner[starts]
    remap = np.arange(sums.size)
    previous = -1
    for pid in run_owner.tolist():
        if pid < 0:
            previous = -1
            continue
        if previous >= 0 and counts[pid] > 0 and counts[previous] > 0 and \
                abs(sums[pid] / counts[pid] - sums[previous] / counts[previous]) <= deadband:
            sums[previous] += sums[pid]
            counts[previous] += counts[pid]
            sums[pid] = counts[pid] = 0.0
            remap[pid] = previous
            continue
        previous = pid
    merged = owner >= 0
    owner[merged] = remap[owner[merged]]


def _read_ramp(t, x, start, stop, old_level, new_level, before, after, bounds, deadband, owner, own, stair, ramp_value,
               ramps):
    """Read samples start..stop as a ramp if they lie on a line; mark them and return True.

    ``bounds`` are the first sample of the plateau before and the end of the one
    after: the extension leaves each plateau at least one sample for its mean.
    """
    if stop - start < MIN_RAMP_SAMPLES:
        return False
    slope, intercept, centre, worst = _fit_line(t[start:stop], x[start:stop])
    rise = slope * (t[stop - 1] - t[start])
    if worst > deadband or abs(rise) <= deadband:
        return False
    if new_level is not None and rise * (new_level - old_level) <= 0.0:
        return False
    # extend the ramp into the neighbouring plateaus up to where the line meets their levels
    first = start
    while first - 1 > bounds[0] and owner[first - 1] == before and (intercept + slope * (t[first - 1] - centre) - old_level) * slope > 0.0:
        first -= 1
    last = stop
    if new_level is not None:
        while last < bounds[1] - 1 and owner[last] == after and (new_level - intercept - slope * (t[last] - centre)) * slope > 0.0:
            last += 1
    if last - first > stop - start:
        slope, intercept, centre, _ = _fit_line(t[first:last], x[first:last])
    bound = new_level if new_level is not None else math.copysign(math.inf, slope)
    low, high = sorted((old_level, bound))
    line = np.clip(intercept + slope * (t[first:last] - centre), low, high)
    owner[first:last] = -1
    own[first:last] = False
    ramp_value[first:last] = line
    stair[first:last] = True
    if last < x.size:
        stair[last] = True  # the landing on the new plateau is the ramp's last stair
    end_level = float(line[-1]) if new_level is None else float(new_level)
    start_s = centre + (old_level - intercept) / slope
    end_s = centre + (end_level - intercept) / slope
    ramps.append((float(start_s), float(end_s), float(old_level), end_level))
    return True


def _read_monotone_approach(t, x, start, stop, old_level, new_level, deadband, owner, own, stair, ramp_value, ramps):
    """Follow a monotone, non-linear move between the levels (a first-order driver) as straight pieces.

    The samples must stay between the levels (within the deadband) and never
    fall back by more than two deadbands.  The move is split at its worst-fitting
    sample until each piece lies on its least-squares line within the deadband;
    the staircase takes the pieces' line values (held monotone, clipped to the
    levels), its stairs not guarded.  Reported as one ramp from the old level to the new.
    """
    size = new_level - old_level
    if abs(size) <= deadband:
        return False
    progress = math.copysign(1.0, size) * (x[start:stop] - old_level)
    if progress.min() < -deadband or progress.max() > abs(size) + deadband:
        return False
    if np.any(progress < np.maximum.accumulate(progress) - 2.0 * deadband):
        return False
    values = np.empty(stop - start)
    pending = [(start, stop)]
    while pending:
        first, last = pending.pop()
        if last - first <= 2:
            values[first - start:last - start] = x[first:last]
            continue
        slope, intercept, centre, worst = _fit_line(t[first:last], x[first:last])
        line = intercept + slope * (t[first:last] - centre)
        if worst <= deadband:
            values[first - start:last - start] = line
            continue
        split = first + max(1, int(np.argmax(np.abs(x[first:last] - line))))
        pending += [(first, split), (split, last)]
    low, high = sorted((old_level, new_level))
    direction = math.copysign(1.0, size)
    # the move is monotone (checked above): pieces that meet out of order by noise are held level instead
    values = direction * np.maximum.accumulate(direction * values)
    owner[start:stop] = -1
    own[start:stop] = False
    ramp_value[start:stop] = np.clip(values, low, high)
    stair[start:stop + 1 if stop < x.size else stop] = True
    ramps.append((float(t[start]), float(t[stop - 1]), float(old_level), float(new_level)))
    return True


def _read_settling_step(t, x, start, stop, old_level, new_level, before, after, deadband, owner, overshoots):
    """Read samples start..stop as one step with settling (see the module docstring); return True if so."""
    size = new_level - old_level
    if abs(size) <= deadband:
        return False
    direction = math.copysign(1.0, size)
    past = direction * (x[start:stop] - 0.5 * (old_level + new_level)) > 0.0
    crossing = int(np.argmax(past)) if past.any() else stop - start
    if past[:crossing].any() or not past[crossing:].all():
        return False  # crosses the midpoint more than once: not one step
    if crossing >= MIN_RAMP_SAMPLES:
        return False  # too long short of the midpoint for a straddled edge: a level of its own
    beyond = direction * (x[start + crossing:stop] - new_level)
    peak_excess = float(beyond.max()) if beyond.size else 0.0
    if peak_excess > abs(size):
        return False
    switch = start + crossing
    owner[start:switch] = before   # absorbed: take the levels, not counted in their means
    owner[switch:stop] = after
    if peak_excess > deadband:
        peak = new_level + direction * peak_excess
        overshoots.append((float(t[switch]), float(peak), float(t[stop] - t[switch])))
    return True
