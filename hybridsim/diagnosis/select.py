"""Test and select: refit the best-ranked candidates, accept on decisive evidence, drop what became redundant.

A candidate is accepted only if the information criterion improves decisively
-- BIC on the *effective* sample size, since residuals of smoothed or coloured
data are correlated -- **and** the cross-validated error that every recording
feeds falls beyond chance under a coloured-noise model of the residual
(:mod:`hybridsim.diagnosis.crossval`: blocked K-fold over recordings and a
forecast in time).  Greedy forward rounds, each candidate judged with the
effects already accepted in the model, then a backward step that drops an effect once
the BIC prefers the model without it or its CV gain is no longer beyond chance (stricter
to enter than to stay: :func:`still_earns_its_place`; docs/design.md, diagnosis, step 4).  An effect that passed a round but lost it to another is
tested again in the next round, with the winner in the model, and must then keep
a share of its gain: a proxy for the winner loses nearly all of it.  The hold-out error is still computed and reported; it no
longer decides.

**Early stop** (:class:`EarlyStop`).  A candidate's fit is ended as soon as even an
optimistic bound of its final cost (ten times the fall its local linear model predicts, more for a
fit that has already outrun such predictions) says the BIC gain cannot be decisive (rejected
without its cross-validation), or once it has settled with a decisive BIC gain (its
CV judged there: a CV gain below zero rejects it, anything else refits it in full).
A candidate rejected early is reported with ``"stopped_early": true`` and its
``"stop_reason"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridsim.diagnosis.crossval import compare, cross_validate, recording_folds
from hybridsim.diagnosis.progress import advance, holdout_text, say
from hybridsim.effects import EffectContext
from hybridsim.fitting.calibration import fit_recordings

#: Decisive evidence (Kass and Raftery): an effective-sample BIC lower by at least this.
DECISIVE_DELTA_BIC = 10.0
#: Candidates refitted per round.
SHORTLIST = 3
#: The early stop's optimism: the fall of the cost still to come is taken as this many times the fall the
#: iterate's Gauss-Newton model predicts (over all free columns, within the bounds), times how far the fit has
#: already outrun its earlier iterates' predictions where it has, see :class:`EarlyStop`.
STOP_SAFETY = 10.0
#: The early stop trusts the local model only where it predicted the fit's last step: a step that fell more than
#: this many times the fall its Gauss-Newton model predicted for it (1 for a linear model) says the model is
#: pessimistic there, and the fit is not stopped at that iterate (see :class:`EarlyStop`).
STOP_STEP_TRUST = 1.1
#: Falls of the cost smaller than this share of it are the finite-difference model's rounding: no evidence.
STOP_ROUNDING = 1e-6
#: A candidate's fit has settled when even that optimistic fall would lower its BIC by less than this.
SETTLED_DELTA_BIC = 1.0
#: A settled fit whose CV gain is below this (worse on unseen data than the current model) is rejected there.
SETTLED_CV_GAIN = 0.0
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
    """Relative fall of the hold-out NRMSE from ``reference`` to ``fit`` (0 when the reference's is 0; NaN,
    ``null`` in JSON, when nothing is held out).  Reported only: the acceptance rule does not read it."""
    if not math.isfinite(reference.nrmse_holdout):
        return math.nan
    return 1.0 - fit.nrmse_holdout / reference.nrmse_holdout if reference.nrmse_holdout > 0 else 0.0


def decisive(delta_bic, cv_test):
    """The acceptance rule: a decisive effective-sample BIC gain **and** a CV gain beyond chance.

    ``cv_test`` is :func:`hybridsim.diagnosis.crossval.compare`'s answer.
    """
    return bool(delta_bic < -DECISIVE_DELTA_BIC and cv_test["cv_passed"])


def still_earns_its_place(delta_bic, cv_test):
    """The backward step's rule: an accepted effect stays while the BIC still prefers it and its CV gain is beyond chance.

    Stricter to enter than to stay, as stepwise selection's p-to-enter below p-to-remove: entry asks a
    decisive BIC gain (:func:`decisive`), staying only that the BIC is lower with the effect
    (``delta_bic < 0``).  Asked to be decisive again, a pre-yield flow on the measured MR set was
    dropped beside three discovered terms at dBIC -2.8 while its CV gain was +28 % at 13.7 sigma and
    the hold-out 0.100 against 0.122 without it.  Every drop in the proof runs of rounds 22-23 had
    a BIC that preferred the model without the effect, or a CV gain that failed: unchanged.
    """
    return bool(delta_bic < 0.0 and cv_test["cv_passed"])


def linear_least_cost(residual, jacobian, step_bounds):
    """The least cost ``|r + J s|^2`` of the Gauss-Newton model over steps ``s`` the bounds allow.

    ``step_bounds = (lowest, highest)``, each shape (n_varying,).  Solved on the QR-reduced
    ``p x p`` problem: the part of ``r`` outside the columns of ``J`` is a floor no step reaches.
    """
    from scipy.optimize import lsq_linear

    q, r_factor = np.linalg.qr(jacobian)
    projected = q.T @ residual
    floor = max(float(residual @ residual - projected @ projected), 0.0)
    lowest, highest = step_bounds
    # the optimiser keeps its iterates strictly inside the bounds; a zero-width side is widened a hair
    lowest, highest = np.minimum(lowest, -1e-300), np.maximum(highest, 1e-300)
    step = lsq_linear(r_factor, -projected, bounds=(lowest, highest), method="bvls").x
    reduced = projected + r_factor @ step
    return floor + float(reduced @ reduced)


class EarlyStop:
    """The early stop of a candidate's fit that extends ``current``: ``stop(residual, jacobian, step_bounds)``.

    At an iterate of cost ``S`` (sum of squared weighted residuals) the Gauss-Newton model over all
    free columns predicts the least cost ``S_lin`` within the bounds (:func:`linear_least_cost`).  The
    bound taken is more optimistic, ``S_opt = S - q (S - S_lin)``: the cost still to fall is taken
    as ``q`` times what the local model predicts, with the optimism ``q = safety x max(1, outrun)``.
    ``outrun`` is the fit's own record of how far its local models have underestimated it: the
    largest ``(S_i - S) / (S_i - S_lin,i)`` over the earlier iterates ``i`` of this fit, the fall
    since iterate ``i`` over the fall its Gauss-Newton model predicted there (counted where that fall
    lowers the BIC by at least :data:`SETTLED_DELTA_BIC`: smaller ones are rounding near convergence).
    For a linear model it is at most 1 (no fit falls below the least cost within the bounds, the
    same from every iterate), so the rule is then the plain ``safety``-fold one; a fit that has
    outrun its predictions ``k``-fold is given ``k`` times the optimism, since its present prediction
    may be as wrong.  BIC gains are on the current model's ``n_eff`` (as :func:`effective_bic`).  The
    fit stops, and :attr:`reason` says why, when

    * ``"cannot pass"``: the BIC gain at ``S_opt`` would not be decisive.  The full fit's cost only
      falls from ``S``, and by less than ``S - S_opt`` unless the fit beats its own Gauss-Newton
      prediction ``q``-fold, so it would fail the BIC part of :func:`decisive`: rejected without
      the cross-validation.
    * ``"settled"`` (with ``settle``): the BIC gain is decisive already, and going on to ``S_opt``
      would lower the BIC by less than :data:`SETTLED_DELTA_BIC` -- the fit is all but converged, and
      the CV (whose fold fits are themselves Gauss-Newton steps from the fit) can be judged here.

    Never stops when ``S_opt <= 0`` or ``outrun`` is infinite, nor at an iterate whose step from the
    last one fell more than :data:`STOP_STEP_TRUST` times the fall the last iterate's Gauss-Newton
    model predicted for that step (``|r|^2 - |r + J s|^2``, the step ``s`` read off the two step
    bounds): there the local model is seen to be pessimistic, as in a curved valley whose floor
    recedes at every step, where no multiple of the local prediction bounds the fall to come.  A
    linear model predicts its steps exactly, so there neither guard acts.  Falls below
    :data:`STOP_ROUNDING` of the cost are no evidence.  One rule watches one fit (it keeps that fit's
    iterates).
    """

    def __init__(self, current, n_eff, *, safety=STOP_SAFETY, settle=True):
        self.current, self.n_eff, self.safety, self.settle = current, n_eff, safety, settle
        self.reason = None
        #: ``(S_i, S_i - S_lin,i)`` of the iterates seen so far.
        self.iterates = []
        #: The largest fall over predicted fall seen so far (``outrun`` above; 0 before a second iterate).
        self.outrun = 0.0
        #: The last step's fall over the fall predicted for it (NaN before a step, or where it is no evidence).
        self.step_outrun = math.nan
        self._last = None  # (residual, jacobian, lowest, highest) of the last iterate

    def delta_bic(self, cost, n_varying):
        """The effective-sample BIC change from the current model to a fit of ``cost`` and ``n_varying`` parameters."""
        return (self.n_eff * math.log(cost / self.current.ssr)
                + (n_varying - self.current.n_varying) * math.log(self.n_eff))

    @property
    def optimism(self):
        """``q``: the multiple of the predicted fall taken as still to come."""
        return self.safety * max(1.0, self.outrun)

    def __call__(self, residual, jacobian, step_bounds):
        cost = float(residual @ residual)
        predicted = cost - linear_least_cost(residual, jacobian, step_bounds)
        for earlier, earlier_predicted in self.iterates:
            # a fall too small to move the BIC by SETTLED_DELTA_BIC is no evidence either way (near convergence
            # a finite-difference model's predicted and actual falls are both rounding)
            if self.n_eff * math.log(earlier / cost) >= SETTLED_DELTA_BIC:
                fall = earlier - cost
                # a fall that matters where none was predicted: the local model was no guide at all there
                self.outrun = max(self.outrun, fall / earlier_predicted if earlier_predicted > 0.0 else math.inf)
        self.step_outrun = self._step_outrun(cost, step_bounds)
        self.iterates.append((cost, predicted))
        self._last = (residual, jacobian, *step_bounds)
        if math.isinf(self.outrun) or self.step_outrun > STOP_STEP_TRUST:
            return False
        optimistic = cost - self.optimism * predicted
        if optimistic <= 0.0:
            return False
        best = self.delta_bic(optimistic, jacobian.shape[1])
        if best >= -DECISIVE_DELTA_BIC:
            self.reason = "cannot pass"
        elif self.settle and self.delta_bic(cost, jacobian.shape[1]) - best < SETTLED_DELTA_BIC:
            self.reason = "settled"
        return self.reason is not None

    def _step_outrun(self, cost, step_bounds):
        """The fall from the last iterate to this one over the fall its Gauss-Newton model predicted for the step."""
        if self._last is None:
            return math.nan
        residual, jacobian, lowest, highest = self._last
        earlier = float(residual @ residual)
        fall = earlier - cost
        if fall < STOP_ROUNDING * earlier:
            return math.nan
        # the bounds are fixed, so the steps they allow moved by minus the step (either side, where finite)
        step = np.where(np.isfinite(lowest), lowest - step_bounds[0], highest - step_bounds[1])
        if not np.all(np.isfinite(step)):
            return math.nan
        reduced = residual + jacobian @ step
        predicted = earlier - float(reduced @ reduced)
        return fall / predicted if predicted > 0.0 else math.inf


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

    def __call__(self, effects, start, *, stop=None, memo=None):
        return fit_recordings(self.prepared, self.config, start=start, effects=effects, holdout=self.holdout,
                              stop=stop, memo=memo)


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
        #: The model the effect accepted last joined, as it was then: ``(name, the other effects'
        #: names, fit, cross-validation)``, or None.  The backward step takes it instead of a refit.
        self.before_last = None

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
        for candidate in self.candidates:  # in the order tried: a later, failed retest ends its pending
            name = candidate["name"]
            if candidate.get("passed") and name not in self.accepted:
                passed[name] = candidate["cv_gain"]
            else:
                passed.pop(name, None)
        return sorted(passed, key=lambda name: -passed[name])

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
            say(self.progress, f"round {round_number}: refitting with {name} (all parameters free)")
            fit, cv, test, entry = self._try(name, score, round_number)
            advance(self.progress)
            self.candidates.append(entry)
            if entry["passed"] and (best is None or test["cv_gain"] > best[1]):
                best = (name, test["cv_gain"], fit, len(self.candidates) - 1, cv)
        if best is None:
            return False
        name, _, fit, index, cross_validation = best
        self.candidates[index]["accepted"] = True
        self.accept(name, fit, cross_validation)
        say(self.progress, f"accepted {name}")
        return True

    def accept(self, name, fit, cross_validation):
        """Move on to ``fit`` (the current model with ``name`` added), remembering the model it joined."""
        self.before_last = (name, frozenset(self.accepted), self.current, self.current_cv)
        self.current, self.current_cv = fit, cross_validation
        self.current_bic, self.n_eff, _ = effective_bic(fit, self.prepared)
        self.accepted[name] = dict(fit.effects[name])

    def _try(self, name, score, round_number):
        """Fit and judge one candidate, stopping early where :class:`EarlyStop` allows.

        A fit stopped because it cannot pass is rejected without its CV; a settled fit whose CV gain
        is below :data:`SETTLED_CV_GAIN` is rejected there; any other settled fit is fitted again in
        full (its result is then exactly the unstopped fit's, its first iterations replayed from the
        stopped fit's evaluations) and judged on that.

        Returns
        -------
        fit, cross_validation, test, entry
            ``cross_validation`` and ``test`` are None for a candidate rejected without its CV.
        """
        effects = {**self.accepted, name: {}}
        rule = EarlyStop(self.current, self.n_eff)
        memo = {}  # the full fit's first iterations are the stopped fit's: replayed, not simulated again
        fit = self.refit(effects, self.current.damper, stop=rule, memo=memo)
        cv = test = None
        if rule.reason != "cannot pass":
            cv = self.cross_validate(fit)
            test = compare(self.current_cv, cv, name)
            if rule.reason == "settled" and test["cv_gain"] >= SETTLED_CV_GAIN:
                fit = self.refit(effects, self.current.damper, memo=memo)
                cv = self.cross_validate(fit)
                test = compare(self.current_cv, cv, name)
        stopped = fit.stopped_early
        bic, n_eff, rho = effective_bic(fit, self.prepared, n_eff=self.n_eff)
        delta = bic - self.current_bic
        gain = holdout_gain(fit, self.current)
        kept = self.kept_share(name, test["cv_gain"]) if test else None
        passed = not stopped and decisive(delta, test) and (kept is None or kept >= MIN_KEPT_SHARE)
        entry = {"name": name, "round": round_number, "score": score, "params": dict(fit.effects[name]),
                 "stderr": dict(fit.effect_stderr.get(name, {})), "nrmse_fit": fit.nrmse_fit,
                 "nrmse_holdout": fit.nrmse_holdout, "delta_bic": delta, "effective_samples": n_eff,
                 "residual_correlation": rho, "holdout_gain": gain, **(test or {}), "accepted": False,
                 "passed": passed, "stopped_early": stopped, "cv_gain_kept_share": kept}
        if stopped:
            entry["stop_reason"] = ("its BIC gain cannot become decisive" if rule.reason == "cannot pass" else
                                    "settled with a CV gain below zero")
        verdict = (f"stopped early after {fit.nfev} evaluations ({entry['stop_reason']}; optimism "
                   f"{rule.optimism:.0f}x the predicted fall) -> rejected" if stopped else
                   f"-> {'passes' if passed else 'rejected'}")
        say(self.progress, f"  {name}: NRMSE fit {fit.nrmse_fit:.4f}, {holdout_text(fit.nrmse_holdout, gain)}, "
                           f"effective-sample dBIC {delta:.1f}, " + (_cv_text(test) + " " if test else "")
                           + ("" if kept is None else f"({kept:.0%} of its earlier CV gain kept) ") + verdict)
        return fit, cv, test, entry

    def backward(self):
        """Drop an accepted effect the others make redundant.

        A first effect can be accepted as a proxy for the true one (a thermal drift's
        falling damping also looks like a loss of yield at speed); once the true one
        has joined, the proxy no longer earns its place.  Each effect, first accepted
        first, must still earn it against the model without it (:func:`still_earns_its_place`:
        the BIC lower with it, and its CV gain beyond chance).

        The model without the effect accepted last is the one it joined (:attr:`before_last`)
        while nothing has been dropped: that model is taken as it was, not refitted.  The
        comparison is then the one that accepted the effect (the same fits, ``n_eff`` and CV), and
        the rule to stay is weaker than the rule to enter, so the effect stays; a refit from the
        current base would only have found that model again (on the measured MR set: dBIC -424.7
        against -424.8 when accepted, -97.9 against -97.8; 73 s and 126 s of refits).
        """
        dropped = False
        for name in list(self.accepted):
            if len(self.accepted) < 2:
                break
            others = {k: v for k, v in self.accepted.items() if k != name}
            joined = self.before_last
            if not dropped and joined is not None and joined[0] == name and joined[1] == frozenset(others):
                say(self.progress, f"backward step: without {name} ({', '.join(others)} kept): the model it joined")
                reduced, reduced_cv = joined[2], joined[3]
            else:
                say(self.progress, f"backward step: refitting without {name} ({', '.join(others)} kept)")
                reduced = self.refit(others, self.current.damper)
                reduced_cv = self.cross_validate(reduced)
            advance(self.progress)
            reduced_bic, n_eff, _ = effective_bic(reduced, self.prepared)
            full_bic, _, _ = effective_bic(self.current, self.prepared, n_eff=n_eff)
            delta = full_bic - reduced_bic
            gain = holdout_gain(self.current, reduced)
            test = compare(reduced_cv, self.current_cv, name)
            keep = still_earns_its_place(delta, test)
            say(self.progress, f"  with {name} against without: dBIC {delta:.1f}, hold-out {gain:+.1%}, "
                               f"{_cv_text(test)} -> {'kept' if keep else 'dropped'}")
            if not keep:
                self._drop(name, f"redundant once {', '.join(others)} joined (dBIC {delta:.1f}, "
                                 f"CV gain {test['cv_relative_gain']:+.1%}, hold-out {gain:+.1%})")
                self.current, self.current_cv = reduced, reduced_cv
                self.current_bic, self.n_eff, _ = effective_bic(reduced, self.prepared)
                self.accepted = {k: dict(reduced.effects[k]) for k in others}
                self.before_last = None
                dropped = True

    def _drop(self, name, reason):
        """Mark effect ``name``'s accepted candidate entry as dropped, for ``reason``."""
        for candidate in self.candidates:
            if candidate["name"] == name and candidate["accepted"]:
                candidate["accepted"] = False
                candidate["dropped"] = reason
