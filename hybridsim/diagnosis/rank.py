"""Hypothesise and rank: a score test of every candidate effect against the current model's residual.

For every catalogue effect not yet in the model, its force sensitivity at zero
size (:mod:`hybridsim.diagnosis.sensitivity`), with the directions of the base
parameters projected out (a refit would absorb them) and, when load-cell
offsets are fitted, each recording's constant too; the score is the fraction of
the residual energy that direction explains (docs/design.md, diagnosis).
"""

from __future__ import annotations

import numpy as np

from hybridsim import effects as registry
from hybridsim.diagnosis.progress import say
from hybridsim.diagnosis.sensitivity import sensitivities
from hybridsim.fitting.objective import centred


def rank(fit, prepared, *, context=None, active=None, progress=False):
    """Candidates by score: the fraction of the residual energy each one's sensitivity explains.

    Parameters
    ----------
    fit : FitResult
        The current model (its hold-out recordings are left out).
    prepared : list of PreparedRecording
    context : EffectContext, optional
    active : dict, optional
        Effects already in the model, ``{name: {parameter: value}}``; every other catalogue
        effect is ranked (one rejected against an earlier model too).

    Returns
    -------
    list of (str, float)
        ``(name, score)``, best first; a score is in [0, 1].
    """
    active = active or {}
    names = [n for n in registry.catalogue_names() if n not in active]
    free = list(fit.free)
    # the per-recording force offsets are fitted too: project the constants out with the base directions
    offsets = bool(fit.force_offsets_N)
    residual_parts, base_parts, candidate_parts = [], [], {n: [] for n in names}
    for p in prepared:
        if p.name in fit.holdout:
            continue
        weight = p.residual_weight
        found = sensitivities(p, fit.damper, effects=names, parameters=free, active=active, context=context)
        residual_parts.append(centred(p.residual_N(found.base_N) * weight, offsets))
        base_parts.append(centred(np.column_stack([found.parameters[name][p.mask] * weight for name in free]), offsets))
        for name in names:
            candidate_parts[name].append(centred(found.effects[name][p.mask] * weight, offsets))
    basis, _ = np.linalg.qr(np.vstack(base_parts))
    residual = np.concatenate(residual_parts)
    residual = residual - basis @ (basis.T @ residual)
    scores = {}
    for name in names:
        direction = np.concatenate(candidate_parts[name])
        direction = direction - basis @ (basis.T @ direction)
        norm = float(direction @ direction)
        scores[name] = float((direction @ residual) ** 2 / (norm * float(residual @ residual))) if norm > 0 else 0.0
    ranking = sorted(scores.items(), key=lambda item: -item[1])
    say(progress, "ranking: " + ", ".join(f"{n} {s:.3f}" for n, s in ranking))
    return ranking
