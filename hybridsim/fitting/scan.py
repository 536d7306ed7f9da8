"""The scan start: parameters whose error is not smooth start from the best of their scan values.

An effect parameter with a :attr:`hybridsim.effects.Parameter.scan` (an effect
too small to see has a flat error, and events that move by whole steps make it
piecewise) is tried at each scan value before the local fit.  With the base
held where the baseline left it, an effect the base partly absorbed looks
smaller than it is (a thermal drift's falling viscosity is offset by a stronger
yield), so the scan values that look best once the base re-tunes to first order
(the residual with the base directions projected out) are also tried with that
re-tuning applied (one Gauss-Newton step of the base).  The start is the
candidate of lowest *actual* cost, never a linear prediction.
"""

from __future__ import annotations

import numpy as np

#: Scan values (those best once the base re-tunes to first order) also tried with the base re-tuned.
SCAN_RETUNED = 3


def scan_start(objective, start, bounds, *, say=None):
    """The start after scanning each scanned parameter in turn (optimiser units).

    Parameters
    ----------
    objective : Objective
        Its parameter set says which parameters are scanned and which belong to the base model.
    start : ndarray, shape (n_varying,)
    bounds : (ndarray, ndarray)
        Lower and upper bounds in optimiser units; a scan value outside is moved onto them.
    say : callable, optional
        Progress reporter, ``say(text)``.

    Returns
    -------
    ndarray, shape (n_varying,)
    """
    parameters = objective.parameters
    base = parameters.indices(base=True)
    scanned = parameters.indices(base=False, scanned=True)
    # the base directions once, at the start: a first-order model of the base re-tuning
    base_jacobian = objective.jacobian(start)[:, base] if scanned and base else None
    for j in scanned:
        start = _best_scan_value(objective, start, j, bounds, base, base_jacobian)
        if say is not None:
            parameter = parameters.varying[j]
            say(f"scan of {parameter.effect}.{parameter.name}: start at {start[j]:.4g}")
    return start


def _partner_indices(varying, j):
    """Positions of parameter ``j``'s scan partners among the varying parameters (empty: scanned alone)."""
    positions = []
    for name in varying[j].scan_partners:
        found = [i for i, p in enumerate(varying) if p.effect == varying[j].effect and p.name == name]
        if not found:
            raise ValueError(f"{varying[j].effect}.{varying[j].name}: scan partner {name!r} does not vary")
        positions.append(found[0])
    return positions


def _best_scan_value(objective, start, j, bounds, base, base_jacobian):
    """``start`` with parameter ``j`` at its best scan value (the base re-tuned where that is better)."""
    lower, upper = bounds
    projector = np.linalg.qr(base_jacobian)[0] if base_jacobian is not None else None
    varying = objective.parameters.varying
    partners = _partner_indices(varying, j)
    candidates = []
    for value in varying[j].scan:
        trial = start.copy()
        if partners:  # a tuple: (this parameter's value, its partners' values...)
            value, *partner_values = value
            for i, partner_value in zip(partners, partner_values, strict=True):
                trial[i] = min(max(partner_value, lower[i]), upper[i])
        trial[j] = min(max(value, lower[j]), upper[j])
        residual = objective.residual(trial)
        predicted = residual - projector @ (projector.T @ residual) if projector is not None else residual
        candidates.append((float(residual @ residual), float(predicted @ predicted), trial, residual))
    best_cost, _, best, _ = min(candidates, key=lambda c: c[0])
    retuned_count = SCAN_RETUNED if base_jacobian is not None else 0
    for _, _, trial, residual in sorted(candidates, key=lambda c: c[1])[:retuned_count]:
        retuned = trial.copy()
        step = np.linalg.lstsq(base_jacobian, -residual, rcond=None)[0]
        retuned[base] = np.clip(trial[base] + step, lower[base], upper[base])
        retuned_residual = objective.residual(retuned)
        cost = float(retuned_residual @ retuned_residual)
        if cost < best_cost:
            best_cost, best = cost, retuned
    return best
