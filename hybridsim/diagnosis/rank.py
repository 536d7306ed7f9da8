"""Hypothesise and rank: a score test of every candidate effect against the current model's residual.

For every catalogue effect not yet in the model, its force sensitivity at zero
size (:mod:`hybridsim.diagnosis.sensitivity`), with the directions of the base
parameters projected out (a refit would absorb them) and, when load-cell
offsets are fitted, each recording's constant too; the score is the fraction of
the residual energy that direction explains (docs/design.md, diagnosis).  An effect
with other forms (:attr:`hybridsim.effects.Effect.ranked_forms`) is scored at each,
and ranks by its best.
"""

from __future__ import annotations

import numpy as np

from hybridsim import effects as registry
from hybridsim.diagnosis.progress import say
from hybridsim.diagnosis.sensitivity import sensitivities
from hybridsim.fitting.objective import centred


def rank(fit, prepared, *, context=None, active=None, progress=False):
    """Candidates by score: the fraction of the residual energy each one's best direction explains (its
    derivative at size 0, or the secant of one of its ranked forms).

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
    # each candidate's directions: its derivative at size 0, then the secant of each of its ranked forms
    residual_parts, base_parts = [], []
    candidate_parts = {n: [[] for _ in range(1 + len(registry.get(n).ranked_forms))] for n in names}
    for p in prepared:
        if p.name in fit.holdout:
            continue
        weight = p.residual_weight
        found = sensitivities(p, fit.damper, effects=names, parameters=free, active=active, context=context, forms=True)
        residual_parts.append(centred(p.residual_N(found.base_N) * weight, offsets))
        base_parts.append(centred(np.column_stack([found.parameters[name][p.mask] * weight for name in free]), offsets))
        for name in names:
            for parts, direction in zip(candidate_parts[name], [found.effects[name], *found.forms.get(name, [])],
                                        strict=True):
                parts.append(centred(direction[p.mask] * weight, offsets))
    basis, _ = np.linalg.qr(np.vstack(base_parts))
    residual = np.concatenate(residual_parts)
    residual = residual - basis @ (basis.T @ residual)
    scores = {name: max(_score(np.concatenate(parts), basis, residual) for parts in candidate_parts[name])
              for name in names}
    ranking = sorted(scores.items(), key=lambda item: -item[1])
    say(progress, "ranking: " + ", ".join(f"{n} {s:.3f}" for n, s in ranking))
    return ranking


def _score(direction, basis, residual):
    """The fraction of ``residual``'s energy (the base directions ``basis`` projected out) ``direction`` explains."""
    direction = direction - basis @ (basis.T @ direction)
    norm = float(direction @ direction)
    return float((direction @ residual) ** 2 / (norm * float(residual @ residual))) if norm > 0 else 0.0
