"""Report: the :class:`Diagnosis`, ``diagnosis.json``, ``report.md`` and figures (docs/design.md, diagnosis, step 5)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from hybridsim import effects as registry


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
            "holdout": self.baseline.holdout,
            "elapsed_s": self.elapsed_s,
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
             f"estimated from successive differences ({'structured' if structure['structured'] else 'noise-like'})."]
    if location["mismatch"]:
        lines += ["", "| regime | share of residual energy | share of time | recordings where it concentrates |", "|---|---|---|---|"]
        for m in location["mismatch"]:
            lines.append(f"| {m['regime']} | {m['share']:.0%} | {m['time_share']:.0%} | {', '.join(m['recordings'][:4])} |")
    else:
        lines.append("The residual is spread over the regimes in proportion to their duration.")
    return lines


def _candidate_lines(candidates):
    lines = ["## Candidates tested", "",
             "| effect | round | score | NRMSE fit | NRMSE hold-out | effective-sample dBIC | accepted |", "|---|---|---|---|---|---|---|"]
    for c in candidates:
        lines.append(f"| {c['name']} | {c['round']} | {c['score']:.3f} | {c['nrmse_fit']:.4f} | {c['nrmse_holdout']:.4f} | "
                     f"{c['delta_bic']:.1f} | {'yes' if c['accepted'] else ('no: ' + c['dropped'] if 'dropped' in c else 'no')} |")
    return lines


def _missing_lines(missing, final):
    lines = ["## What was left out", ""]
    if not missing:
        return lines + ["Nothing passed both tests (a decisive information-criterion gain and a better hold-out error)."]
    for name in missing:
        effect = registry.get(name)
        errors = final.effect_stderr.get(name, {})
        values = ", ".join(f"{k} = {v:.4g} +/- {errors[k]:.2g}" if k in errors else f"{k} = {v:.4g} (fixed)"
                           for k, v in final.effects[name].items())
        lines += [f"**{name}** -- {effect.physics}", "", f"Fitted: {values}.", f"Expected signature: {effect.signature}.", ""]
    return lines


def write_report(diagnosis: Diagnosis, out):
    """``diagnosis.json``, ``report.md`` and figures into ``out``; returns the two file paths."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    (out / "diagnosis.json").write_text(json.dumps(diagnosis.to_json(), indent=2, default=float) + "\n", encoding="utf-8")
    _figures(diagnosis, figures)
    base, final = diagnosis.baseline, diagnosis.final
    lines = ["# hybridsim diagnosis", "", f"**Verdict: {diagnosis.verdict}.**", ""]
    lines += _location_lines(diagnosis.location)
    lines += [""] + _candidate_lines(diagnosis.candidates)
    lines += [""] + _missing_lines(diagnosis.missing_physics, final)
    lines += ["", "## Fit before and after", "", "| | NRMSE fit | NRMSE hold-out |", "|---|---|---|",
              f"| recalibrated seed model | {base.nrmse_fit:.4f} | {base.nrmse_holdout:.4f} |",
              f"| final model | {final.nrmse_fit:.4f} | {final.nrmse_holdout:.4f} |", "",
              f"Hold-out recordings (not used in any fit): {', '.join(base.holdout) or 'none'}.", "",
              "Figures: `figures/before_worst.png`, `figures/after_worst.png`, `figures/residual_map.png`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    return out / "diagnosis.json", out / "report.md"
