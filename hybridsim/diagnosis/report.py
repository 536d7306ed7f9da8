"""Report: the :class:`Diagnosis`, ``diagnosis.json``, ``report.md`` and figures (docs/design.md, diagnosis, step 5)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from hybridsim import effects as registry
from hybridsim.diagnosis.crossval import CV_GAIN, CV_SIGMAS, FORECAST_FRACTION

#: The acceptance rule, as ``report.md`` states it.
RULE = (f"An effect is accepted when it lowers the effective-sample BIC decisively and lowers the cross-validated "
        f"error -- each recording predicted by a fit of the other folds, and the last {FORECAST_FRACTION:.0%} of every "
        f"recording forecast by a fit of the rest -- by more than {CV_SIGMAS:g} standard deviations of the change "
        f"that chance would give under an AR noise model of each recording's own residual, and by at least "
        f"{CV_GAIN:.0%}. A second effect is judged the same way with the first already in the model, and an "
        "accepted effect is dropped again once another has joined if the BIC then prefers the model without it "
        "or its cross-validated gain is no longer beyond chance.")


@dataclass
class Diagnosis:
    """Everything the diagnosis found (``diagnosis.json`` is :meth:`to_json`).

    Attributes
    ----------
    baseline, final : FitResult
        The recalibrated seed model and the diagnosed model.
    location : dict
        :func:`hybridsim.diagnosis.locate.locate`'s answer.
    rankings : list of list of (str, float)
        One ranking per round.
    candidates : list of dict
        Every refit candidate and its tests.
    missing_physics : list of str
        The effects accepted, in order.
    verdict : str
    elapsed_s : float
    prepared : list of PreparedRecording
    peers : dict
        ``{name: PeerFit}``, the phenomenological models fitted beside (may be empty).
    peer_errors : dict
        ``{name: message}`` of the peers that could not be fitted.
    discovered : list of dict
        The accepted discovered term (terms, coefficients, stderr, readings, regimes, gains), or empty.
    discovery : dict
        What discovery did, accepted or not (:func:`hybridsim.diagnosis.discovery.run_discovery`).
    cross_validation : dict
        CV figures of the baseline and final models, the folds, and the final residual's
        synchronous-to-coloured-floor ratio (empty when not computed).
    final_location : dict
        :func:`hybridsim.diagnosis.locate.locate`'s answer for the diagnosed model: what remains,
        and where (empty when not computed).
    search : dict
        The search's limits: ``rounds`` (the most catalogue effects added) and ``shortlist``
        (refits per round).
    """

    baseline: object
    final: object
    location: dict
    rankings: list
    candidates: list
    missing_physics: list
    verdict: str
    elapsed_s: float = 0.0
    prepared: list = field(repr=False, default_factory=list)
    peers: dict = field(default_factory=dict)
    peer_errors: dict = field(default_factory=dict)
    discovered: list = field(default_factory=list)
    discovery: dict = field(default_factory=dict)
    cross_validation: dict = field(default_factory=dict)
    final_location: dict = field(default_factory=dict)
    search: dict = field(default_factory=dict)

    def to_json(self):
        """The ``diagnosis.json`` mapping."""
        return {
            "baseline": self.baseline.summary(),
            "mismatch": self.location["mismatch"],
            "structure": self.location["structure"],
            "drift": self.location["drift"],
            "rankings": [[{"name": n, "score": s} for n, s in ranking] for ranking in self.rankings],
            "candidates": self.candidates,
            "missing_physics": self.missing_physics,
            "verdict": self.verdict,
            "final": self.final.summary(),
            "discovered": self.discovered,
            "discovery": self.discovery,
            "holdout": self.baseline.holdout,
            "cross_validation": self.cross_validation,
            "elapsed_s": self.elapsed_s,
            "peers": {**{name: fit.to_json() for name, fit in self.peers.items()},
                      **{name: {"error": message} for name, message in self.peer_errors.items()}},
            # what the diagnosed model still leaves, located as the baseline's mismatch is
            "final_mismatch": self.final_location.get("mismatch", []),
            "final_structure": self.final_location.get("structure", {}),
            "search": self.search,
        }


def _figures(diagnosis, figures):
    """Before/after overlays of the worst baseline recording and the residual map."""
    from hybridsim.plots import plot_recording_overlay, plot_residual_map

    base, final = diagnosis.baseline, diagnosis.final
    worst = max(base.nrmse, key=base.nrmse.get)
    prepared = next(p for p in diagnosis.prepared if p.name == worst)
    plot_recording_overlay(prepared.recording, base.forces[worst], figures / "before_worst.png", mask=prepared.mask,
                           title=f"before: recalibrated seed model, {worst} (NRMSE {base.nrmse[worst]:.3f})", label="seed model")
    plot_recording_overlay(prepared.recording, final.forces[worst], figures / "after_worst.png", mask=prepared.mask,
                           title=f"after: {', '.join(diagnosis.missing_physics) or 'seed model'}, {worst} (NRMSE {final.nrmse[worst]:.3f})",
                           label="diagnosed model")
    plot_residual_map(diagnosis, figures / "residual_map.png")


def _location_lines(location):
    structure = location["structure"]
    lines = ["## Where the recalibrated seed model and the recordings differ", "",
             f"The baseline residual's rms is {structure['rms_to_white_floor']:.2f} times the white-noise floor "
             "estimated from successive differences; its part that repeats with the motion cycle is "
             f"{structure.get('synchronous_to_coloured_floor', float('nan')):.2f} times what the residual's own "
             f"coloured (AR) noise would put there by chance ({'structured' if structure['structured'] else 'noise-like'})."]
    return lines + _mismatch_lines(location["mismatch"])


def _mismatch_lines(mismatch):
    """The regimes where a residual concentrates, as a table (or the sentence that it is spread evenly)."""
    if not mismatch:
        return ["", "The residual is spread over the regimes in proportion to their duration."]
    lines = ["", "| regime | share of residual energy | share of time | recordings where it concentrates |", "|---|---|---|---|"]
    for m in mismatch:
        lines.append(f"| {m['regime']} | {m['share']:.0%} | {m['time_share']:.0%} | {', '.join(m['recordings'][:4])} |")
    return lines


def _remaining_lines(diagnosis):
    """What the diagnosed model still leaves and where: the worst recordings, and the regimes where the residual concentrates."""
    location, final = diagnosis.final_location, diagnosis.final
    if not location:
        return []
    if not diagnosis.missing_physics:
        return ["## What remains", "", "No effect was accepted: what remains is the recalibrated seed model's residual, "
                "located above.", ""]
    structure = location["structure"]
    worst = sorted(final.nrmse, key=final.nrmse.get, reverse=True)[:3]
    held = set(diagnosis.baseline.holdout)
    lines = ["## What remains", "",
             # (not the rms over the white floor: that floor comes from the residual's own successive differences,
             # which a smoother model lowers, so the ratio can rise as the fit improves)
             f"The diagnosed model's residual, in its part that repeats with the motion cycle, is "
             f"{structure.get('synchronous_to_coloured_floor', float('nan')):.2f} times its coloured-noise chance level. "
             "Worst recordings (NRMSE): "
             + ", ".join(f"{name} {final.nrmse[name]:.3f}{' (held out)' if name in held else ''}" for name in worst) + "."]
    return lines + _mismatch_lines(location["mismatch"]) + [""]


def _rejection(candidate):
    """The accepted column of a candidate not accepted: dropped (why), stopped early (why), or no."""
    if "dropped" in candidate:
        return "no: " + candidate["dropped"]
    if candidate.get("stopped_early"):
        return f"no (stopped early: {candidate['stop_reason']})"
    return "no"


def _nrmse(value):
    """An NRMSE for a table cell: four decimals, or "none held out" where there is no hold-out (NaN)."""
    return f"{value:.4f}" if value is not None and math.isfinite(value) else "none held out"


def _candidate_lines(candidates):
    lines = ["## Candidates tested", "", RULE, "",
             "| effect | round | score | NRMSE fit | NRMSE hold-out | effective-sample dBIC | NRMSE CV (K-fold, forecast) "
             "| CV gain / chance sigma | accepted |", "|---|---|---|---|---|---|---|---|---|"]
    for c in candidates:
        cv = (f"{c['nrmse_cv']:.4f} ({c['nrmse_cv_kfold']:.4f}, {c['nrmse_cv_forecast']:.4f}) | "
              f"{c['cv_gain'] / c['cv_sigma'] if c['cv_sigma'] > 0 else float('nan'):.1f} ({c['cv_relative_gain']:+.1%})"
              if "nrmse_cv" in c else " | ")
        lines.append(f"| {c['name']} | {c['round']} | {c['score']:.3f} | {c['nrmse_fit']:.4f} | {_nrmse(c['nrmse_holdout'])} | "
                     f"{c['delta_bic']:.1f} | {cv} | "
                     f"{'yes' if c['accepted'] else _rejection(c)} |")
    return lines


def _missing_lines(missing, final):
    lines = ["## What was left out", ""]
    if not missing:
        return lines + ["Nothing passed both tests (a decisive information-criterion gain and a cross-validated error "
                        "lower beyond chance)."]
    for name in missing:
        effect = registry.get(name)
        errors = final.effect_stderr.get(name, {})
        held = effect.held_by_form(final.effects[name])
        values = ", ".join(f"{k} = {v:.4g} (held: the form fitted does not use it)" if k in held
                           else _fitted_value(k, v, errors) for k, v in final.effects[name].items()
                           if not effect.sparse or k in errors)
        lines += [f"**{name}** -- {effect.physics}", "", f"Fitted: {values}.", f"Expected signature: {effect.signature}.", ""]
    return lines


def _fitted_value(key, value, errors):
    """``key = value +/- stderr``; ``(fixed)`` for a constant, ``(not felt ...)`` where the model ignores it."""
    if key not in errors:
        return f"{key} = {value:.4g} (fixed)"
    if not math.isfinite(errors[key]):
        return f"{key} = {value:.4g} (not felt by the fitted model: no standard error)"
    return f"{key} = {value:.4g} +/- {errors[key]:.2g}"


def _resemblance(name, accepted):
    """The reading's note on the catalogue effect a term resembles: accepted beside it (the term then
    refines that effect's form), or a catalogue candidate that did not earn its place here."""
    if not name:
        return ""
    if name in accepted:
        return f" It resembles `{name}`, accepted above: a correction to that effect's form."
    return f" It resembles `{name}`, a catalogue candidate that was not accepted on these recordings."


def _discovered_lines(diagnosis):
    """The open vocabulary's section: the discovered term's readings, or what discovery tried."""
    summary = diagnosis.discovery or {}
    if not summary.get("ran"):
        return []
    lines = ["## Beyond the catalogue: discovered terms", ""]
    for entry in diagnosis.discovered:
        lines += [f"A sparse regression of the residual (base directions projected out; sparsity by leave-one-recording-out "
                  f"cross-validation, gain {entry['cv_gain']:.1%}) proposed {', '.join(entry['terms'])}; built into the "
                  f"simulator as the `discovered` force and refitted with everything else, it was accepted "
                  f"(effective-sample dBIC {entry['delta_bic']:.1f}, hold-out "
                  + (f"{entry['holdout_gain']:+.1%}" if math.isfinite(entry["holdout_gain"]) else "none held out") + ").", ""]
        for r in entry["readings"]:
            also = _resemblance(r["resembles"], diagnosis.missing_physics)
            lines.append(f"- {r['reading']}.{also}")
        lines.append("")
    if not diagnosis.discovered:
        proposed = summary.get("proposed") or []
        lines.append("A structured residual remained; discovery " + (
            f"proposed {', '.join(proposed)}, which the acceptance rule rejected." if proposed else
            f"found no term that lowers the leave-one-recording-out error by enough (best gain {summary.get('cv_gain', 0.0):.1%})."))
        for r in summary.get("proposal_readings", []):
            lines.append(f"- (rejected) {r['reading']}.")
        lines.append("")
    removed = summary.get("removed") or {}
    if removed:
        lines.append("Removed before the fit: " + "; ".join(f"{k}: {v}" for k, v in removed.items()) + ".")
        lines.append("")
    return lines


#: A peer "does better" on a recording where its NRMSE is below the diagnosed model's by this factor.
PEER_BETTER = 0.9


def _regime_errors(prepared, masks, forces):
    """Squared error per regime of one recording, ``masks`` from :func:`locate.regimes_of`, over the
    recording's own squared force (each recording counts alike, as in the fit)."""
    error = prepared.recording.force_N - forces
    scale = float(prepared.recording.force_N[prepared.mask] @ prepared.recording.force_N[prepared.mask])
    return {regime: float(error[mask & prepared.mask] @ error[mask & prepared.mask]) / scale
            for regime, mask in masks.items()}


def _finite_or_none(value):
    """``value`` with every non-finite float replaced by None, recursively (JSON has no NaN)."""
    if isinstance(value, dict):
        return {key: _finite_or_none(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _peer_lines(diagnosis):
    """The peers beside the seed and the diagnosed model, and where a peer does better."""
    from hybridsim.diagnosis.locate import regimes_of

    if not diagnosis.peers and not diagnosis.peer_errors:
        return []
    base, final = diagnosis.baseline, diagnosis.final
    lines = ["## Beside the models engineers fit today", "",
             "Bouc-Wen and Spencer's modified Bouc-Wen (with its first-order command filter where the control "
             "switches), their field parameters linear in the control, fitted to the same recordings with the same "
             "hold-out split and load-cell offsets.", "",
             "| model | parameters (offsets aside) | NRMSE fit | NRMSE hold-out |", "|---|---|---|---|",
             f"| recalibrated seed model | {base.n_varying} | {base.nrmse_fit:.4f} | {_nrmse(base.nrmse_holdout)} |",
             f"| diagnosed model | {final.n_varying} | {final.nrmse_fit:.4f} | {_nrmse(final.nrmse_holdout)} |"]
    for name, fit in diagnosis.peers.items():
        lines.append(f"| {name} | {len(fit.params)} | {fit.nrmse_fit:.4f} | {_nrmse(fit.nrmse_holdout)} |")
    for name, message in diagnosis.peer_errors.items():
        lines.append(f"| {name} | | could not be fitted: {message} | |")
    masks_by_recording = {}
    for name, fit in diagnosis.peers.items():
        better = sorted((p.name for p in diagnosis.prepared if fit.nrmse[p.name] < PEER_BETTER * final.nrmse[p.name]),
                        key=lambda n: fit.nrmse[n] / final.nrmse[n])
        lines += [""]
        if not better:
            lines.append(f"{name} does not do better than the diagnosed model on any recording "
                         f"(by {1 - PEER_BETTER:.0%} of its NRMSE or more).")
            continue
        regime_final, regime_peer = {}, {}
        for p in diagnosis.prepared:
            if p.name not in masks_by_recording:
                masks_by_recording[p.name] = regimes_of(p, base.damper)
            masks = masks_by_recording[p.name]
            for regime, value in _regime_errors(p, masks, final.forces[p.name]).items():
                regime_final[regime] = regime_final.get(regime, 0.0) + value
            for regime, value in _regime_errors(p, masks, fit.forces[p.name]).items():
                regime_peer[regime] = regime_peer.get(regime, 0.0) + value
        regimes = sorted((r for r in regime_final if regime_peer[r] < PEER_BETTER * regime_final[r]),
                         key=lambda r: regime_peer[r] / max(regime_final[r], 1e-300))
        shown = ", ".join(f"{n} ({fit.nrmse[n]:.3f} against {final.nrmse[n]:.3f})" for n in better[:6])
        lines.append(f"{name} does better on {len(better)} of {len(diagnosis.prepared)} recordings: {shown}"
                     + (" ..." if len(better) > 6 else "") + ".")
        if regimes:
            lines.append("By regime (those of the recalibrated seed model, as in the table above; each recording "
                         "weighted by its own squared force), its squared error is lower in: "
                         + ", ".join(f"{r} ({regime_peer[r] / regime_final[r]:.0%} of the diagnosed model's)"
                                     for r in regimes) + ".")
    return lines


def write_report(diagnosis: Diagnosis, out):
    """``diagnosis.json``, ``report.md`` and figures into ``out``; returns the two file paths."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    (out / "diagnosis.json").write_text(
        json.dumps(_finite_or_none(json.loads(json.dumps(diagnosis.to_json(), default=float))), indent=2,
                   allow_nan=False) + "\n", encoding="utf-8")
    _figures(diagnosis, figures)
    base, final = diagnosis.baseline, diagnosis.final
    lines = ["# hybridsim diagnosis", "", f"**Verdict: {diagnosis.verdict}.**", ""]
    lines += _location_lines(diagnosis.location)
    lines += [""] + _candidate_lines(diagnosis.candidates)
    if diagnosis.search:
        lines += ["", f"The search adds at most {diagnosis.search['rounds']} catalogue effects, refitting "
                      f"{diagnosis.search['shortlist']} candidates per round (`--rounds` sets the first)."]
    lines += [""] + _missing_lines(diagnosis.missing_physics, final)
    cv = diagnosis.cross_validation
    cv_cells = [f" {cv[key]['nrmse_cv']:.4f} |" if key in cv else " |" for key in ("baseline", "final")]
    lines += ["", "## Fit before and after", "", "| | NRMSE fit | NRMSE hold-out | NRMSE CV |", "|---|---|---|---|",
              f"| recalibrated seed model | {base.nrmse_fit:.4f} | {_nrmse(base.nrmse_holdout)} |{cv_cells[0]}",
              f"| final model | {final.nrmse_fit:.4f} | {_nrmse(final.nrmse_holdout)} |{cv_cells[1]}", "",
              f"Hold-out recordings (not used in any fit): {', '.join(base.holdout) or 'none'}.", "",
              "Figures: `figures/before_worst.png`, `figures/after_worst.png`, `figures/residual_map.png`.", ""]
    lines += _discovered_lines(diagnosis)
    lines += _remaining_lines(diagnosis)
    peer_lines = _peer_lines(diagnosis)
    if peer_lines:
        lines += peer_lines + [""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    return out / "diagnosis.json", out / "report.md"
