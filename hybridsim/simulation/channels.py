"""Measurement-channel transforms of the recorder (the ``channel`` route of the effect catalogue).

The recorder is not the damper: what it writes is the damper's force passed
through the recorder's own processing.  :func:`moving_average` is the filter of
``recorder_filter`` (``docs/design.md``, effect catalogue): a centred moving
average over a window given as a fraction of the motion period
(:func:`motion_period_s`).  A causal filter is a centred one plus a delay of half
its window; the delay is common to the displacement and force channels of the
recorder, so it does not move one against the other, and only the centred part
changes what the model must reproduce.
"""

from __future__ import annotations

import math

import numpy as np

from hybridsim.errors import InputError
from hybridsim.model.inputs import SineMotion


def moving_average(times_s, values, window_s):
    """Centred moving average of the piecewise-linear signal through ``(times_s, values)``.

    ``mean of f over [t - L/2, t + L/2]`` at each sample time ``t``, the window
    clipped to the record (a shorter, one-sided window near its ends).  The
    integral of the linear interpolant is exact, so the result is continuous in
    ``L`` (a fit can move the window by less than a sample) and uneven sampling is
    handled; ``L = 0`` returns the values themselves.

    Parameters
    ----------
    times_s : ndarray, shape (n,)
        Strictly increasing sample times, s.
    values : ndarray, shape (..., n)
        Signals sampled at ``times_s`` (the last axis is time).
    window_s : float
        Window length ``L``, s (>= 0).

    Returns
    -------
    ndarray, shape of ``values``
    """
    t = np.asarray(times_s, dtype=float)
    f = np.asarray(values, dtype=float)
    if not (math.isfinite(window_s) and window_s >= 0.0):
        raise InputError(f"a moving-average window must be finite and >= 0, got {window_s}", key="window")
    if window_s == 0.0 or t.size < 2:
        return f.copy()
    widths = np.diff(t)
    slopes = np.diff(f, axis=-1) / widths
    # integral of the interpolant from t[0] to each sample time
    nodes = np.concatenate([np.zeros(f.shape[:-1] + (1,)), np.cumsum(0.5 * (f[..., 1:] + f[..., :-1]) * widths, axis=-1)],
                           axis=-1)

    def integral(tau):
        i = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, t.size - 2)
        s = tau - t[i]
        return nodes[..., i] + f[..., i] * s + 0.5 * slopes[..., i] * s * s

    low = np.maximum(t - 0.5 * window_s, t[0])
    high = np.minimum(t + 0.5 * window_s, t[-1])
    return (integral(high) - integral(low)) / (high - low)


def motion_period_s(motion):
    """The motion's period, s: exact for a sinusoid, from the mean-crossing rate of recorded samples.

    Raises
    ------
    InputError
        Sampled motion that crosses its mean fewer than twice (no period to speak of).
    """
    if isinstance(motion, SineMotion):
        return motion.period_s
    x = np.asarray(motion.x_m, dtype=float)
    above = x > x.mean()
    crossings = np.flatnonzero(above[1:] != above[:-1])
    if crossings.size < 2:
        raise InputError("the motion crosses its mean fewer than twice: a filter window in periods is undefined",
                         key="recorder_filter")
    t = np.asarray(motion.t_s, dtype=float)
    return 2.0 * float(t[crossings[-1]] - t[crossings[0]]) / (crossings.size - 1)
