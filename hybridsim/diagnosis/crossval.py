"""Cross-validation that every recording feeds, and the selection rule judged on it against coloured noise.

Two splits (docs/design.md, diagnosis, step 4):

* **Blocked K-fold over recordings.**  The recordings are dealt into
  :data:`FOLDS` folds across control levels and frequencies; each recording is
  predicted by a fit of the other folds.  A held-out recording's load-cell zero
  is its own mean residual, as in the hold-out.
* **Forecast in time.**  The fit sees the first part of every recording; the
  last :data:`FORECAST_FRACTION` of each is predicted, its load-cell zero
  carried over from the part fitted.  A drift over a run is judged as a
  forecast, and an effect seen in one recording only (a field lag in the one
  field-switching test) is judged on that recording's unseen part.

**Refits, cheaply.**  Each fold's fit is one Gauss-Newton step from the full
fit's parameters (a warm start), with the full fit's force sensitivities
computed once on every recording (``p + 1`` simulations per recording) and
restricted to the fold's rows; the step is kept if it lowers the fold's own
training cost, else the fold keeps the warm start (one batch of ``K + 1``
simulations per recording: the predictions come out of the same runs).  The full fit left every fold one small perturbation away, so
one step is what a refit would move.  A parameter the fold's rows carry almost
no information on (under :data:`MIN_INFORMATION_SHARE` of the whole set's --
a field lag when the only switching test is held out) is not moved.  A
recording whose K-fold fit is so blind to a candidate's own parameters is
judged instead by **blocks in time within the recordings**: the recordings are
cut into :data:`TIME_BLOCKS` blocks, and block ``b`` of every recording is
predicted by a fit of all the rest (a gap of :data:`FORECAST_GAP` either side),
so a field lag seen in the one switching test is learnt from that test's other
switches and judged on the switches it did not see.  Only a recording blind
there too earns nothing and loses nothing: its fit could not have learnt the
effect, and the warm start would otherwise carry the held-out data's value in.
The blocks are fitted only when some K-fold unit is blind (lazily, once per model).

**The rule** (:func:`compare`).  Per validated unit (one recording in the
K-fold, one recording's tail in the forecast) the candidate changes the
prediction by ``d`` and the squared error by ``2 r.d - d.d`` (``r`` the current
model's validation residual), each recording normalised by its own squared
force.  By chance -- ``d`` fitted to noise that the validation samples do not
share -- ``2 r.d`` has variance ``4 d' Sigma d``, with ``Sigma`` the
covariance of an AR(p) model fitted per unit to the validation residual of
the better of the two models, its part on the motion harmonics kept out (a
second effect not yet modelled would otherwise count as noise;
:meth:`hybridsim.diagnosis.noise.NoiseModel.fit_off_harmonics`,
:func:`hybridsim.diagnosis.noise.quadratic_form`): at lag-1 correlation 0.99
that is ~200 times the white-noise figure for a smooth ``d``, the N_eff ~ N/300
of real rigs.  A candidate passes when the mean gain over both splits exceeds
:data:`CV_SIGMAS` such standard deviations **and** :data:`CV_GAIN` of the
current CV error, and neither split gets worse beyond :data:`CV_SIGMAS` of its
own.  A spread-over-folds t-test would not do: a gain confined to one unit of
``n`` never has ``t > 1``, so a lag in the one switching test could never pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hybridsim.diagnosis.noise import NoiseModel, quadratic_form
from hybridsim.fitting.least_squares import felt_columns
from hybridsim.fitting.objective import Objective
from hybridsim.fitting.parameters import model_of, model_parameters

#: Folds of the blocked K-fold over recordings (fewer when the set has fewer recordings).
FOLDS = 5
#: The forecast validates the last this fraction of every recording's used samples.
FORECAST_FRACTION = 0.3
#: Samples between the part fitted and the part forecast, as a fraction of the used samples: the
#: coloured noise at the seam is shared by both, and would make the forecast look better than it is.
FORECAST_GAP = 0.05
#: Blocks in time per recording of the within-recording split that judges a K-fold unit blind to a candidate.
TIME_BLOCKS = 5
#: A fold whose training rows hold less than this share of a parameter's information (sum of squared
#: sensitivities, load-cell offsets projected out) does not move it.
MIN_INFORMATION_SHARE = 0.2
#: The CV gain must exceed this many chance standard deviations (3: one false alarm in ~700 per test
#: under the noise model; a diagnosis runs about six tests).
CV_SIGMAS = 3.0
#: ... and this fraction of the current model's CV error (a gain too small to matter is not physics).
CV_GAIN = 0.02
#: Fractions of each fold's Gauss-Newton step tried beside the warm start itself; the one of lowest training
#: cost is the fold's fit (each fraction costs one simulation of every recording per split).
STEP_FRACTIONS = (1.0,)
#: Marquardt damping of the fold step, relative to the whole set's diagonal (numerical rank only).
STEP_DAMPING = 1e-6
#: A start this close to a bound (relative to the range) is moved inside it (as the calibration does).
BOUND_MARGIN = 1e-12


def recording_folds(prepared, folds=FOLDS):
    """Names per fold: recordings sorted by control level (switching last), frequency and name, dealt in turn.

    Returns
    -------
    list of list of str
    """
    def order(p):
        level = p.control_level
        return (level is None, 0.0 if level is None else abs(level), p.recording.frequency_Hz, p.name)

    count = max(2, min(folds, len(prepared)))
    ordered = sorted(prepared, key=order)
    return [[p.name for p in ordered[k::count]] for k in range(count)]


@dataclass(frozen=True)
class Unit:
    """One validated unit: measured and model force on its samples (N), shape (n,), per effect of the
    model the least share of its parameters' information the unit's fit had, and the motion frequency
    in cycles per sample."""

    measured_N: np.ndarray
    model_N: np.ndarray
    effect_share: dict
    #: Motion frequency over sample rate (0: unknown, then no harmonic is kept out of the noise model).
    cycles_per_sample: float = 0.0

    def blind_to(self, effect):
        """Whether the fit that predicted this unit could not learn ``effect`` (see the module docstring)."""
        return self.effect_share.get(effect, 1.0) < MIN_INFORMATION_SHARE

    @property
    def error(self):
        """Squared error over squared measured force."""
        residual = self.measured_N - self.model_N
        return float(residual @ residual) / float(self.measured_N @ self.measured_N)


@dataclass(frozen=True)
class CrossValidation:
    """A model's CV predictions: one :class:`Unit` per recording and split (``"kfold"``, ``"forecast"``).

    ``fitter`` (the :class:`FoldFitter` that made them) fits the within-recording blocks on demand
    (:meth:`block_units`); None for predictions made elsewhere, which then have no blocks.
    """

    units: dict
    folds: list
    fitter: object = None
    _blocks: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def block_units(self):
        """``{name: Unit}`` of the within-recording blocked split (fitted once, at the first call), or None."""
        if self.fitter is None:
            return None
        if not self._blocks:
            self._blocks.update(self.fitter.block_units())
        return self._blocks

    def error(self, split):
        """Mean per-recording normalised squared error of a split."""
        return float(np.mean([unit.error for unit in self.units[split].values()]))

    def nrmse(self, split=None):
        """rms of the per-recording NRMSE over a split, or over both (each recording counts as one)."""
        if split is None:
            return math.sqrt(0.5 * (self.error("kfold") + self.error("forecast")))
        return math.sqrt(self.error(split))

    def summary(self):
        """``{"nrmse_cv_kfold", "nrmse_cv_forecast", "nrmse_cv", "cv_by_recording"}``."""
        return {"nrmse_cv_kfold": self.nrmse("kfold"), "nrmse_cv_forecast": self.nrmse("forecast"),
                "nrmse_cv": self.nrmse(),
                "cv_by_recording": {name: {split: math.sqrt(self.units[split][name].error) for split in self.units}
                                    for name in self.units["kfold"]}}


class FoldFitter:
    """The cheap refits of one fitted model on every fold (see the module docstring).

    Parameters
    ----------
    fit : FitResult
        The full fit: its parameters are the warm start.
    prepared : list of PreparedRecording
        Every recording (fit and hold-out alike).
    context : EffectContext
    folds : list of list of str
    threads : int, optional
    """

    def __init__(self, fit, prepared, *, context, folds, threads=None):
        self.prepared = list(prepared)
        self.context = context
        self.folds = folds
        self.threads = threads
        self.damper = fit.damper
        self.parameters = model_parameters(fit.damper, fit.free, fit.effects)
        lower, upper = self.parameters.bounds()
        margin = BOUND_MARGIN * (upper - lower)
        self.bounds = (lower + margin, upper - margin)
        self.vector = np.clip(self.parameters.vector(), *self.bounds)
        self.objective = Objective(self.prepared, self.parameters, fit.damper, self.vector, context=context,
                                   control_peak=max(p.schedule.max_abs_value for p in self.prepared),
                                   force_offsets=False, threads=threads)
        residual, jacobian = self.objective.evaluate(self.vector, with_jacobian=True)
        self.rows = {}
        start = 0
        for p, weight in zip(self.prepared, self.objective.weights):
            n = int(np.count_nonzero(p.mask))
            # back to newtons: the objective weights each recording by 1 / (rms F sqrt n)
            self.rows[p.name] = (residual[start:start + n] / weight, jacobian[start:start + n] / weight, weight)
            start += n
        self.measured = {p.name: p.measured_N for p in self.prepared}
        self.information = sum(np.sum(((j - j.mean(axis=0)) * w) ** 2, axis=0) for _, j, w in self.rows.values())

    def _step(self, pieces):
        """The warm-started Gauss-Newton step on training ``pieces`` ``{name: rows}``, and the effects' shares.

        Each piece is centred (its load-cell offset projected out) and weighted like the objective.
        """
        residuals, jacobians = [], []
        for name, rows in pieces.items():
            residual, jacobian, weight = self.rows[name]
            residuals.append((residual[rows] - residual[rows].mean()) * weight)
            jacobians.append((jacobian[rows] - jacobian[rows].mean(axis=0)) * weight)
        if not residuals:
            # nothing to learn from (a set of one recording, whose only fold holds it out): the full
            # fit predicts it, blind to every effect, so no candidate gains or loses there
            return np.zeros(self.vector.size), {p.effect: 0.0 for p in self.parameters.varying if p.effect is not None}
        stacked_residual, stacked_jacobian = np.concatenate(residuals), np.vstack(jacobians)
        totals = self.information
        share = np.sum(stacked_jacobian**2, axis=0) / np.where(totals > 0, totals, 1.0)
        # a parameter the model does not feel (a Stribeck speed with no breakaway excess: a column of
        # rounding) says nothing of how well a unit sees its effect and is not moved; an effect with
        # none felt is blind
        felt = felt_columns(np.sqrt(totals))
        moving = np.flatnonzero((share >= MIN_INFORMATION_SHARE) & felt)
        felt_shares = {}
        for j, parameter in enumerate(self.parameters.varying):
            if parameter.effect is not None:
                felt_shares.setdefault(parameter.effect, [])
                if felt[j]:
                    felt_shares[parameter.effect].append(float(share[j]))
        effect_share = {effect: min(shares) if shares else 0.0 for effect, shares in felt_shares.items()}
        step = np.zeros(self.vector.size)
        if moving.size:
            columns = stacked_jacobian[:, moving]
            damping = np.diag(np.sqrt(STEP_DAMPING * totals[moving]))
            solution, *_ = np.linalg.lstsq(np.vstack([columns, damping]),
                                           -np.concatenate([stacked_residual, np.zeros(moving.size)]), rcond=None)
            step[moving] = solution
        return step, effect_share

    def _inside(self, vector):
        """``vector``, or the point halfway back to the full fit until the valve function is increasing."""
        for _ in range(30):
            if self.objective.inside(vector):
                return vector
            vector = 0.5 * (vector + self.vector)
        return self.vector.copy()

    def _training_cost(self, pieces, forces):
        """The objective's cost of a split's training ``pieces`` for model ``forces`` ``{name: force_N[mask]}``."""
        cost = 0.0
        for name, rows in pieces.items():
            weight = self.rows[name][2]
            part = forces[name][rows] - self.measured[name][rows]
            part = (part - part.mean()) * weight
            cost += float(part @ part)
        return cost

    def _fit_splits(self, splits):
        """Each split's fit: ``(steps, chosen)``, the :meth:`_step` results and, per split, the forces
        ``{name: force_N[mask]}`` of the tried point (warm start or stepped) of lowest training cost.

        One batch of simulations per recording for all the splits.
        """
        steps = [self._step(pieces) for pieces in splits]
        vectors = [[self._inside(np.clip(self.vector + fraction * step, *self.bounds)) for fraction in STEP_FRACTIONS]
                   for step, _ in steps]
        models = [model_of(self.parameters.with_vector(v), self.damper) for row in vectors for v in row]
        # forces[(split, fraction index)][name]; the warm start's forces are the Jacobian run's
        forces = {}
        for p in self.prepared:
            simulated = p.simulate_forces(models, threads=self.threads, context=self.context)
            for index, trace in enumerate(simulated):
                forces.setdefault(divmod(index, len(STEP_FRACTIONS)), {})[p.name] = trace[p.mask]
        warm = {name: residual + self.measured[name] for name, (residual, _, _) in self.rows.items()}
        chosen = []
        for split, pieces in enumerate(splits):
            tried = [warm] + [forces[(split, f)] for f in range(len(STEP_FRACTIONS))]
            chosen.append(min(tried, key=lambda candidate: self._training_cost(pieces, candidate)))
        return steps, chosen

    def run(self):
        """The model's :class:`CrossValidation` (one batch of simulations per recording).

        Each split's step is tried at :data:`STEP_FRACTIONS` (far from a quadratic cost the
        Gauss-Newton step can overshoot) beside the warm start itself, and the one of lowest
        training cost is the split's fit.

        Returns
        -------
        CrossValidation
        """
        heads, tails = {}, {}
        for p in self.prepared:
            n = self.rows[p.name][0].size
            tail = int(round(FORECAST_FRACTION * n))
            heads[p.name] = slice(0, n - tail - int(round(FORECAST_GAP * n)))
            tails[p.name] = slice(n - tail, n)
        splits = [{p.name: slice(None) for p in self.prepared if p.name not in held} for held in self.folds] + [heads]
        steps, chosen = self._fit_splits(splits)
        units = {"kfold": {}, "forecast": {}}
        fold_of = {name: k for k, names in enumerate(self.folds) for name in names}
        for p in self.prepared:
            measured = self.measured[p.name]
            held_out = chosen[fold_of[p.name]][p.name]
            held_out = held_out + np.mean(measured - held_out)
            forecast = chosen[-1][p.name]
            head, tail = heads[p.name], tails[p.name]
            forecast = forecast + np.mean(measured[head] - forecast[head])
            cycles_per_sample = p.recording.frequency_Hz * p.recording.sample_interval_s
            units["kfold"][p.name] = Unit(measured, held_out, steps[fold_of[p.name]][1], cycles_per_sample)
            units["forecast"][p.name] = Unit(measured[tail], forecast[tail], steps[-1][1], cycles_per_sample)
        return CrossValidation(units=units, folds=self.folds, fitter=self)

    def block_units(self):
        """``{name: Unit}``: block ``b`` of every recording predicted by a fit of the rest, for each ``b``.

        The blocks are :data:`TIME_BLOCKS` equal runs of a recording's used samples; a fit does not
        see its blocks nor :data:`FORECAST_GAP` of the samples either side (the coloured noise at a
        seam is shared).  Each predicted block takes its load-cell zero from the rest of its
        recording, as the forecast does.  A unit's information share is the least over its blocks.
        """
        splits, held = [], []
        for b in range(TIME_BLOCKS):
            pieces, blocks = {}, {}
            for p in self.prepared:
                n = self.rows[p.name][0].size
                low, high = (b * n) // TIME_BLOCKS, ((b + 1) * n) // TIME_BLOCKS
                gap = int(round(FORECAST_GAP * n))
                pieces[p.name] = np.r_[0:max(low - gap, 0), min(high + gap, n):n]
                blocks[p.name] = slice(low, high)
            splits.append(pieces)
            held.append(blocks)
        steps, fits = self._fit_splits(splits)
        units = {}
        for p in self.prepared:
            measured = self.measured[p.name]
            model = np.empty_like(measured)
            share = {}
            for split, pieces in enumerate(splits):
                chosen = fits[split][p.name]
                train, block = pieces[p.name], held[split][p.name]
                zero = np.mean(measured[train] - chosen[train]) if train.size else np.mean(measured - chosen)
                model[block] = chosen[block] + zero
                for effect, value in steps[split][1].items():
                    share[effect] = min(share.get(effect, 1.0), value)
            units[p.name] = Unit(measured, model, share, p.recording.frequency_Hz * p.recording.sample_interval_s)
        return units


def cross_validate(fit, prepared, *, context, folds=None, threads=None):
    """:class:`CrossValidation` of ``fit`` on ``prepared`` (default folds :func:`recording_folds`)."""
    folds = recording_folds(prepared) if folds is None else folds
    return FoldFitter(fit, prepared, context=context, folds=folds, threads=threads).run()


def _split_gain(current, candidate, split, effect):
    """Mean normalised gain of a split, its chance standard deviation, the per-recording gains, and the
    recordings judged by the within-recording blocks (K-fold units blind to ``effect``)."""
    gains, variances, by_recording, within = [], [], {}, []
    for name, base in current.units[split].items():
        unit = candidate.units[split][name]
        if split == "kfold" and unit.blind_to(effect):
            current_blocks, candidate_blocks = current.block_units(), candidate.block_units()
            if current_blocks is not None and candidate_blocks is not None:
                base, unit = current_blocks[name], candidate_blocks[name]
                if not unit.blind_to(effect):
                    within.append(name)
        scale = float(base.measured_N @ base.measured_N)
        if unit.blind_to(effect):
            gain, variance = 0.0, 0.0
        else:
            residual = base.measured_N - base.model_N
            change = unit.model_N - base.model_N
            gain = (2.0 * float(residual @ change) - float(change @ change)) / scale
            # the noise is at most what the better of the two models leaves: fitting the noise model to the
            # worse one's residual would count the very structure under test as noise; and what still repeats
            # with the motion cycle in the better one (an effect not yet modelled) is kept out of it too
            better = residual if base.error <= unit.error else residual - change
            noise = NoiseModel.fit_off_harmonics(better, base.cycles_per_sample)
            variance = 4.0 * quadratic_form(noise, change) / scale**2
        gains.append(gain)
        variances.append(variance)
        by_recording[name] = gain
    count = len(gains)
    return float(np.mean(gains)), math.sqrt(sum(variances)) / count, by_recording, within


def compare(current, candidate, effect):
    """The CV test of ``candidate`` against ``current`` (both :class:`CrossValidation` on the same folds).

    ``candidate`` is ``current`` with ``effect`` added.  A K-fold unit whose fit was blind to
    ``effect`` is judged by its recording's within-recording blocks instead; a unit blind there too
    (or in the forecast) counts as no gain and no loss.

    Returns
    -------
    dict
        ``cv_gain`` (the fall of the mean normalised squared error, both splits), ``cv_sigma``
        (its chance standard deviation under the AR noise model), ``cv_relative_gain``, the same
        per split, the per-recording gains, ``cv_judged_within_recording`` (the recordings so
        judged), the candidate's CV NRMSE figures and ``cv_passed``.
    """
    gains, sigmas, by_split, within = {}, {}, {}, {}
    for split in ("kfold", "forecast"):
        gains[split], sigmas[split], by_split[split], within[split] = _split_gain(current, candidate, split, effect)
    gain = 0.5 * (gains["kfold"] + gains["forecast"])
    # the two splits share samples (a recording's tail is in both): their deviations are added, not pooled
    sigma = 0.5 * (sigmas["kfold"] + sigmas["forecast"])
    reference = 0.5 * (current.error("kfold") + current.error("forecast"))
    relative = gain / reference if reference > 0 else 0.0
    worse = any(gains[split] < -CV_SIGMAS * sigmas[split] for split in gains)
    passed = bool(gain > CV_SIGMAS * sigma and relative >= CV_GAIN and not worse)
    return {**candidate.summary(), "cv_gain": gain, "cv_sigma": sigma, "cv_relative_gain": relative,
            "cv_gain_kfold": gains["kfold"], "cv_sigma_kfold": sigmas["kfold"],
            "cv_gain_forecast": gains["forecast"], "cv_sigma_forecast": sigmas["forecast"],
            "cv_gain_by_recording": by_split, "cv_judged_within_recording": within["kfold"], "cv_passed": passed}
