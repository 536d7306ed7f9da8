"""Recordings prepared for fitting: the simulation job, the start-up window, the hold-out split.

**Initial state.** A recording starts mid-motion in an unknown damper state.
The model starts relaxed (``x1 = x``, no spring force) at the first sample and
the first motion cycle is left out of every residual and NRMSE: the *start-up
window* (its length is reported).  A start-up transient is not missing physics.

**Hold-out.** By default, within each constant control level with two or more
recordings, the one at the highest frequency is held out of the fit and only
predicted; the field-switching tests form one more such group.

A recording is prepared once (:func:`prepare_all`); the calibration and every
refit of a diagnosis take the prepared list (docs/design.md, fitting).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridsim.errors import InputError, NumericalError

#: Largest simulation step used for recordings, s (an integer fraction of the sample interval):
#: one step per sample at 3 kHz, three at 1 kHz.  Chosen from accuracy, not from the sample
#: interval: on a 1 kHz ER set every catalogue effect at its generator size is simulated within
#: 0.06 of a 1 % force-noise floor of a 16 times finer step at this bound (the test's bound: 0.1,
#: ``tests/test_effects.py``), and on a 3 kHz MR white-noise set the seed model, a lag, a
#: temperature, a fluid mass, air and seal friction within 0.03 (``tests/test_white_noise_mr.py``
#: tests the seed model and the lag).  The trapezoid is second order, the plain lag's included;
#: a slew-limited lag and a lag beside a fluid mass are still first order in the lag
#: (docs/notes.md, round 25).  A step a third longer than the 2.5e-4 s it replaced is a quarter
#: fewer steps at 1 kHz and half at 3 kHz, on every fit and diagnosis.
MAX_STEP_S = 1.0 / 3000.0


@dataclass(frozen=True)
class PreparedRecording:
    """A recording turned into a simulation job.

    Attributes
    ----------
    recording : Recording
        The rig test as read.
    motion : SampledMotion
        Its displacement with the derived velocity and acceleration.
    schedule : FieldSchedule
        Its control input.
    dt_s : float
        Simulation step, s (an integer fraction of the sample interval).
    mask : ndarray of bool, shape (n_samples,)
        Samples outside the start-up window (the ones every residual uses).
    startup_s : float
        Length of the start-up window, s.
    """

    recording: object
    motion: object
    schedule: object
    dt_s: float
    mask: np.ndarray
    startup_s: float

    @property
    def name(self):
        """The recording's file name."""
        return self.recording.name

    @property
    def control_level(self):
        """The constant control input, or None when it switches."""
        return self.recording.control_level

    @property
    def measured_N(self):
        """Measured force outside the start-up window, N, shape (n_used,)."""
        return self.recording.force_N[self.mask]

    @property
    def residual_weight(self):
        """``1 / (rms(F) sqrt(n_used))``: each recording counts as one in a pooled sum of squares, 1/N."""
        measured = self.measured_N
        return 1.0 / (np.sqrt(np.mean(measured**2)) * math.sqrt(np.count_nonzero(self.mask)))

    def residual_N(self, model_force_N):
        """Measured minus model force outside the start-up window, N, shape (n_used,)."""
        return (self.recording.force_N - model_force_N)[self.mask]

    def simulate_forces(self, models, *, threads=None, context=None):
        """Force traces at the recording's sample times, one row per model (technique 1, batch).

        Parameters
        ----------
        models : sequence
            :class:`DamperParameters`, or ``(damper, effects)`` pairs with
            ``effects = {name: {parameter: value}}`` (:mod:`hybridsim.effects`).
        threads : int, optional
        context : EffectContext, optional

        Returns
        -------
        ndarray, shape (len(models), n_samples)
            Force, N.
        """
        from hybridsim.simulation.batch import forces_at_sample_times

        try:
            return forces_at_sample_times(models, self.motion, self.schedule, sample_times_s=self.recording.t_s,
                                          dt_s=self.dt_s, x1_initial_m=float(self.motion.x_m[0]), threads=threads,
                                          context=context, period_s=1.0 / self.recording.frequency_Hz)
        except NumericalError as error:
            raise RuntimeError(f"{self.name}: {error}") from None


def prepare_recording(recording, *, startup_cycles=1.0):
    """Build the simulation job of one recording (motion, control schedule, step, start-up window).

    Parameters
    ----------
    recording : Recording
    startup_cycles : float
        Length of the start-up window in motion cycles.

    Returns
    -------
    PreparedRecording
    """
    interval = recording.sample_interval_s
    substeps = max(1, math.ceil(interval / MAX_STEP_S - 1e-9))
    motion = recording.motion()
    startup = startup_cycles / recording.frequency_Hz
    mask = recording.t_s >= recording.t_s[0] + startup
    if np.count_nonzero(mask) < 10:
        raise InputError(f"fewer than 10 samples after the {startup:.3g} s start-up window", file=recording.path)
    return PreparedRecording(recording, motion, recording.schedule(), interval / substeps, mask, startup)


def prepare_all(recordings):
    """Each item prepared: a :class:`Recording` is prepared, a :class:`PreparedRecording` kept as it is."""
    return [r if isinstance(r, PreparedRecording) else prepare_recording(r) for r in recordings]


def nrmse(measured, model):
    """``rms(measured - model) / rms(measured)``."""
    measured = np.asarray(measured)
    return float(np.sqrt(np.mean((measured - model) ** 2)) / np.sqrt(np.mean(measured**2)))


def nonzero_control_levels(prepared):
    """The distinct ``|control|`` of the constant-control recordings other than zero."""
    return {abs(p.control_level) for p in prepared if p.control_level not in (None, 0.0)}


def default_holdout(recordings):
    """Names held out: per constant control level with >= 2 recordings, the highest frequency one.

    Recordings whose control switches form one more group (the field-switching
    tests), so an effect seen only at field steps can be judged on a held-out test too.

    Parameters
    ----------
    recordings : sequence of Recording or PreparedRecording
    """
    groups = {}
    for r in recordings:
        r = r.recording if isinstance(r, PreparedRecording) else r
        level = r.control_level
        key = "switching" if level is None else round(level, 9)
        groups.setdefault(key, []).append(r)
    held = []
    for group in groups.values():
        if len(group) >= 2:
            held.append(max(group, key=lambda r: (r.frequency_Hz, r.name)).name)
    return sorted(held)


def split_holdout(prepared, holdout=None):
    """The hold-out names (sorted; default :func:`default_holdout`) and the prepared recordings fitted.

    Raises
    ------
    InputError
        A hold-out name is not in the set, or every recording is held out.
    """
    holdout = default_holdout(prepared) if holdout is None else sorted(holdout)
    unknown = set(holdout) - {p.name for p in prepared}
    if unknown:
        raise InputError(f"hold-out recording {sorted(unknown)[0]!r} is not in the set", key="holdout")
    fit_set = [p for p in prepared if p.name not in holdout]
    if not fit_set:
        raise InputError("every recording is held out: nothing to fit", key="holdout")
    return holdout, fit_set
