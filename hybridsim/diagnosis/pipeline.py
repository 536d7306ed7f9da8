"""Diagnosis: locate the mismatch, name the physics left out, model it, show the fit improve.

DESIGN.md section 6.  The diagnosis sees only the recordings and the nominal
config: nothing of the generator.

1. **Baseline** -- the seed model recalibrated (:func:`hybridsim.fitting.calibration.fit_recordings`).
2. **Locate** -- the baseline residual's energy split by regime (locked, flow,
   near flow reversal, near piston reversal, after field steps, high velocity),
   by recording and by cycle (drift); structure told from noise by comparing
   the residual with a white-noise floor estimated from successive differences.
3. **Hypothesise and rank** -- for every catalogue effect its force
   sensitivity at zero size, with the directions of the base parameters
   projected out (they are refitted anyway); the score is the fraction of the
   residual energy that direction explains (a score test).
4. **Test and select** -- the best-ranked candidates are refitted with all
   parameters free.  A candidate is accepted only if the information criterion
   improves decisively -- BIC on the *effective* sample size, since residuals
   of smoothed or coloured data are correlated -- **and** the hold-out error
   improves.  Greedy: the search repeats once for a second effect.
5. **Report** -- ``diagnosis.json``, ``report.md`` and figures.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hybridsim import effects as registry
from hybridsim.fitting.calibration import FitResult, fit_recordings, nrmse, prepare_recording
from hybridsim.effects import EffectContext

#: Decisive evidence (Kass and Raftery): an effective-sample BIC lower by at least this.
DECISIVE_DELTA_BIC = 10.0
#: The hold-out NRMSE must fall by at least this fraction.
HOLDOUT_GAIN = 0.02
#: Candidates refitted per round.
SHORTLIST = 3
#: A residual whose rms exceeds the white-noise floor by this factor is called structured.
STRUCTURE_RATIO = 1.3
#: Regimes reported when their share of residual energy exceeds their share of time by this factor.
CONCENTRATION = 1.5


def _say(progress, text):
    if progress:
        print(f"diagnose: {text}", file=sys.stderr, flush=True)


# --- locate ---------------------------------------------------------------------------------------


def _windows(t, mask, *, gap):
    """Merge the times where ``mask`` holds into [t0, t1] windows (gaps up to ``gap`` bridged)."""
    index = np.flatnonzero(mask)
    if index.size == 0:
        return []
    windows = []
    start = prev = t[index[0]]
    for ti in t[index[1:]]:
        if ti - prev > gap:
            windows.append([float(start), float(prev)])
            start = ti
        prev = ti
    windows.append([float(start), float(prev)])
    return windows


def regimes_of(prepared, damper):
    """Boolean masks per regime for one recording, from the baseline model's own state.

    Returns
    -------
    dict of str -> ndarray of bool (over the recording's samples)
    """
    from hybridsim.simulation.methods import simulate

    recording = prepared.recording
    t = recording.t_s
    result = simulate(damper, prepared.motion, prepared.schedule, duration_s=t[-1] - t[0], t_start_s=t[0],
                      dt_s=prepared.dt_s, sample_times_s=t, x1_initial_m=float(prepared.motion.x_m[0]))
    period = 1.0 / recording.frequency_Hz
    width = max(0.03 * period, 3 * recording.sample_interval_s)
    v = prepared.motion.v_m_s
    masks = {"locked": result.mode == 0, "flow": result.mode != 0}
    near = np.zeros(t.size, dtype=bool)
    for event in result.events:
        if event.cause == "flow_reversal":
            near |= np.abs(t - event.t_s) <= width
    masks["near_flow_reversal"] = near
    reversal_times = t[1:][np.signbit(v[1:]) != np.signbit(v[:-1])]
    near = np.zeros(t.size, dtype=bool)
    for tr in reversal_times:
        near |= np.abs(t - tr) <= width
    masks["near_piston_reversal"] = near
    after = np.zeros(t.size, dtype=bool)
    for ts in prepared.schedule.times_s[1:]:
        after |= (t >= ts) & (t < ts + max(0.05, 0.1 * period))
    masks["after_field_step"] = after
    masks["high_velocity"] = np.abs(v) > 0.7 * np.max(np.abs(v))
    return masks


def locate(baseline: FitResult, prepared, *, progress=False):
    """Where the baseline residual concentrates (DESIGN.md section 6, step 2).

    Returns
    -------
    dict
        ``mismatch`` (regimes whose energy share exceeds their time share, with
        recordings, windows and share), ``by_recording``, ``drift``,
        ``structure`` (rms against the white-noise floor), ``phase_map``.
    """
    totals = {}
    entries = {}
    by_recording = {}
    drift = {}
    phase_bins = 24
    phase_map = {}
    for p in prepared:
        model = baseline.forces[p.name]
        residual = np.where(p.mask, p.recording.force_N - model, 0.0)
        energy = float(np.sum(residual**2))
        by_recording[p.name] = {"nrmse": baseline.nrmse[p.name], "energy": energy}
        r = residual[p.mask]
        masks = regimes_of(p, baseline.damper)
        for regime, mask in masks.items():
            mask = mask & p.mask
            entry = entries.setdefault(regime, {"energy": 0.0, "samples": 0, "recordings": {}, "windows": []})
            part = float(np.sum(residual[mask] ** 2))
            entry["energy"] += part
            entry["samples"] += int(np.count_nonzero(mask))
            if mask.any() and energy > 0:
                time_share = np.count_nonzero(mask) / np.count_nonzero(p.mask)
                entry["recordings"][p.name] = (part / energy) / time_share if time_share else 0.0
                strong = mask & (np.abs(residual) > 2.0 * np.sqrt(np.mean(r**2)))
                entry["windows"] += [[p.name, *w] for w in _windows(p.recording.t_s, strong, gap=0.02)]
        totals[p.name] = int(np.count_nonzero(p.mask))
        # drift: rms residual per motion cycle, trend against cycle number
        period = 1.0 / p.recording.frequency_Hz
        cycle = np.floor((p.recording.t_s - p.recording.t_s[0]) / period).astype(int)
        rms_per_cycle = [float(np.sqrt(np.mean(residual[p.mask & (cycle == c)] ** 2)))
                         for c in np.unique(cycle[p.mask]) if np.count_nonzero(p.mask & (cycle == c)) > 10]
        if len(rms_per_cycle) >= 3:
            slope = np.polyfit(np.arange(len(rms_per_cycle)), rms_per_cycle, 1)[0]
            drift[p.name] = {"rms_per_cycle_N": rms_per_cycle, "slope_N_per_cycle": float(slope)}
        phase = ((p.recording.t_s - p.recording.t_s[0]) / period) % 1.0
        bins = np.minimum((phase * phase_bins).astype(int), phase_bins - 1)
        phase_map[p.name] = [float(np.sqrt(np.mean(residual[p.mask & (bins == b)] ** 2))) if np.any(p.mask & (bins == b)) else 0.0
                             for b in range(phase_bins)]
    total_energy = sum(e["energy"] for e in by_recording.values())
    total_samples = sum(totals.values())
    mismatch = []
    for regime, entry in entries.items():
        if entry["samples"] == 0 or total_energy == 0:
            continue
        share = entry["energy"] / total_energy
        time_share = entry["samples"] / total_samples
        concentration = share / time_share
        if concentration >= CONCENTRATION:
            recordings = sorted((name for name, c in entry["recordings"].items() if c >= CONCENTRATION),
                                key=lambda name: -entry["recordings"][name])
            mismatch.append({"regime": regime, "recordings": recordings, "windows_s": [w for w in entry["windows"]][:20],
                             "share": share, "time_share": time_share, "concentration": concentration})
    mismatch.sort(key=lambda m: -m["concentration"])
    ratio = _structure_ratio(baseline, prepared)
    _say(progress, f"residual rms is {ratio:.2f}x the white-noise floor; concentrated in "
                   + (", ".join(f"{m['regime']} ({m['share']:.0%} of the energy in {m['time_share']:.0%} of the time)" for m in mismatch) or "no regime"))
    return {"mismatch": mismatch, "by_recording": by_recording, "drift": drift,
            "structure": {"rms_to_white_floor": ratio, "structured": bool(ratio > STRUCTURE_RATIO)},
            "phase_map": phase_map}


# --- rank -----------------------------------------------------------------------------------------


def rank(baseline: FitResult, prepared, *, context=None, active=None, exclude=(), progress=False):
    """Score test: fraction of the residual energy each candidate's sensitivity explains.

    The base parameters' directions are projected out of each sensitivity
    first (a refit would absorb them).  ``active``: effects already in the model.
    """
    active = active or {}
    names = [n for n in registry.names() if n not in active and n not in exclude]
    free = list(baseline.free)
    residual_parts, sensitivity_parts, base_parts = [], {n: [] for n in names}, []
    for p in prepared:
        if p.name in baseline.holdout:
            continue
        weight = 1.0 / np.sqrt(np.mean(p.recording.force_N[p.mask] ** 2) * np.count_nonzero(p.mask))
        damper = baseline.damper
        models = [(damper, active)]
        for name in free:  # base-parameter directions (relative steps)
            models.append((damper.replace(**{name: getattr(damper, name) * (1 + 1e-4) if name != "yield_exponent"
                                             else getattr(damper, name) + 1e-4}), active))
        for name in names:
            values = registry.get(name).defaults()
            models.append((damper, {**active, name: values}))
        forces = p.simulate_forces(models, context=context)
        base = forces[0]
        # the per-recording force offsets are fitted too: project the constants out with the base directions
        offset = (lambda part: part - part.mean(axis=0)) if baseline.force_offsets_N else (lambda part: part)
        residual_parts.append(offset((p.recording.force_N - base)[p.mask] * weight))
        base_parts.append(offset(np.column_stack([(forces[1 + j] - base)[p.mask] * weight for j in range(len(free))])))
        for i, name in enumerate(names):
            sensitivity_parts[name].append(offset((forces[1 + len(free) + i] - base)[p.mask] * weight))
    residual = np.concatenate(residual_parts)
    basis = np.vstack(base_parts)
    q, _ = np.linalg.qr(basis)
    residual = residual - q @ (q.T @ residual)
    scores = {}
    for name in names:
        s = np.concatenate(sensitivity_parts[name])
        s = s - q @ (q.T @ s)
        norm = float(s @ s)
        scores[name] = float((s @ residual) ** 2 / (norm * float(residual @ residual))) if norm > 0 else 0.0
    ranking = sorted(scores.items(), key=lambda item: -item[1])
    _say(progress, "ranking: " + ", ".join(f"{n} {s:.3f}" for n, s in ranking))
    return ranking


# --- test and select ------------------------------------------------------------------------------


def effective_bic(fit: FitResult, prepared, *, n_eff=None):
    """BIC on the effective sample size: ``N_eff ln(SSR/N) + p ln N_eff``.

    ``N_eff = N (1 - rho) / (1 + rho)`` with ``rho`` the lag-1 autocorrelation of
    the fit residual (an AR(1) view of its correlation).  Models compared with
    each other must share one ``n_eff`` (pass the current model's).
    """
    rho_values, weights = [], []
    for p in prepared:
        if p.name in fit.holdout:
            continue
        r = (p.recording.force_N - fit.forces[p.name])[p.mask]
        r = r - r.mean()
        rho_values.append(float(np.sum(r[1:] * r[:-1]) / np.sum(r * r)))
        weights.append(r.size)
    rho = float(np.clip(np.average(rho_values, weights=weights), 0.0, 0.999))
    n = fit.n_samples
    if n_eff is None:
        n_eff = max(n * (1.0 - rho) / (1.0 + rho), len(fit.free) + 2.0)
    p_count = len(fit.free) + sum(1 for name in fit.effects for parameter in registry.get(name).parameters if parameter.fit)
    return n_eff * math.log(fit.ssr / n) + p_count * math.log(n_eff), n_eff, rho


@dataclass
class Diagnosis:
    """Everything the diagnosis found (``diagnosis.json`` is :meth:`to_json`)."""

    baseline: FitResult
    final: FitResult
    location: dict
    rankings: list
    candidates: list
    missing_physics: list
    verdict: str
    prepared: list = field(repr=False, default_factory=list)
    elapsed_s: float = 0.0

    def to_json(self):
        def summary(fit):
            return {"params": fit.params, "stderr": fit.stderr, "nrmse_fit": fit.nrmse_fit,
                    "nrmse_holdout": fit.nrmse_holdout, "nrmse": fit.nrmse}

        return {
            "baseline": summary(self.baseline),
            "mismatch": self.location["mismatch"],
            "structure": self.location["structure"],
            "drift": self.location["drift"],
            "rankings": [[{"name": n, "score": s} for n, s in ranking] for ranking in self.rankings],
            "candidates": self.candidates,
            "missing_physics": self.missing_physics,
            "verdict": self.verdict,
            "final": summary(self.final),
            "holdout": self.baseline.holdout,
            "elapsed_s": self.elapsed_s,
        }


def diagnose(recordings, config, *, progress=False, shortlist=SHORTLIST, rounds=2):
    """Run the whole diagnosis on a recording set (see the module docstring)."""
    started = time.perf_counter()
    context = EffectContext.of(config)
    _say(progress, f"baseline: calibrating the seed model on {len(recordings)} recordings")
    baseline = fit_recordings(recordings, config)
    prepared = [prepare_recording(r) for r in recordings]
    _say(progress, f"baseline NRMSE fit {baseline.nrmse_fit:.4f}, hold-out {baseline.nrmse_holdout:.4f}")
    location = locate(baseline, prepared, progress=progress)
    current = baseline
    current_bic, n_eff_round, _ = effective_bic(baseline, prepared)
    accepted = {}
    candidates = []
    rankings = []
    tried = set()
    for round_number in range(rounds):
        ranking = rank(current, prepared, context=context, active=accepted, exclude=tried, progress=progress)
        rankings.append(ranking)
        best = None
        for name, score in ranking[:shortlist]:
            tried.add(name)
            trial_effects = {**{k: v for k, v in accepted.items()}, name: {}}
            _say(progress, f"round {round_number + 1}: refitting with {name} (all parameters free)")
            fit = fit_recordings(recordings, config, start=current.damper, effects=trial_effects, holdout=baseline.holdout)
            bic, n_eff, rho = effective_bic(fit, prepared, n_eff=n_eff_round)
            delta = bic - current_bic
            gain = 1.0 - fit.nrmse_holdout / current.nrmse_holdout if current.nrmse_holdout > 0 else 0.0
            ok = bool(delta < -DECISIVE_DELTA_BIC and gain >= HOLDOUT_GAIN)
            params = _effect_values(fit.params, name)
            stderr = _effect_values(fit.stderr, name)
            candidates.append({"name": name, "round": round_number + 1, "score": score, "params": params, "stderr": stderr,
                               "nrmse_fit": fit.nrmse_fit, "nrmse_holdout": fit.nrmse_holdout, "delta_bic": delta,
                               "effective_samples": n_eff, "residual_correlation": rho, "holdout_gain": gain,
                               "accepted": False, "passed": ok})
            _say(progress, f"  {name}: NRMSE fit {fit.nrmse_fit:.4f}, hold-out {fit.nrmse_holdout:.4f} "
                           f"({gain:+.1%}), effective-sample dBIC {delta:.1f} -> {'passes' if ok else 'rejected'}")
            if ok and (best is None or bic < best[1]):
                best = (name, bic, fit, len(candidates) - 1)
        if best is None:
            break
        name, _, current, index = best
        candidates[index]["accepted"] = True
        current_bic, n_eff_round, _ = effective_bic(current, prepared)  # the next round compares against this model
        accepted[name] = _effect_values(current.params, name)
        _say(progress, f"accepted {name}")
    if len(accepted) >= 2:
        current, accepted = _eliminate(recordings, config, baseline, prepared, current, accepted, candidates, progress)
    missing = list(accepted)
    final_ratio = _structure_ratio(current, prepared)
    if missing:
        verdict = "missing physics found: " + ", ".join(missing)
        if final_ratio > STRUCTURE_RATIO:
            verdict += f"; a structured residual remains ({final_ratio:.2f}x the white-noise floor) that no candidate explains"
    elif location["structure"]["structured"]:
        where = ", ".join(m["regime"] for m in location["mismatch"][:3]) or "no single regime"
        verdict = (f"a structured residual remains at {where} ({location['structure']['rms_to_white_floor']:.2f}x the "
                   "white-noise floor) that no candidate explains")
    else:
        verdict = "no missing physics found"
    _say(progress, verdict)
    return Diagnosis(baseline=baseline, final=current, location=location, rankings=rankings, candidates=candidates,
                     missing_physics=missing, verdict=verdict, prepared=prepared, elapsed_s=time.perf_counter() - started)


def _effect_values(mapping, name):
    """``{parameter: value}`` of effect ``name`` from a fit's ``params`` or ``stderr`` (keys ``effects.NAME.PARAMETER``)."""
    prefix = f"effects.{name}."
    return {key[len(prefix):]: value for key, value in mapping.items() if key.startswith(prefix)}


def _eliminate(recordings, config, baseline, prepared, current, accepted, candidates, progress):
    """Backward step: drop an accepted effect the others make redundant.

    A first effect can be accepted as a proxy for the true one (a thermal drift's
    falling damping also looks like a loss of yield at speed); once the true one
    has joined, the proxy no longer earns its place.  Each effect, first accepted
    first, must still pass the acceptance test against the model without it:
    a decisive effective-sample BIC gain and a better hold-out error.
    """
    for name in list(accepted):
        if len(accepted) < 2:
            break
        others = {k: v for k, v in accepted.items() if k != name}
        _say(progress, f"backward step: refitting without {name} ({', '.join(others)} kept)")
        reduced = fit_recordings(recordings, config, start=current.damper, effects=others, holdout=baseline.holdout)
        reduced_bic, n_eff, _ = effective_bic(reduced, prepared)
        full_bic, _, _ = effective_bic(current, prepared, n_eff=n_eff)
        delta = full_bic - reduced_bic
        gain = 1.0 - current.nrmse_holdout / reduced.nrmse_holdout if reduced.nrmse_holdout > 0 else 0.0
        keep = bool(delta < -DECISIVE_DELTA_BIC and gain >= HOLDOUT_GAIN)
        _say(progress, f"  with {name} against without: dBIC {delta:.1f}, hold-out {gain:+.1%} -> {'kept' if keep else 'dropped'}")
        if not keep:
            for candidate in candidates:
                if candidate["name"] == name and candidate["accepted"]:
                    candidate["accepted"] = False
                    candidate["dropped"] = f"redundant once {', '.join(others)} joined (dBIC {delta:.1f}, hold-out {gain:+.1%})"
            current = reduced
            accepted = {k: _effect_values(reduced.params, k) for k in others}
    return current, accepted


def _structure_ratio(fit, prepared):
    """rms of the fit residual over a white-noise floor estimated from successive differences.

    A smooth structured residual barely changes from one sample to the next; white noise adds
    its variance twice to each difference, so ``std(diff(r)) / sqrt(2)`` estimates its level.
    """
    num = den = 0.0
    for p in prepared:
        r = (p.recording.force_N - fit.forces[p.name])[p.mask]
        floor = float(np.std(np.diff(r)) / math.sqrt(2.0))
        num += float(np.sum(r**2))
        den += floor**2 * r.size
    return math.sqrt(num / den) if den > 0 else float("nan")


# --- report ---------------------------------------------------------------------------------------


def write_report(diagnosis: Diagnosis, out):
    """``diagnosis.json``, ``report.md`` and figures into ``out``; returns the paths."""
    from hybridsim.plots import plot_recording_overlay, plot_residual_map

    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    (out / "diagnosis.json").write_text(json.dumps(diagnosis.to_json(), indent=2, default=float) + "\n", encoding="utf-8")
    base, final = diagnosis.baseline, diagnosis.final
    worst = max(base.nrmse, key=base.nrmse.get)
    recording = next(p.recording for p in diagnosis.prepared if p.name == worst)
    mask = next(p.mask for p in diagnosis.prepared if p.name == worst)
    plot_recording_overlay(recording, base.forces[worst], figures / "before_worst.png", mask=mask,
                           title=f"before: recalibrated seed model, {worst} (NRMSE {base.nrmse[worst]:.3f})", label="seed model")
    plot_recording_overlay(recording, final.forces[worst], figures / "after_worst.png", mask=mask,
                           title=f"after: {', '.join(diagnosis.missing_physics) or 'seed model'}, {worst} (NRMSE {final.nrmse[worst]:.3f})",
                           label="diagnosed model")
    plot_residual_map(diagnosis, figures / "residual_map.png")
    lines = ["# hybridsim diagnosis", ""]
    lines += [f"**Verdict: {diagnosis.verdict}.**", ""]
    lines += ["## Where the recalibrated seed model and the recordings differ", ""]
    structure = diagnosis.location["structure"]
    lines.append(f"The baseline residual's rms is {structure['rms_to_white_floor']:.2f} times the white-noise floor "
                 f"estimated from successive differences ({'structured' if structure['structured'] else 'noise-like'}).")
    if diagnosis.location["mismatch"]:
        lines += ["", "| regime | share of residual energy | share of time | recordings where it concentrates |", "|---|---|---|---|"]
        for m in diagnosis.location["mismatch"]:
            lines.append(f"| {m['regime']} | {m['share']:.0%} | {m['time_share']:.0%} | {', '.join(m['recordings'][:4])} |")
    else:
        lines.append("The residual is spread over the regimes in proportion to their duration.")
    lines += ["", "## Candidates tested", "",
              "| effect | round | score | NRMSE fit | NRMSE hold-out | effective-sample dBIC | accepted |", "|---|---|---|---|---|---|---|"]
    for c in diagnosis.candidates:
        lines.append(f"| {c['name']} | {c['round']} | {c['score']:.3f} | {c['nrmse_fit']:.4f} | {c['nrmse_holdout']:.4f} | "
                     f"{c['delta_bic']:.1f} | {'yes' if c['accepted'] else ('no: ' + c['dropped'] if 'dropped' in c else 'no')} |")
    lines += ["", "## What was left out", ""]
    if diagnosis.missing_physics:
        for name in diagnosis.missing_physics:
            effect = registry.get(name)
            fitted = _effect_values(final.params, name)
            errors = _effect_values(final.stderr, name)
            values = ", ".join(f"{k} = {v:.4g} +/- {errors[k]:.2g}" if k in errors else f"{k} = {v:.4g} (fixed)"
                               for k, v in fitted.items())
            lines += [f"**{name}** -- {effect.physics}", "", f"Fitted: {values}.", f"Expected signature: {effect.signature}.", ""]
    else:
        lines.append("Nothing passed both tests (a decisive information-criterion gain and a better hold-out error).")
    lines += ["", "## Fit before and after", "", "| | NRMSE fit | NRMSE hold-out |", "|---|---|---|",
              f"| recalibrated seed model | {base.nrmse_fit:.4f} | {base.nrmse_holdout:.4f} |",
              f"| final model | {final.nrmse_fit:.4f} | {final.nrmse_holdout:.4f} |", "",
              f"Hold-out recordings (not used in any fit): {', '.join(base.holdout) or 'none'}.", "",
              "Figures: `figures/before_worst.png`, `figures/after_worst.png`, `figures/residual_map.png`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    return out / "diagnosis.json", out / "report.md"
