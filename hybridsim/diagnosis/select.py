"""Test and select: refit the best-ranked candidates, accept on decisive evidence, drop what became redundant.

A candidate is accepted only if the information criterion improves decisively
-- BIC on the *effective* sample size, since residuals of smoothed or coloured
data are correlated -- **and** the cross-validated error that every recording
feeds falls beyond chance under a coloured-noise model of the residual
(:mod:`hybridsim.diagnosis.crossval`: blocked K-fold over recordings and a
forecast in time).  Greedy forward rounds, each candidate judged with the
effects already accepted in the model, then a backward step (docs/design.md,
diagnosis, step 4).  An effect that passed a round but lost it to another is
tested again in the next round, with the winner in the model, and must then keep
a share of its gain: a proxy for the winner loses nearly all of it.  The hold-out error is still computed and reported; it no
longer decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridsim.diagnosis.crossval import compare, cross_validate, recording_folds
from hybridsim.diagnosis.progress import advance, say
from hybridsim.effects import EffectContext
from hybridsim.fitting.calibration import fit_recordings

#: Decisive evidence (Kass and Raftery): an effective-sample BIC lower by at least this.
DECISIVE_DELTA_BIC = 10.0
#: Candidates refitted per round.
SHORTLIST = 3
#: An effect tested again after another joined must keep at least this share of the CV gain it had before
#: (:meth:`Selection.kept_share`): a second effect with a signature of its own keeps most of it, a proxy for
#: the effect that joined keeps only that effect's form mismatch.
MIN_KEPT_SHARE = 0.25


def effective_bic(fit, prepared, *, n_eff=None):
    """BIC on the effective sample size: ``N_eff ln(SSR/N) + p ln N_eff``.

    ``N_eff = N (1 - rho) / (1 + rho)`` with ``rho`` the lag-1 autocorrelation of
    the fit residual (an AR(1) view of its correlation).  Models compared with
    each other must share one ``n_eff`` (pass the current model's).

    Returns
    -------
    bic, n_eff, rho : float
    """
    rho_values, weights = [], []
    for p in prepared:
        if p.name in fit.holdout:
            continue
        r = p.residual_N(fit.forces[p.name])
        r = r - r.mean()
        rho_values.append(float(np.sum(r[1:] * r[:-1]) / np.sum(r * r)))
        weights.append(r.size)
    rho = float(np.clip(np.average(rho_values, weights=weights), 0.0, 0.999))
    n = fit.n_samples
    if n_eff is None:
        n_eff = max(n * (1.0 - rho) / (1.0 + rho), len(fit.free) + 2.0)
    return n_eff * math.log(fit.ssr / n) + fit.n_varying * math.log(n_eff), n_eff, rho


def holdout_gain(fit, reference):
    """Relative fall of the hold-out NRMSE from ``reference`` to ``fit`` (0 when the reference's is 0)."""
    return 1.0 - fit.nrmse_holdout / reference.nrmse_holdout if reference.nrmse_holdout > 0 else 0.0


def decisive(delta_bic, cv_test):
    """The acceptance rule: a decisive effective-sample BIC gain **and** a CV gain beyond chance.

    ``cv_test`` is :func:`hybridsim.diagnosis.crossval.compare`'s answer.
    """
    return bool(delta_bic < -DECISIVE_DELTA_BIC and cv_test["cv_passed"])


def _cv_text(test):
    """One progress line's CV part."""
    return (f"CV NRMSE {test['nrmse_cv']:.4f} (K-fold {test['nrmse_cv_kfold']:.4f}, forecast "
            f"{test['nrmse_cv_forecast']:.4f}), CV gain {test['cv_gain'] / max(test['cv_sigma'], 1e-300):.1f} sigma "
            f"({test['cv_relative_gain']:+.1%})")


@dataclass(frozen=True)
class Refit:
    """Refits of one prepared set against one config and hold-out, each started from a given base model."""

    prepared: list
    config: object
    holdout: list

    def __call__(self, effects, start):
        return fit_recordings(self.prepared, self.config, start=start, effects=effects, holdout=self.holdout)


class Selection:
    """The state of the search: the current model, the accepted effects, every candidate tried.

    Parameters
    ----------
    refit : Refit
    baseline : FitResult
        The recalibrated seed model: where the search starts.
    progress : bool or Progress
        As :func:`hybridsim.diagnosis.progress.say` takes it.
    """

    def __init__(self, refit, baseline, *, progress=False):
        self.refit = refit
        self.prepared = refit.prepared
        self.progress = progress
        self.current = baseline
        self.current_bic, self.n_eff, _ = effective_bic(baseline, self.prepared)
        self.context = EffectContext.of(refit.config)
        self.folds = recording_folds(self.prepared)
        self.current_cv = self.cross_validate(baseline)
        self.baseline_cv = self.current_cv.summary()
        self.accepted = {}
        self.candidates = []
        self.tried = set()

    def cross_validate(self, fit):
        """The fit's :class:`hybridsim.diagnosis.crossval.CrossValidation` on this selection's folds."""
        return cross_validate(fit, self.prepared, context=self.context, folds=self.folds)

    @property
    def pending(self):
        """Effects that passed the rule in an earlier round but lost it to another, best CV gain first.

        The round's winner may be a proxy for them or they for it: each is tested again with the
        winner in the model, and a true second effect is not left out because it was ranked beside
        the first (its place would otherwise go to whatever mops up its residual).
        """
        passed = {}
        for candidate in self.candidates:  # in the order tried: a later, failed retest settles an effect
            name = candidate["name"]
            if candidate.get("passed") and name not in self.accepted:
                passed[name] = candidate["cv_gain"]
            else:
                passed.pop(name, None)
        return sorted(passed, key=lambda name: -passed[name])

    @property
    def settled(self):
        """Effects tried and not :attr:`pending`: the ranking of a later round leaves them out."""
        return self.tried - set(self.pending)

    def kept_share(self, name, cv_gain):
        """``cv_gain`` over the CV gain ``name`` earned when it passed in an earlier round; None if it never did.

        Both are falls of the same normalised CV error, so they compare across rounds.  Near 1 (or
        above) when ``name``'s signature is its own; near 0 when what it explained before was the
        effect accepted since (it then only mops up that effect's form mismatch).
        """
        earlier = [c["cv_gain"] for c in self.candidates if c["name"] == name and c.get("passed")]
        return cv_gain / max(earlier) if earlier else None

    def shortlist_of(self, ranking, shortlist=SHORTLIST):
        """The round's refits: the :attr:`pending` effects first, then the best-ranked others, ``shortlist`` in all."""
        scores = dict(ranking)
        names = [name for name in self.pending if name in scores]
        names += [name for name, _ in ranking if name not in names]
        return [(name, scores[name]) for name in names[:shortlist]]

    def forward(self, ranking, round_number, *, shortlist=SHORTLIST):
        """Refit the shortlist with all parameters free; accept the passing one of largest CV gain.

        An effect tested again (it passed in an earlier round and lost it) passes only if it also
        keeps :data:`MIN_KEPT_SHARE` of its earlier CV gain (:meth:`kept_share`).

        Returns
        -------
        bool
            Whether an effect was accepted (the next round compares against it).
        """
        best = None
        for name, score in self.shortlist_of(ranking, shortlist):
            self.tried.add(name)
            say(self.progress, f"round {round_number}: refitting with {name} (all parameters free)")
            fit = self.refit({**self.accepted, name: {}}, self.current.damper)
            advance(self.progress)
            bic, n_eff, rho = effective_bic(fit, self.prepared, n_eff=self.n_eff)
            delta = bic - self.current_bic
            gain = holdout_gain(fit, self.current)
            cv = self.cross_validate(fit)
            test = compare(self.current_cv, cv, name)
            kept = self.kept_share(name, test["cv_gain"])
            passed = decisive(delta, test) and (kept is None or kept >= MIN_KEPT_SHARE)
            self.candidates.append({"name": name, "round": round_number, "score": score, "params": dict(fit.effects[name]),
                                    "stderr": dict(fit.effect_stderr.get(name, {})), "nrmse_fit": fit.nrmse_fit,
                                    "nrmse_holdout": fit.nrmse_holdout, "delta_bic": delta, "effective_samples": n_eff,
                                    "residual_correlation": rho, "holdout_gain": gain, **test, "accepted": False,
                                    "passed": passed, "cv_gain_kept_share": kept})
            say(self.progress, f"  {name}: NRMSE fit {fit.nrmse_fit:.4f}, hold-out {fit.nrmse_holdout:.4f} "
                               f"({gain:+.1%}), effective-sample dBIC {delta:.1f}, {_cv_text(test)}"
                               + ("" if kept is None else f", {kept:.0%} of its earlier CV gain kept")
                               + f" -> {'passes' if passed else 'rejected'}")
            if passed and (best is None or test["cv_gain"] > best[1]):
                best = (name, test["cv_gain"], fit, len(self.candidates) - 1, cv)
        if best is None:
            return False
        name, _, self.current, index, self.current_cv = best
        self.candidates[index]["accepted"] = True
        self.current_bic, self.n_eff, _ = effective_bic(self.current, self.prepared)
        self.accepted[name] = dict(self.current.effects[name])
        say(self.progress, f"accepted {name}")
        return True

    def backward(self):
        """Drop an accepted effect the others make redundant.

        A first effect can be accepted as a proxy for the true one (a thermal drift's
        falling damping also looks like a loss of yield at speed); once the true one
        has joined, the proxy no longer earns its place.  Each effect, first accepted
        first, must still pass the acceptance test -- the BIC and the CV rule -- against
        the model without it.
        """
        for name in list(self.accepted):
            if len(self.accepted) < 2:
                break
            others = {k: v for k, v in self.accepted.items() if k != name}
            say(self.progress, f"backward step: refitting without {name} ({', '.join(others)} kept)")
            reduced = self.refit(others, self.current.damper)
            advance(self.progress)
            reduced_bic, n_eff, _ = effective_bic(reduced, self.prepared)
            full_bic, _, _ = effective_bic(self.current, self.prepared, n_eff=n_eff)
            delta = full_bic - reduced_bic
            gain = holdout_gain(self.current, reduced)
            reduced_cv = self.cross_validate(reduced)
            test = compare(reduced_cv, self.current_cv, name)
            keep = decisive(delta, test)
            say(self.progress, f"  with {name} against without: dBIC {delta:.1f}, hold-out {gain:+.1%}, "
                               f"{_cv_text(test)} -> {'kept' if keep else 'dropped'}")
            if not keep:
                self._drop(name, f"redundant once {', '.join(others)} joined (dBIC {delta:.1f}, "
                                 f"CV gain {test['cv_relative_gain']:+.1%}, hold-out {gain:+.1%})")
                self.current, self.current_cv = reduced, reduced_cv
                self.accepted = {k: dict(reduced.effects[k]) for k in others}

    def _drop(self, name, reason):
        """Mark effect ``name``'s accepted candidate entry as dropped, for ``reason``."""
        for candidate in self.candidates:
            if candidate["name"] == name and candidate["accepted"]:
                candidate["accepted"] = False
                candidate["dropped"] = reason
