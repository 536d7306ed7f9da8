"""Discovery: when the catalogue leaves a structured residual, find the term, build it in, read it out.

The open vocabulary of the diagnosis (docs/design.md, diagnosis, step 3):

1. **Library.** Interpretable features of the current model's own state at every
   sample (:func:`feature_matrix`, the columns of
   :data:`hybridsim.kernels.layout.DISCOVERED_TERMS`): x, v, sign v, |v|, the control
   and its lagged value, u v, u sign v, x|x|, x^2 sign v, x^4 sign v, dF/dt, the lock
   mode, sign v while locked, sign v in a window after each piston reversal, the time
   since the last reversal, time.
2. **Projection.** Each recording's residual and features are weighted as in the fit,
   their means removed (the load-cell offsets), and the directions a refit absorbs --
   the free base parameters' and the accepted effects' sensitivities
   (:mod:`hybridsim.diagnosis.sensitivity`) -- projected out.  A feature that the
   base explains (``v`` when the viscosity is free) or that repeats another is removed
   before any fit, with the reason kept.
3. **Sparse regression.** pysindy's STLSQ on the unit-norm projected features (the
   folds of the cross-validation run the same algorithm on Gram matrices, :func:`stlsq_gram`); the
   threshold (hence the sparsity) chosen by leave-one-recording-out cross-validation:
   the sparsest support whose CV error is within :data:`CV_TOLERANCE` of the best.
   No term is proposed unless the CV error falls by :data:`MIN_CV_GAIN`.
4. **Back into the simulator.** The selected terms are the non-zero coefficients of
   the ``discovered`` effect (:mod:`hybridsim.effects.discovered`), refitted jointly
   with the base and the accepted effects and judged by the selection's own rule
   (:func:`judge`, the one place the rule is called).
5. **Reading.** Each term in words and units, the regime where it acts, and the
   catalogue effect it resembles (:func:`reading`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hybridsim.diagnosis.crossval import compare
from hybridsim.diagnosis.progress import holdout_text, say
from hybridsim.diagnosis.select import decisive, effective_bic, holdout_gain
from hybridsim.diagnosis.sensitivity import sensitivities
from hybridsim.effects import discovered as discovered_effect
from hybridsim.fitting.objective import centred
from hybridsim.kernels import layout

TERMS = layout.DISCOVERED_TERMS
#: Reversal windows tried (s); the one of lowest CV error is kept (the kernel holds one).
WINDOWS_S = (0.002, 0.005, 0.01, 0.02)
#: A feature whose projected energy is below this share of its own energy is a refit of the base (removed).
BASE_SHARE = 0.05
#: A feature whose energy beyond the features kept before it is below this share repeats them (removed).
REPEAT_SHARE = 0.02
#: Least relative fall of the leave-one-recording-out error for any term to be proposed.
MIN_CV_GAIN = 0.03
#: The sparsest support within this relative CV error of the best is chosen.
CV_TOLERANCE = 0.01
#: Most terms proposed.
MAX_TERMS = 3
#: Ridge weight of STLSQ's selection steps (unit-norm columns; the support's final refit is unbiased).  Real
#: libraries are near-collinear (sign v, x^2 sign v, x^4 sign v): a vanishing ridge let the huge, cancelling
#: coefficients of such pairs decide the thresholding, and no support generalised across the measured MR
#: recordings (every leave-one-recording-out gain negative, though sign v alone gains 26 %).
RIDGE = 0.1
#: A regime is named where a term's force energy share exceeds its time share by this factor.
CONCENTRATION = 1.5


# --- the feature library --------------------------------------------------------------------------


def since_last_reversal(t, v):
    """Time since the last piston reversal at each sample, s (the start counts as one).

    A reversal is a sign change of ``v`` between two samples, placed by linear
    interpolation (as the kernel places it between step ends).
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    last = np.full(t.size, t[0])
    crossing = np.flatnonzero(v[:-1] * v[1:] < 0.0) + 1
    times = t[crossing - 1] + (t[crossing] - t[crossing - 1]) * v[crossing - 1] / (v[crossing - 1] - v[crossing])
    marker = np.zeros(t.size, dtype=np.int64)
    marker[crossing] = np.arange(1, crossing.size + 1)
    latest = np.maximum.accumulate(marker)
    last = np.where(latest > 0, np.concatenate([[t[0]], times])[latest], t[0])
    return t - last


def lagged(t, u, lag_s):
    """``u`` through ``tau y' = u - y`` with ``u`` held between samples (exact per interval), ``y(0) = u(0)``."""
    y = np.empty(u.size)
    y[0] = u[0]
    decay = np.exp(-np.diff(t) / lag_s)
    for k in range(1, u.size):
        y[k] = u[k - 1] + (y[k - 1] - u[k - 1]) * decay[k - 1]
    return y


def feature_matrix(t, x, v, control, mode, force, *, control_lag_s, window_s):
    """The library at the samples, shape (n, len(TERMS)), columns in :data:`TERMS` order.

    Parameters
    ----------
    t, x, v : ndarray, shape (n,)
        Time s, piston displacement m and velocity m/s.
    control : ndarray
        The control (A or kV/mm); its magnitude is used, as the yield law does.
    mode : ndarray
        The model's lock mode (0 locked).
    force : ndarray
        The model's force, N (``dF/dt`` is its backward difference, 0 at the first sample).
    control_lag_s, window_s : float
        The lagged control's time constant and the reversal window, s.
    """
    t, x, v, force = (np.asarray(a, dtype=float) for a in (t, x, v, force))
    u = np.abs(np.asarray(control, dtype=float))
    sign = np.sign(v)
    locked = (np.asarray(mode) == layout.LOCKED).astype(float)
    since = since_last_reversal(t, v)
    rate = np.concatenate([[0.0], np.diff(force) / np.diff(t)])
    columns = {
        "x_N_per_m": x, "v_N_s_per_m": v, "sign_v_N": sign, "abs_v_N_s_per_m": np.abs(v), "u_N": u,
        "u_lag_N": lagged(t, u, control_lag_s), "u_v_N_s_per_m": u * v, "u_sign_v_N": u * sign,
        "x_abs_x_N_per_m2": x * np.abs(x), "x2_sign_v_N_per_m2": x**2 * sign, "x4_sign_v_N_per_m4": x**4 * sign,
        "force_rate_s": rate, "locked_N": locked, "locked_sign_v_N": locked * sign,
        "window_sign_v_N": (since < window_s) * sign, "since_reversal_N_per_s": since, "time_N_per_s": t,
    }
    return np.column_stack([columns[term] for term in TERMS])


# --- the model's state and the directions a refit absorbs -------------------------------------------


@dataclass
class RecordingData:
    """One fit recording's pieces of the regression (rows: its used samples)."""

    name: str
    residual: np.ndarray      # weighted, centred
    features: dict            # window -> weighted, centred features
    raw: dict                 # window -> unweighted features (for readings), all samples used
    base: np.ndarray          # weighted, centred base directions
    state: dict               # x, mode, since_reversal, after_step of the used samples
    weight: float


#: Singular values of the base directions below this share of the largest are no direction (a parameter
#: the model does not feel: a Stribeck speed with no breakaway excess, a column of rounding).
BASIS_RANK_SHARE = 1e-10


def orthonormal_basis(columns):
    """An orthonormal basis of the span of ``columns`` (shape (n, p)), without the directions they lack.

    A QR factorisation of a rank-deficient set returns an orthonormal column for every input column,
    an arbitrary direction for each one that adds nothing; features projected off it lose a part
    that no base direction explains.
    """
    left, singular, _ = np.linalg.svd(columns, full_matrices=False)
    if singular.size == 0 or singular[0] == 0.0:
        return left[:, :0]
    return left[:, singular > BASIS_RANK_SHARE * singular[0]]


def _effect_directions(prepared, damper, active, context):
    """dF/d(parameter) of every fitted parameter of the accepted effects, at their values (N per unit)."""
    from hybridsim import effects as registry
    from hybridsim.fitting.parameters import EFFECT_RELATIVE_FD_STEP

    models, steps = [], []
    for name, values in active.items():
        effect = registry.get(name)
        complete = effect.complete(values)
        free = effect.free_parameters(complete)
        for parameter in effect.parameters:
            if parameter.name not in free:
                continue
            step = EFFECT_RELATIVE_FD_STEP * max(abs(complete[parameter.name]), abs(parameter.start),
                                                 parameter.typical_size, 1e-12)
            models.append((damper, {**active, name: {**complete, parameter.name: complete[parameter.name] + step}}))
            steps.append(step)
    if not models:
        return []
    forces = prepared.simulate_forces([(damper, active)] + models, context=context)
    return [(force - forces[0]) / step for force, step in zip(forces[1:], steps)]


def recording_data(p, fit, active, context, *, control_lag_s):
    """:class:`RecordingData` of prepared recording ``p`` under the current model ``fit``."""
    from hybridsim.simulation.methods import simulate

    found = sensitivities(p, fit.damper, parameters=list(fit.free), active=active, context=context)
    offsets = bool(fit.force_offsets_N)
    weight = p.residual_weight
    t = p.recording.t_s
    # the fit's own step for the model (a fluid mass behind a joint steps finer than the recording asks)
    from hybridsim import effects as registry

    step = registry.assemble(active or {}, fit.damper, context).fit_step_s(p.dt_s)
    result = simulate(fit.damper, p.motion, p.schedule, duration_s=t[-1] - t[0], t_start_s=t[0], dt_s=step,
                      sample_times_s=t, x1_initial_m=float(p.motion.x_m[0]), effects=active or None,
                      effect_context=context, channel_period_s=1.0 / p.recording.frequency_Hz)
    directions = [found.parameters[name] for name in fit.free] + _effect_directions(p, fit.damper, active, context)
    base = centred(np.column_stack(directions)[p.mask] * weight, offsets) if directions else np.zeros((p.mask.sum(), 0))
    x, v = p.motion.x_m, p.motion.v_m_s
    control = p.schedule.value_at(t)
    features, raw = {}, {}
    for window in WINDOWS_S:
        library = feature_matrix(t, x, v, control, result.mode, found.base_N, control_lag_s=control_lag_s, window_s=window)
        raw[window] = library[p.mask]
        features[window] = centred(library[p.mask] * weight, offsets)
    after = np.zeros(t.size, dtype=bool)
    for switch in p.schedule.guarded_switch_times():
        after |= (t >= switch) & (t < switch + 0.05)
    state = {"x": x[p.mask], "locked": result.mode[p.mask] == layout.LOCKED,
             "since_reversal": since_last_reversal(t, v)[p.mask], "after_step": after[p.mask],
             "period_s": 1.0 / p.recording.frequency_Hz if p.recording.frequency_Hz else float(t[-1] - t[0])}
    residual = centred(p.residual_N(found.base_N) * weight, offsets)
    return RecordingData(p.name, residual, features, raw, base, state, weight)


# --- the sparse regression --------------------------------------------------------------------------


def stlsq(design, target, threshold):
    """pysindy's STLSQ (ridge :data:`RIDGE`, then an unbiased refit of the support) on unit-norm columns; (p,)."""
    import warnings

    from pysindy.optimizers import STLSQ

    optimiser = STLSQ(threshold=threshold, alpha=RIDGE, max_iter=25, normalize_columns=False)
    with warnings.catch_warnings():
        # an all-zero support is an answer here (no term), not a failure
        warnings.simplefilter("ignore")
        optimiser.fit(design, target.reshape(-1, 1))
    return np.asarray(optimiser.coef_, dtype=float).reshape(-1)


def stlsq_gram(gram, moment, threshold, *, max_iter=25):
    """The same STLSQ as :func:`stlsq` from the normal equations ``X^T X``, ``X^T y``; coefficients (p,).

    Cross-validation over recordings needs a fit per fold and threshold: from each
    recording's own Gram matrix a fold's is a subtraction, and a fit costs O(p^3)
    instead of pysindy's O(n p^2) on the rows (tests check both give the same answer).
    """
    size = gram.shape[0]
    support = np.ones(size, dtype=bool)
    coefficients = np.zeros(size)
    for _ in range(max_iter):
        index = np.flatnonzero(support)
        if index.size == 0:
            break
        coefficients = np.zeros(size)
        coefficients[index] = np.linalg.solve(gram[np.ix_(index, index)] + RIDGE * np.eye(index.size), moment[index])
        kept = np.abs(coefficients) >= threshold
        coefficients[~kept] = 0.0
        if np.array_equal(kept, support):
            break
        support = kept
    index = np.flatnonzero(coefficients)
    if index.size:
        coefficients[index] = np.linalg.lstsq(gram[np.ix_(index, index)], moment[index], rcond=None)[0]
    return coefficients


def cross_validated(design, target, groups, thresholds):
    """Leave-one-recording-out squared error of STLSQ at each threshold, and the zero model's.

    Returns
    -------
    errors : ndarray, shape (len(thresholds),)
    zero : float
    """
    labels = np.unique(groups)
    grams = {g: (design[groups == g].T @ design[groups == g], design[groups == g].T @ target[groups == g],
                 float(target[groups == g] @ target[groups == g])) for g in labels}
    gram_total = sum(v[0] for v in grams.values())
    moment_total = sum(v[1] for v in grams.values())
    errors = np.zeros(len(thresholds))
    for g in labels:
        gram, moment, energy = grams[g]
        for index, threshold in enumerate(thresholds):
            coefficients = stlsq_gram(gram_total - gram, moment_total - moment, threshold)
            # the held-out recording's squared error from its own Gram matrix
            errors[index] += energy - 2.0 * coefficients @ moment + coefficients @ gram @ coefficients
    return errors, float(target @ target)


def screen(base, features, names):
    """Project ``base`` out of ``features``; drop the columns the base explains or that repeat earlier ones.

    Returns
    -------
    kept : list of int
    projected : ndarray
        The projected features (all columns).
    removed : dict
        ``{term: reason}``.
    """
    if base.shape[1]:
        basis = orthonormal_basis(base)
        projected = features - basis @ (basis.T @ features)
    else:
        projected = features.copy()
    kept, removed, span = [], {}, np.zeros((features.shape[0], 0))
    for j, name in enumerate(names):
        energy = float(features[:, j] @ features[:, j])
        left = float(projected[:, j] @ projected[:, j])
        if energy == 0.0:
            removed[name] = "zero on these recordings"
            continue
        if left < BASE_SHARE * energy:
            removed[name] = f"only refits the base model and accepted effects ({1 - left / energy:.0%} of it is their directions)"
            continue
        beyond = projected[:, j] - span @ (span.T @ projected[:, j]) if span.shape[1] else projected[:, j]
        if float(beyond @ beyond) < REPEAT_SHARE * left:
            twin = max(kept, key=lambda k: abs(float(projected[:, k] @ projected[:, j])))
            removed[name] = f"repeats {names[twin]} on these recordings"
            continue
        kept.append(j)
        span = np.column_stack([span, beyond / math.sqrt(float(beyond @ beyond))])
    return kept, projected, removed


#: Thresholds tried, as fractions of the largest single-feature coefficient ``max |X^T y|`` (unit-norm columns).
THRESHOLD_FRACTIONS = tuple(np.geomspace(1.0, 1e-3, 31))


def _thresholds(design, target):
    """STLSQ thresholds from the largest single-term coefficient down: supports from one term up.

    A grid on the coefficients of the full least-squares fit would follow the huge,
    cancelling coefficients of near-collinear features; the single-term scale does not.
    """
    largest = float(np.max(np.abs(design.T @ target)))
    return [largest * fraction for fraction in THRESHOLD_FRACTIONS] if largest > 0 else []


@dataclass
class Proposal:
    """What the regression proposes: terms, coefficients and their errors, the CV gain."""

    terms: list = field(default_factory=list)
    coefficients: dict = field(default_factory=dict)
    stderr: dict = field(default_factory=dict)
    window_s: float = discovered_effect.REVERSAL_WINDOW_S
    cv_gain: float = 0.0
    removed: dict = field(default_factory=dict)
    elapsed_s: float = 0.0

    def values(self):
        """The ``discovered`` effect's values: the selected coefficients and the window."""
        return {**self.coefficients, "reversal_window_s": self.window_s}


def regress(data):
    """Sparse regression of the projected residual over the library, sparsity by leave-one-recording-out CV.

    Parameters
    ----------
    data : list of RecordingData

    Returns
    -------
    Proposal
        Empty terms when no support lowers the CV error by :data:`MIN_CV_GAIN`.
    """
    target = np.concatenate([d.residual for d in data])
    groups = np.concatenate([np.full(d.residual.size, i) for i, d in enumerate(data)])
    base = np.vstack([d.base for d in data])
    if base.shape[1]:
        basis = orthonormal_basis(base)
        target = target - basis @ (basis.T @ target)
    best = None
    for window in WINDOWS_S:
        features = np.vstack([d.features[window] for d in data])
        kept, projected, removed = screen(base, features, list(TERMS))
        if not kept:
            continue
        norms = np.sqrt(np.sum(projected[:, kept] ** 2, axis=0))
        design = projected[:, kept] / norms
        thresholds = _thresholds(design, target)
        errors, zero = cross_validated(design, target, groups, thresholds)
        gram, moment = design.T @ design, design.T @ target
        supports = [np.flatnonzero(stlsq_gram(gram, moment, c)) for c in thresholds]
        allowed = [i for i, s in enumerate(supports) if 0 < len(s) <= MAX_TERMS]
        if not allowed:
            continue
        lowest = min(errors[i] for i in allowed)
        chosen = min((i for i in allowed if errors[i] <= lowest * (1 + CV_TOLERANCE)), key=lambda i: (len(supports[i]), errors[i]))
        gain = 1.0 - errors[chosen] / zero
        if best is None or gain > best[0]:
            best = (gain, window, kept, design, norms, thresholds[chosen], removed)
    if best is None or best[0] < MIN_CV_GAIN:
        return Proposal(cv_gain=0.0 if best is None else best[0], removed={} if best is None else best[6])
    gain, window, kept, design, norms, threshold, removed = best
    coefficients = stlsq(design, target, threshold)
    support = np.flatnonzero(coefficients)
    columns = design[:, support]
    fitted = columns @ coefficients[support]
    residual = target - fitted
    rho = float(np.clip(np.sum(residual[1:] * residual[:-1]) / np.sum(residual * residual), 0.0, 0.999))
    variance = float(residual @ residual) / max(target.size - support.size, 1) * (1 + rho) / (1 - rho)
    covariance = variance * np.linalg.inv(columns.T @ columns)
    terms = [TERMS[kept[j]] for j in support]
    return Proposal(terms=terms,
                    coefficients={TERMS[kept[j]]: float(coefficients[j] / norms[j]) for j in support},
                    stderr={TERMS[kept[j]]: float(math.sqrt(covariance[i, i]) / norms[j]) for i, j in enumerate(support)},
                    window_s=window, cv_gain=float(gain), removed=removed)


def propose(fit, prepared, *, context=None, active=None, progress=False):
    """The regression's proposal on the current model's fit recordings (see the module docstring).

    Returns
    -------
    Proposal, list of RecordingData
    """
    started = time.perf_counter()
    active = {k: v for k, v in (active or {}).items() if k != "discovered"}
    data = [recording_data(p, fit, active, context, control_lag_s=discovered_effect.CONTROL_LAG_S)
            for p in prepared if p.name not in fit.holdout]
    proposal = regress(data)
    proposal.elapsed_s = time.perf_counter() - started
    say(progress, "discovery: " + (", ".join(f"{t} {proposal.coefficients[t]:.4g}" for t in proposal.terms)
                                  + f" (leave-one-recording-out gain {proposal.cv_gain:.1%})" if proposal.terms
                                  else f"no term lowers the leave-one-recording-out error by {MIN_CV_GAIN:.0%} "
                                       f"(best {proposal.cv_gain:.1%})"))
    return proposal, data


# --- back into the simulator, judged by the selection's rule ---------------------------------------


def judge(selection, fit):
    """The acceptance rule for a refit with the discovered term, against the selection's current model.

    The one place discovery calls the rule (:func:`hybridsim.diagnosis.select.decisive`: the
    effective-sample BIC and the cross-validation test of :func:`hybridsim.diagnosis.crossval.compare`),
    the same rule as every catalogue effect.

    Returns
    -------
    passed : bool
    evidence : dict
        ``delta_bic``, ``effective_samples``, ``residual_correlation``, ``holdout_gain`` and the CV figures.
    cross_validation : CrossValidation
        The refit's cross-validation (the selection's current one if it is accepted).
    """
    bic, n_eff, rho = effective_bic(fit, selection.prepared, n_eff=selection.n_eff)
    delta = bic - selection.current_bic
    gain = holdout_gain(fit, selection.current)
    cross_validation = selection.cross_validate(fit)
    test = compare(selection.current_cv, cross_validation, "discovered")
    return decisive(delta, test), {"delta_bic": delta, "effective_samples": n_eff, "residual_correlation": rho,
                                   "holdout_gain": gain, **test}, cross_validation


def try_discovered(selection, proposal, *, round_number, progress=False):
    """Refit with the proposed terms (all parameters free) and accept them by :func:`judge`.

    On acceptance the selection's current model, accepted effects and BIC move on, as for
    a catalogue effect.  Returns the candidate entry (also appended to ``selection.candidates``).
    """
    say(progress, f"discovery: refitting with the discovered term ({', '.join(proposal.terms)}; all parameters free)")
    fit = selection.refit({**selection.accepted, "discovered": proposal.values()}, selection.current.damper)
    passed, evidence, cross_validation = judge(selection, fit)
    values = {term: fit.effects["discovered"][term] for term in proposal.terms}
    entry = {"name": "discovered", "round": round_number, "score": proposal.cv_gain, "terms": list(proposal.terms),
             "params": values, "stderr": {k: v for k, v in fit.effect_stderr.get("discovered", {}).items() if k in values},
             "nrmse_fit": fit.nrmse_fit, "nrmse_holdout": fit.nrmse_holdout, **evidence, "accepted": passed,
             "passed": passed}
    selection.candidates.append(entry)
    say(progress, f"  discovered: NRMSE fit {fit.nrmse_fit:.4f}, {holdout_text(fit.nrmse_holdout, evidence['holdout_gain'])}, "
                  f"effective-sample dBIC {evidence['delta_bic']:.1f} "
                  f"-> {'accepted' if passed else 'rejected'}")
    if passed:
        selection.accept("discovered", fit, cross_validation)
    return entry, fit


# --- readings ---------------------------------------------------------------------------------------


def _regime(term, contribution, data):
    """Where a term acts: by its gate, else where its force energy concentrates."""
    if term.startswith("locked"):
        return "while the damper is locked (pre-yield)"
    if term.startswith("window"):
        return "in a window after each piston reversal"
    if term.startswith(("x2_sign", "x4_sign")):
        # largest where |x| is: at the stroke ends, which are also where the piston reverses
        return "toward the stroke ends"
    masks = {"while the damper is locked (pre-yield)": [], "in the flow regime (post-yield)": [],
             "near the piston reversals": [], "toward the stroke ends": [], "after field steps": []}
    for d in data:
        state = d.state
        reach = np.max(np.abs(state["x"])) if state["x"].size else 0.0
        masks["while the damper is locked (pre-yield)"].append(state["locked"])
        masks["in the flow regime (post-yield)"].append(~state["locked"])
        masks["near the piston reversals"].append(state["since_reversal"] < 0.05 * state["period_s"])
        masks["toward the stroke ends"].append(np.abs(state["x"]) > 0.8 * reach)
        masks["after field steps"].append(state["after_step"])
    energy = contribution**2
    total = float(energy.sum())
    best, where = 0.0, "in every regime"
    for name, parts in masks.items():
        mask = np.concatenate(parts)
        if total == 0.0 or not mask.any():
            continue
        concentration = (float(energy[mask].sum()) / total) / mask.mean()
        if concentration >= CONCENTRATION and concentration > best:
            best, where = concentration, name
    return where


def _value(value, error, unit):
    return f"{value:.3g} ± {error:.1g} {unit}" if error is not None and math.isfinite(error) else f"{value:.3g} {unit}"


def reading(term, value, error, *, regime, stiffness_N_m, control_unit, window_s, reach_m):
    """One term in words: its size with units, the regime where it acts, and what it resembles.

    Returns
    -------
    reading : str
    resembles : str or None
        The catalogue effect it resembles (the report says whether that effect was accepted).
    """
    unit = "A" if control_unit in ("A", "ampere") else control_unit.replace("_per_", "/")
    u = f"(u / 1 {unit})"
    size = lambda text: _value(value, error, text)  # noqa: E731
    play_mm = abs(value) / (2.0 * stiffness_N_m) * 1e3
    at_reach = abs(value) * reach_m**2 if term.startswith("x2") else abs(value) * reach_m**4
    table = {
        "x_N_per_m": (f"a spring force of {size('N/m')} × x {regime}: a spring in parallel (an accumulator or bladder)",
                      "gas_spring"),
        "v_N_s_per_m": (f"an extra viscous force of {size('N s/m')} × v {regime}", "field_viscosity"),
        "sign_v_N": ((f"a dry friction of {size('N')} × sign(v) {regime}" if value > 0 else
                      f"a force of {size('N')} × sign(v) {regime}, along the motion (less force than the model "
                      "at every reversal)"), "seal_friction" if value > 0 else None),
        "abs_v_N_s_per_m": (f"a force of {size('N s/m')} × |v|, the same sign in both directions {regime}: "
                            "an asymmetry of the damper, not in the catalogue", None),
        "u_N": (f"a force of {size('N')} × {u} that does not depend on the motion {regime}: a control-dependent "
                "offset (cross-talk of the control into the load cell?), not in the catalogue", None),
        "u_lag_N": (f"a force of {size('N')} × the control lagged by {discovered_effect.CONTROL_LAG_S * 1e3:.0f} ms "
                    f"{regime}: the field follows the command late", "field_lag"),
        "u_v_N_s_per_m": ((f"a viscous force of {size('N s/m')} × {u} × v {regime}: viscosity rising with the control",
                           "field_viscosity") if value > 0 else
                          (f"a force of {size('N s/m')} × {u} × v {regime}: less force at speed the higher the control, "
                           "yield lost as the flow breaks the particle chains", "flow_yield_loss")),
        "u_sign_v_N": (f"an extra force of {size('N')} × {u} × sign(v) {regime}: a control-dependent friction, "
                       "not in the catalogue", None),
        "x_abs_x_N_per_m2": (f"a stiffening spring force of {size('N/m^2')} × x|x| {regime}", "entrained_air"),
        "x2_sign_v_N_per_m2": (f"a friction of {size('N/m^2')} × x^2 × sign(v), {at_reach:.3g} N at the largest "
                               f"stroke reached ({reach_m * 1e3:.2g} mm): friction rising toward the stroke "
                               "ends, not in the catalogue", None),
        "x4_sign_v_N_per_m4": (f"a friction of {size('N/m^4')} × x^4 × sign(v), {at_reach:.3g} N at the largest "
                               f"stroke reached ({reach_m * 1e3:.2g} mm): friction rising steeply toward "
                               "the stroke ends, not in the catalogue", None),
        "force_rate_s": (f"{size('s')} × dF/dt {regime}: the force channel "
                         f"{'behind' if value < 0 else 'ahead of'} the displacement by about {abs(value) * 1e3:.2g} ms",
                         "channel_skew"),
        "locked_N": (f"a constant force of {size('N')} {regime}", None),
        "locked_sign_v_N": (f"a force of {size('N')} × sign(v) {regime}: "
                            + (f"free play of about {play_mm:.2g} mm or more in the linkage (the piston lags the rod by "
                               "the gap after each reversal; |c| / 2k counts the gap crossing only in part), not in the "
                               "catalogue" if value < 0 else
                               "a pre-yield force along the motion, not in the catalogue"), None),
        "window_sign_v_N": (f"a force of {size('N')} × sign(v) in the first {window_s * 1e3:.0f} ms after each piston "
                            "reversal: " + (f"free play of about {play_mm:.2g} mm or more in the linkage, not in the "
                                            "catalogue" if value < 0 else "a breakaway friction at each reversal (friction at "
                                            "rest above the sliding friction: a Stribeck shape)"),
                            None if value < 0 else "seal_friction"),
        "since_reversal_N_per_s": (f"a force of {size('N/s')} × the time since the last piston reversal {regime}", None),
        "time_N_per_s": (f"a force drifting by {size('N/s')} over each recording {regime}", "thermal_drift"),
    }
    text, resembles = table[term]
    return text, resembles


def readings(terms, values, errors, data, *, damper):
    """``[{term, coefficient, stderr, unit, regime, reading, resembles}]`` of the accepted (or proposed) terms."""
    window = float(values.get("reversal_window_s", discovered_effect.REVERSAL_WINDOW_S))
    nearest = min(WINDOWS_S, key=lambda w: abs(w - window))
    reach = max((float(np.max(np.abs(d.state["x"]))) for d in data if d.state["x"].size), default=0.0)
    out = []
    for term in terms:
        column = np.concatenate([d.raw[nearest][:, TERMS.index(term)] for d in data])
        regime = _regime(term, values[term] * column, data)
        text, resembles = reading(term, values[term], errors.get(term), regime=regime, stiffness_N_m=damper.stiffness_N_m,
                                  control_unit=damper.control_unit, window_s=window, reach_m=reach)
        out.append({"term": term, "coefficient": values[term], "stderr": errors.get(term),
                    "unit": discovered_effect.UNITS[term], "regime": regime, "reading": text, "resembles": resembles})
    return out


__all__ = ["Proposal", "feature_matrix", "judge", "propose", "readings", "regress", "since_last_reversal",
           "try_discovered"]


def run_discovery(selection, *, context=None, round_number=0, progress=False):
    """Propose terms on the selection's current model, refit and judge them; the ``diagnosis.json`` parts.

    An accepted term is followed by the selection's backward step, so a catalogue effect
    accepted earlier as a proxy for it is dropped unless it still earns its place.

    Returns
    -------
    discovered : list of dict
        One entry when the term is accepted (``terms``, ``coefficients``, ``stderr``, ``units``,
        ``readings``, ``reading``, ``regimes``, ``cv_gain``, ``holdout_gain``, ``delta_bic``), else empty.
    summary : dict
        What discovery did (proposal, removed features, acceptance, time), accepted or not.
    """
    started = time.perf_counter()
    proposal, data = propose(selection.current, selection.prepared, context=context, active=selection.accepted,
                             progress=progress)
    summary = {"ran": True, "proposed": list(proposal.terms), "coefficients": proposal.coefficients,
               "stderr": proposal.stderr, "cv_gain": proposal.cv_gain, "window_s": proposal.window_s,
               "removed": proposal.removed, "accepted": False}
    if proposal.terms:
        summary["proposal_readings"] = readings(proposal.terms, proposal.values(), proposal.stderr, data,
                                                damper=selection.current.damper)
    discovered = []
    if proposal.terms:
        entry, _ = try_discovered(selection, proposal, round_number=round_number, progress=progress)
        if entry["accepted"] and len(selection.accepted) >= 2:
            # a catalogue effect accepted as the nearest listed shape (a proxy) must now earn its place beside the term
            selection.backward()
        summary["accepted"] = "discovered" in selection.accepted
        if summary["accepted"]:
            fit = selection.current
            values = {term: fit.effects["discovered"][term] for term in proposal.terms}
            errors = {term: fit.effect_stderr.get("discovered", {}).get(term) for term in proposal.terms}
            read = readings(proposal.terms, {**fit.effects["discovered"]}, errors, data, damper=fit.damper)
            discovered.append({"terms": list(proposal.terms), "coefficients": values, "stderr": errors,
                               "units": {t: discovered_effect.UNITS[t] for t in proposal.terms}, "readings": read,
                               "reading": "; ".join(r["reading"] for r in read),
                               "regimes": {r["term"]: r["regime"] for r in read},
                               "resembles": {r["term"]: r["resembles"] for r in read if r["resembles"]},
                               "cv_gain": proposal.cv_gain, "holdout_gain": entry["holdout_gain"],
                               "delta_bic": entry["delta_bic"], "window_s": proposal.window_s})
            for r in read:
                say(progress, f"discovered: {r['reading']}")
        elif entry["accepted"]:
            summary["dropped"] = entry.get("dropped", "redundant in the backward step")
    summary["elapsed_s"] = time.perf_counter() - started
    return discovered, summary
