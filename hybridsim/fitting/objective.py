"""The calibration's objective: weighted force residuals over the fit recordings and their Jacobian.

Each recording's residual ``(F_model - F_meas) w`` is weighted by
``w = 1 / (rms(F_meas) sqrt(n))`` so every recording counts as one.  With
load-cell offsets on, each recording's mean residual is projected out (variable
projection: the offset is eliminated, so it costs no iterations).  The Jacobian
is by forward differences, every column of a recording simulated in the same
parallel batch as the point itself.

A point whose valve force falls with speed (a dynamic-Hedstrom loss too large)
has no unique inverse damper function and is outside the model: it is never
simulated, and its residual is :data:`WALL_FACTOR` times the start's, a wall the
trust region backs away from (docs/design.md, fitting).
"""

from __future__ import annotations

import copy
import sys

import numpy as np

from hybridsim.effects import assemble
from hybridsim.errors import InputError
from hybridsim.fitting.parameters import model_of
from hybridsim.model.valve import damper_function_is_increasing
from hybridsim.progress import is_terminal

#: Residual scale of a point outside the model (a valve force that falls with speed), relative to the start.
WALL_FACTOR = 10.0


def centred(part, offsets):
    """``part`` less its mean (per column) when load-cell offsets are fitted: a refit absorbs a constant."""
    return part - part.mean(axis=0) if offsets else part


class Objective:
    """Residual and Jacobian of a parameter set's model over the fit recordings.

    Parameters
    ----------
    fit_set : list of PreparedRecording
    parameters : Parameters
        The set at the start; the optimiser's vector moves its varying members.
    damper : DamperParameters
        The base fields the set does not hold.
    start : ndarray, shape (n_varying,)
        The start in optimiser units: the finite-difference step sizes are set from it,
        and the wall's residual is a multiple of its residual.
    context : EffectContext
    control_peak : float
        Largest ``|control|`` of the set: where the valve's monotonicity is checked.
    force_offsets : bool
        Project each recording's mean residual out (a fitted load-cell offset).
    threads : int, optional
    progress : bool or Progress
        Report each evaluation on stderr: a line rewritten in place, or a step of a
        :class:`hybridsim.progress.Progress` bar.
    memo : dict, optional
        Every point simulated, ``{point bytes: (residual, jacobian or None)}``, shared with an
        earlier objective of the same problem (same recordings, parameter set, damper and start):
        a fit run again asks for the same points, and gets them without simulating.  A scan's set and
        the held set after it (:meth:`restricted`) share one memo: their vectors differ in length, so
        their points never collide.

    Attributes
    ----------
    nfev : int
        Evaluations that simulated (the wall costs none).
    steps : ndarray, shape (n_varying,)
        Finite-difference steps, optimiser units.
    start_residual : ndarray

    Raises
    ------
    InputError
        The start's valve force falls with speed (outside the model).
    """

    def __init__(self, fit_set, parameters, damper, start, *, context, control_peak, force_offsets=True, threads=None,
                 progress=False, memo=None):
        self.fit_set = list(fit_set)
        self.parameters = parameters
        self.damper = damper
        self.context = context
        self.control_peak = control_peak
        self.force_offsets = force_offsets
        self.threads = threads
        self.progress = progress
        self.weights = [p.residual_weight for p in self.fit_set]
        self.steps = parameters.steps(start)
        self.nfev = 0
        self.residual_evaluations = 0  # nfev without the Jacobians' base points: the count the progress shows
        self._last = (None, None, None)
        self._point_forces = None  # per recording, the model force at the last point simulated
        self.memo = memo
        if not self.inside(start):
            raise InputError("the start makes the damper force fall with velocity (dynamic-Hedstrom loss too large): "
                             "the inverse damper function is not unique", key="start")
        self.start_residual = self.residual(start)

    def restricted(self, parameters, kept):
        """This objective over ``parameters``, whose varying members are this one's at positions ``kept``.

        What a scan chose holds the others (:func:`hybridsim.fitting.parameters.held_to_form`): the
        finite-difference steps, the start's residual (the wall's reference), the evaluation counts and
        the memo carry over, so a fit's steps and counts do not depend on whether its scan held anything.
        """
        restricted = copy.copy(self)
        restricted.parameters = parameters
        restricted.steps = self.steps[kept]
        if len(kept) < self.steps.size:  # the last point's key is a longer vector's
            restricted._last = (None, None, None)
            restricted._point_forces = None
        return restricted

    def model(self, vector):
        """``(damper, effects)`` at ``vector`` (optimiser units)."""
        return model_of(self.parameters.with_vector(vector), self.damper)

    def inside(self, vector):
        """Whether the model at ``vector`` has a strictly increasing valve function (a unique inverse)."""
        damper, effects = self.model(vector)
        applied = assemble(effects, damper, self.context).damper
        return damper_function_is_increasing(applied, self.control_peak)

    def residual(self, vector):
        """Weighted residual at ``vector``, shape (n_used_samples,)."""
        return self.evaluate(vector, with_jacobian=False)[0]

    def jacobian(self, vector):
        """Its Jacobian, shape (n_used_samples, n_varying) (None at a point beyond the wall)."""
        return self.evaluate(vector, with_jacobian=True)[1]

    def last_evaluation(self, vector):
        """``(residual, jacobian)`` if the last point simulated is ``vector`` with its Jacobian, else None."""
        key, residual, jacobian = self._last
        return (residual, jacobian) if key == vector.tobytes() and jacobian is not None else None

    def evaluate(self, vector, *, with_jacobian):
        """``(residual, jacobian or None)`` at ``vector``; the last point simulated is remembered."""
        key = vector.tobytes()
        if key == self._last[0] and (not with_jacobian or self._last[2] is not None):
            return self._last[1], self._last[2]
        remembered = self.memo.get(key) if self.memo is not None else None
        if remembered is not None and (not with_jacobian or remembered[1] is not None):
            self._last = (key, *remembered)
            self._point_forces = None  # not kept in the memo: a Jacobian asked for next simulates the point again
            return remembered
        if not self.inside(vector):
            return WALL_FACTOR * self.start_residual, None
        # a Jacobian asked for at the point just simulated for its residual (the optimiser's way after an
        # accepted step) simulates only the shifted points
        known = self._point_forces if key == self._last[0] else None
        models = [] if known is not None else [self.model(vector)]
        signs = []
        if with_jacobian:
            for j in range(vector.size):
                sign, shifted = self._difference_point(vector, j)
                signs.append(sign)
                models.append(self.model(shifted))
        residual_parts, jacobian_parts, point_forces = [], [], []
        for index, (p, weight) in enumerate(zip(self.fit_set, self.weights)):
            forces = list(p.simulate_forces(models, threads=self.threads, context=self.context))
            if known is not None:
                forces.insert(0, known[index])
            point_forces.append(forces[0])
            part = (forces[0][p.mask] - p.measured_N) * weight
            residual_parts.append(centred(part, self.force_offsets))
            if with_jacobian:
                columns = np.column_stack([(forces[j + 1][p.mask] - forces[0][p.mask]) * weight / (signs[j] * self.steps[j] or 1.0)
                                           for j in range(vector.size)])
                jacobian_parts.append(centred(columns, self.force_offsets))
        self.nfev += 1
        self.residual_evaluations += 0 if with_jacobian else 1
        residual = np.concatenate(residual_parts)
        jacobian = np.vstack(jacobian_parts) if with_jacobian else None
        self._last = (key, residual, jacobian)
        self._point_forces = point_forces
        if self.memo is not None:
            self.memo[key] = (residual, jacobian)
        if hasattr(self.progress, "update"):  # a bar (hybridsim.progress.Progress) of max_nfev residuals
            # the optimiser's max_nfev counts residual evaluations; a Jacobian only moves the note
            self.progress.update(0 if with_jacobian else 1, status=f"cost {0.5 * residual @ residual:.6g}")
        elif self.progress and not with_jacobian:
            # a Jacobian's base point is the last residual's: the same cost, so no line of its own
            text = f"fit: evaluation {self.residual_evaluations}, cost {0.5 * residual @ residual:.6g}"
            if is_terminal(sys.stderr):
                print(f"\r{text}   ", end="", file=sys.stderr, flush=True)  # rewritten in place
            else:
                print(text, file=sys.stderr, flush=True)  # a log: one line each
        return residual, jacobian

    def _difference_point(self, vector, j):
        """``(sign, point)`` of column ``j``'s difference: forward, else backward, else none (sign 0).

        One-sided differences step away from the wall when the forward point is beyond it; a
        zero column (no information) if both are, so the wall is never simulated.
        """
        shifted = vector.copy()
        for sign in (1.0, -1.0, 0.0):
            shifted[j] = vector[j] + sign * self.steps[j]
            if sign == 0.0 or self.inside(shifted):
                break
        return sign, shifted
