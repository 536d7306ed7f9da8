"""The bounded least-squares driver (SciPy ``trf``) and the standard errors from its Jacobian."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Tolerances of the trust-region reflective method (relative change of cost, step and gradient).
TOLERANCE = 1e-8
#: A Jacobian column this small against the largest is a parameter the model does not feel (no standard error).
UNFELT_COLUMN = 1e-12


def felt_columns(norms):
    """Which Jacobian columns, of 2-norms ``norms`` (shape (p,)), the model feels (bool, shape (p,)).

    A column below :data:`UNFELT_COLUMN` of the largest is a parameter the model does not feel: a
    Stribeck speed with no breakaway excess, whose column is rounding.
    """
    norms = np.asarray(norms, dtype=float)
    return norms > UNFELT_COLUMN * max(float(norms.max(initial=0.0)), 1e-300)


@dataclass(frozen=True)
class Solution:
    """Where the optimiser stopped.

    Attributes
    ----------
    vector : ndarray, shape (n_varying,)
        Optimiser units.
    residual : ndarray, shape (n_used_samples,)
    jacobian : ndarray, shape (n_used_samples, n_varying)
    nfev : int
        Residual evaluations the optimiser asked for.
    stopped_early : bool
        The ``stop`` rule of :func:`solve` ended the fit before the optimiser converged.
    """

    vector: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray
    nfev: int
    stopped_early: bool = False

    @property
    def ssr(self):
        """Sum of squared (weighted) residuals."""
        return float(self.residual @ self.residual)

    def stderr(self, n_parameters):
        """Standard errors of the vector (optimiser units) from ``(J^T J)^-1 SSR / (N - p)``.

        ``n_parameters`` counts every fitted parameter, the eliminated load-cell offsets included.
        NaN for a parameter the model does not feel at the solution (its Jacobian column is zero:
        a Stribeck speed with no breakaway excess), the others from the rest of the columns; all
        NaN where the rest of ``J^T J`` is singular.
        """
        dof = max(self.residual.size - n_parameters, 1)
        errors = np.full(self.vector.size, np.nan)
        if not np.all(np.isfinite(self.jacobian)):
            return errors  # a failed evaluation, not parameters the model does not feel
        felt = felt_columns(np.linalg.norm(self.jacobian, axis=0))
        columns = self.jacobian[:, felt]
        try:
            covariance = np.linalg.inv(columns.T @ columns) * self.ssr / dof
        except np.linalg.LinAlgError:
            return errors
        errors[felt] = np.sqrt(np.clip(np.diag(covariance), 0, None))
        return errors


def solve(objective, start, bounds, *, max_nfev, stop=None):
    """Minimise ``|objective.residual|^2`` from ``start`` within ``bounds`` (trf, Jacobian scaling).

    Parameters
    ----------
    objective : Objective
    start : ndarray, shape (n_varying,)
    bounds : tuple of ndarray
        ``(lower, upper)``, optimiser units.
    max_nfev : int
    stop : callable, optional
        ``stop(residual, jacobian, step_bounds) -> bool``, asked at the start and after every
        iteration of the optimiser with the iterate's residual, shape (n_used_samples,), Jacobian,
        shape (n_used_samples, n_varying), and the steps the bounds allow from it, ``(lowest,
        highest)`` (each shape (n_varying,)); true ends the fit there.  It costs no evaluation (the
        optimiser needs the start's Jacobian first, and computes one at every accepted iterate; an
        iterate without one, after a rejected last step, is not asked about).  Without it the fit is
        unchanged.

    Returns
    -------
    Solution
        With the residual and Jacobian at the solution.
    """
    from scipy.optimize import least_squares

    lower, upper = bounds
    stopped = []

    def stopping(vector):
        evaluated = objective.last_evaluation(vector)
        if evaluated is not None and stop(*evaluated, (lower - vector, upper - vector)):
            stopped.append(True)
        return bool(stopped)

    def callback(vector):
        # trf asks for the Jacobian at every accepted iterate, so the objective still holds it here
        if stopping(vector):
            raise StopIteration  # scipy's way to end the fit from a callback (its return value is ignored)

    if stop is not None:
        objective.evaluate(start, with_jacobian=True)  # the optimiser's first two calls, remembered for it
        if stopping(start):
            residual, jacobian = objective.last_evaluation(start)
            return Solution(vector=start.copy(), residual=residual, jacobian=jacobian, nfev=1, stopped_early=True)
    found = least_squares(objective.residual, start, jac=objective.jacobian, bounds=bounds, method="trf",
                          x_scale="jac", max_nfev=max_nfev, xtol=TOLERANCE, ftol=TOLERANCE, gtol=TOLERANCE,
                          **({} if stop is None else {"callback": callback}))
    residual, jacobian = objective.evaluate(found.x, with_jacobian=True)
    return Solution(vector=found.x, residual=residual, jacobian=jacobian, nfev=int(found.nfev),
                    stopped_early=bool(stopped))
