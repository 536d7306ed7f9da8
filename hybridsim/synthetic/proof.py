"""``hybridsim prove``: the diagnosis run blind on synthetic sets with effects (or none) concealed.

Two generators (``generator=``):

``"truth"`` (the default)
    :mod:`hybridsim.synthetic.truth`, the independent true damper: drawn sample
    rates, time stamps and test plans, effect forms that differ from the
    catalogue's, pairs of effects, and nulls with white and with coloured noise.
    Each set has its own seed (:func:`set_seed`), so the sets of one proof differ
    in rate, plan and noise as well as in the effect.
``"catalogue"``
    :mod:`hybridsim.synthetic.generator`, the catalogue's own effect laws on a
    fixed plan (the proof as it was before the truth generator).

For every set the diagnosis reads only the set's files and its nominal
``config.toml`` -- the same call as ``hybridsim diagnose`` (without the peer
models, which do not take part in naming) -- and the truth file beside the set is
opened only afterwards, to score the answer.  ``prove.json`` is rewritten after
every run, so a proof stopped part way keeps what it finished.
"""

from __future__ import annotations

import json
import math
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

from hybridsim import effects as registry
from hybridsim.errors import InputError
from hybridsim.progress import Progress

GENERATORS = ("truth", "catalogue")
DEFAULT_GENERATOR = "truth"

#: Selection words of ``--kinds`` besides single kinds, catalogue names, ``a+b`` pairs and ``none``.
SELECTION_WORDS = ("nulls", "singles", "pairs", "outside", "all")
DEFAULT_SELECTION = ("nulls", "singles", "pairs")


@dataclass(frozen=True)
class ProofCase:
    """One kind of set in a proof.

    Attributes
    ----------
    label : str
        ``"none/white"``, ``"none/coloured"``, a truth kind, or ``"kind+kind"``.
    effects : tuple of str
        Truth kinds concealed (:data:`hybridsim.synthetic.truth.EFFECT_KINDS`).
    category : str
        ``"null"``, ``"single"`` or ``"pair"``.
    coloured_noise : bool or None
        Forced force-noise colour (nulls), or None to let the seed draw it.
    """

    label: str
    effects: tuple
    category: str
    coloured_noise: object = None


def _truth_module():
    from hybridsim.synthetic import truth

    return truth


def truth_kind(name):
    """The truth kind of ``name``: a truth kind itself, or the catalogue name whose truth form is unique.

    Raises
    ------
    InputError
        For a name that is neither.
    """
    truth = _truth_module()
    if name in truth.EFFECT_KINDS:
        return name
    forms = [kind for kind, cls in truth.EFFECT_KINDS.items() if cls.catalogue_name == name]
    if len(forms) == 1:
        return forms[0]
    known = ", ".join(list(truth.EFFECT_KINDS) + [n for n in registry.catalogue_names()])
    raise InputError(f"unknown effect {name!r} (known: none, {known}, or two joined by '+')", key="--effect")


def effects_of(text):
    """Truth kinds named by ``text``: ``"none"``, one name, or two joined by ``+`` (tuple of str)."""
    if text.strip() == "none":
        return ()
    kinds = tuple(truth_kind(part.strip()) for part in text.split("+"))
    if len(kinds) > 2 or len(set(kinds)) != len(kinds):
        raise InputError(f"give one effect or two different ones joined by '+', got {text!r}", key="--effect")
    return kinds


def _in_catalogue(kinds):
    truth = _truth_module()
    return all(truth.EFFECT_KINDS[kind].catalogue_name != "discovered" for kind in kinds)


def _case(kinds):
    kinds = tuple(kinds)
    return ProofCase("+".join(kinds), kinds, "single" if len(kinds) == 1 else "pair")


def proof_cases(selection=None):
    """The cases of a proof, in run order (nulls, singles, pairs), each once.

    Parameters
    ----------
    selection : sequence of str, optional
        Words (:data:`SELECTION_WORDS`: ``nulls`` -- a white and a coloured null;
        ``singles`` and ``pairs`` -- the kinds and :data:`~hybridsim.synthetic.truth.EFFECT_PAIRS`
        whose truth forms the catalogue can name; ``outside`` -- the out-of-catalogue
        kinds and pairs, which only a ``discovered`` answer names; ``all``), or single
        entries (``none``, ``none/white``, ``none/coloured``, a truth kind or catalogue
        name, ``a+b``).  Default :data:`DEFAULT_SELECTION`.

    Returns
    -------
    list of ProofCase
    """
    truth = _truth_module()
    nulls = [ProofCase("none/white", (), "null", False), ProofCase("none/coloured", (), "null", True)]
    singles = [_case((kind,)) for kind in truth.EFFECT_KINDS]
    pairs = [_case(pair) for pair in truth.EFFECT_PAIRS]
    words = {
        "nulls": nulls,
        "singles": [c for c in singles if _in_catalogue(c.effects)],
        "pairs": [c for c in pairs if _in_catalogue(c.effects)],
        "outside": [c for c in singles + pairs if not _in_catalogue(c.effects)],
    }
    words["all"] = nulls + singles + pairs
    chosen = []
    for entry in (DEFAULT_SELECTION if selection is None else selection):
        entry = entry.strip()
        if entry in words:
            chosen += words[entry]
        elif entry in ("none", "none/white", "none/coloured"):
            chosen += [c for c in nulls if entry == "none" or c.label == entry]
        elif entry:
            chosen.append(_case(effects_of(entry)))
    if not chosen:
        raise InputError("no sets selected", key="--kinds")
    order = {"null": 0, "single": 1, "pair": 2}
    unique = list({case.label: case for case in chosen}.values())
    return sorted(unique, key=lambda case: order[case.category])


def set_seed(seed, label):
    """The generator seed of the set ``label`` in proof seed ``seed`` (a stable int, different for every label)."""
    return int(seed) * 1_000_003 + zlib.crc32(label.encode("utf-8")) % 1_000_003


def _pooled_floor(energies, names):
    """The noise floor pooled like the NRMSE: sqrt(sum of noise energy / sum of force energy) over ``names``."""
    names = [n for n in names if n in energies]
    if not names:
        return None
    return math.sqrt(sum(energies[n]["noise_energy_offset_removed_N2"] for n in names)
                     / sum(energies[n]["force_energy_N2"] for n in names))


def _cross_validation_figures(data):
    """Whatever the diagnosis reports of its cross-validation (keys naming ``cv`` or ``cross``), as it reports it."""
    figures = {key: value for key, value in data.items() if "cv" in key.lower() or "cross" in key.lower()}
    final = data.get("final", {})
    figures.update({f"final.{key}": value for key, value in final.items() if "cv" in key.lower() or "cross" in key.lower()})
    return figures


def _score(case, result, truth):
    """The run's figures from a diagnosis and the truth (opened only now)."""
    expected = sorted(truth["expected_names"])
    named = list(result.missing_physics)
    energies = truth["noise_energy_by_recording"]
    held = list(result.baseline.holdout)
    fitted = [name for name in energies if name not in held]
    floor = _pooled_floor(energies, held)
    floor_fit = _pooled_floor(energies, fitted)
    data = result.to_json()
    run = {
        "category": case.category, "expected": expected, "named": named, "exact": sorted(named) == expected,
        "missing": [n for n in expected if n not in named], "extra": [n for n in named if n not in expected],
        "verdict": result.verdict,
        "nrmse_fit_before": result.baseline.nrmse_fit, "nrmse_fit_after": result.final.nrmse_fit,
        "nrmse_holdout_before": result.baseline.nrmse_holdout, "nrmse_holdout_after": result.final.nrmse_holdout,
        "noise_floor": floor, "noise_floor_fit": floor_fit,
        "holdout_after_to_floor": result.final.nrmse_holdout / floor if floor else None,
        "fit_after_to_floor": result.final.nrmse_fit / floor_fit if floor_fit else None,
        "holdout": held, "cross_validation": _cross_validation_figures(data), "elapsed_s": result.elapsed_s,
        # what the diagnosis tried and why it kept or dropped each (so a wrong answer can be read from prove.json)
        "candidates": [{key: c[key] for key in ("name", "round", "accepted", "passed", "nrmse_holdout", "delta_bic", "nrmse_cv",
                                                         "cv_gain", "cv_sigma", "cv_relative_gain", "cv_gain_kept_share", "dropped") if key in c}
                       for c in data.get("candidates", [])],
    }
    floor_all = _pooled_floor(energies, list(energies))
    for key, value in run["cross_validation"].items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and "nrmse" in key and floor_all:
            run[f"{key}_to_floor"] = value / floor_all
    sizes = {}
    for record in truth["effects"]:
        name = record["catalogue_name"]
        if name in named and "catalogue_size" in record:
            parameter, true_value = record["catalogue_size"]["parameter"], record["catalogue_size"]["true_value"]
            fitted_value = result.final.effects.get(name, {}).get(parameter)
            if fitted_value is not None:
                # the forms differ, so this compares the nearest parameters in meaning, roughly
                sizes[name] = {"parameter": parameter, "fitted": fitted_value, "true": true_value,
                               "error": fitted_value / true_value - 1.0 if true_value else None}
    run["sizes"] = sizes
    if len(sizes) == 1 and case.category == "single":
        (only,) = sizes.values()
        run.update(fitted_size=only["fitted"], true_size=only["true"], size_error=only["error"])
    return run


def _named_set(names):
    return "+".join(sorted(names)) if names else "none"


def _summary(runs, *, generator, seeds, labels, planned, started):
    """``prove.json``'s mapping from the runs so far."""
    confusion = {label: {} for label in labels}
    by_name = {}
    for run in runs:
        found = _named_set(run["named"]) if "error" not in run else "error"
        row = confusion.setdefault(run["concealed"], {})
        row[found] = row.get(found, 0) + 1
        for name in run["expected"] or ["none"]:
            counts = by_name.setdefault(name, {})
            for answer in (run["named"] or ["none"]) if "error" not in run else ["error"]:
                counts[answer] = counts.get(answer, 0) + 1
    rates = {}
    for category in ("single", "pair", "null"):
        chosen = [r for r in runs if r["category"] == category]
        exact = sum(1 for r in chosen if r.get("exact"))
        rates[category] = {"exact": exact, "total": len(chosen), "rate": exact / len(chosen) if chosen else None}
    nulls = [r for r in runs if r["category"] == "null"]
    rates["null"]["false_alarms"] = sum(1 for r in nulls if r["named"])
    right = [r["holdout_after_to_floor"] for r in runs
             if r.get("exact") and r.get("holdout_after_to_floor") is not None and math.isfinite(r["holdout_after_to_floor"])]
    return {"generator": generator, "seeds": seeds, "cases": labels, "planned": planned, "total": len(runs),
            "complete": len(runs) == planned, "correct": sum(1 for r in runs if r.get("exact")),
            "errors": sum(1 for r in runs if "error" in r), "rates": rates,
            "holdout_after_to_floor_where_right": {"max": max(right) if right else None,
                                                   "median": sorted(right)[len(right) // 2] if right else None},
            "confusion": confusion, "confusion_by_name": by_name, "runs": runs,
            "elapsed_s": time.perf_counter() - started}


def _write_json(path, data):
    """Write ``data`` as JSON through a temporary file, so a reader never sees half a file."""
    temporary = path.with_suffix(".json.part")
    temporary.write_text(json.dumps(data, indent=2, default=float) + "\n", encoding="utf-8")
    temporary.replace(path)


def _diagnose_folder(folder):
    """The same call as ``hybridsim diagnose FOLDER`` (peers aside): only the files and the nominal config."""
    from hybridsim.diagnosis import diagnose
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.model.config import load_config

    config = load_config(folder / "config.toml")
    return diagnose(read_recording_set(folder, config=config), config)


def _run_line(index, planned, run):
    head = f"prove [{index}/{planned}] seed {run['seed']} {run['concealed']:44s}"
    if "error" in run:
        return f"{head} -> ERROR {run['error']}"
    mark = "exact" if run["exact"] else "WRONG"
    return (f"{head} -> named {_named_set(run['named']):36s} expected {_named_set(run['expected']):36s} {mark}; "
            f"hold-out {run['nrmse_holdout_before']:.4f} -> {run['nrmse_holdout_after']:.4f} "
            f"({_number(run['holdout_after_to_floor'], '.2f')}x floor {_number(run['noise_floor'], '.4f')}); "
            f"{run['elapsed_s']:.0f} s")


def _number(value, spec):
    return "n/a" if value is None else format(value, spec)


def _print_table(summary):
    print("\nconfusion (rows: concealed, columns: named set)")
    for label, row in summary["confusion"].items():
        cells = ", ".join(f"{answer}: {count}" for answer, count in sorted(row.items())) or "-"
        print(f"  {label:44s} {cells}")
    rates = summary["rates"]
    for category in ("single", "pair", "null"):
        r = rates[category]
        if r["total"]:
            extra = f", {r['false_alarms']} false alarms" if category == "null" else ""
            print(f"{category} sets named exactly: {r['exact']}/{r['total']}{extra}")
    if summary["errors"]:
        print(f"{summary['errors']} runs failed (see prove.json)")


def _run_truth_proof(*, seeds, out, progress, selection, resume, quiet=False):
    from hybridsim.synthetic.truth import write_truth_set

    cases = proof_cases(selection)
    labels = [case.label for case in cases]
    plan = [(seed, case) for seed in range(seeds) for case in cases]
    runs = []
    path = out / "prove.json"
    if resume and path.exists():
        previous = json.loads(path.read_text(encoding="utf-8"))
        runs = [r for r in previous.get("runs", []) if "error" not in r]
    done = {(r["seed"], r["concealed"]) for r in runs}
    started = time.perf_counter()
    # a bar of the sets on stderr in a terminal (quiet: none); the per-set lines stay on stdout
    with Progress(len(plan) - len(done), description="prove", unit="sets", quiet=quiet or not progress,
                  count_lines=False) as bar:
        for index, (seed, case) in enumerate(plan, start=1):
            if (seed, case.label) in done:
                continue
            folder = out / f"seed{seed}_{case.label.replace('/', '_').replace('+', '__')}"
            number = set_seed(seed, case.label)
            run = {"seed": seed, "set_seed": number, "concealed": case.label, "category": case.category,
                   "expected": [], "named": []}
            try:
                truth, _ = write_truth_set(number, folder, effects=case.effects or "none", coloured_noise=case.coloured_noise)
                run.update(expected=sorted(truth["expected_names"]), sample_hz=truth["sample_hz"],
                           time_decimals=truth["time_decimals"], recordings=len(truth["recordings"]),
                           switching_tests=sum(1 for test in truth["plan"] if len(test["switch_times_s"]) > 1),
                           noise={"kind": truth["noise"]["kind"], "correlation": truth["noise"]["force_correlation"],
                                  "force_fraction": truth["noise"]["force_fraction"]},
                           effect_rms_over_noise_rms=truth["effect_rms_over_noise_rms"], effects=truth["effects"])
                if progress:
                    bar.note(f"[{index}/{len(plan)}] seed {seed} {case.label}: diagnosing {run['recordings']} recordings "
                          f"at {run['sample_hz']:g} Hz ({run['switching_tests']} switching, {run['noise']['kind']} noise)")
                result = _diagnose_folder(folder)
                truth = json.loads((out / f"{folder.name}.truth.json").read_text(encoding="utf-8"))  # opened only to score
                run.update(_score(case, result, truth))
            except (InputError, RuntimeError, ArithmeticError, ValueError) as error:
                # one failed set is a finding of the proof, not the end of it (counted and shown in prove.json)
                run.update(error=f"{type(error).__name__}: {' '.join(str(error).split())}", exact=False)
            runs.append(run)
            if progress:
                bar.write(_run_line(index, len(plan), run))
            _write_json(path, _summary(runs, generator="truth", seeds=seeds, labels=labels, planned=len(plan), started=started))
            bar.update(1)
    summary = _summary(runs, generator="truth", seeds=seeds, labels=labels, planned=len(plan), started=started)
    _write_json(path, summary)
    _print_table(summary)
    print(f"\n{summary['correct']}/{summary['total']} named exactly; prove.json in {out}")
    return 0


def _size_note(run):
    return f", size error {run['size_error']:+.1%}" if "size_error" in run else ""


def _run_catalogue_proof(*, seeds, out, progress):
    from hybridsim.synthetic.generator import write_set

    labels = ["none"] + registry.catalogue_names()
    runs = []
    started = time.perf_counter()
    for seed in range(seeds):
        for concealed in labels:
            folder = out / f"{concealed}_seed{seed}"
            write_set(concealed, seed, folder)
            result = _diagnose_folder(folder)
            truth = json.loads((out / f"{folder.name}.truth.json").read_text())  # opened only to score
            named = result.missing_physics
            energies = truth["noise_energy_by_recording"]
            held = result.baseline.holdout
            floor = _pooled_floor(energies, held)
            run = {"seed": seed, "concealed": concealed, "named": named, "verdict": result.verdict,
                   "nrmse_holdout_before": result.baseline.nrmse_holdout, "nrmse_holdout_after": result.final.nrmse_holdout,
                   "noise_floor": floor, "holdout_after_to_floor": result.final.nrmse_holdout / floor,
                   "elapsed_s": result.elapsed_s}
            if concealed != "none" and concealed in named:
                size = registry.get(concealed).size.name
                fitted = result.final.effects[concealed][size]
                run["fitted_size"] = fitted
                run["true_size"] = truth["effect_params"][size]
                run["size_error"] = fitted / run["true_size"] - 1.0
            runs.append(run)
            if progress:
                print(f"prove: seed {seed}, concealed {concealed:16s} -> named {', '.join(named) or 'none':28s} "
                      f"hold-out {run['nrmse_holdout_before']:.4f} -> {run['nrmse_holdout_after']:.4f} "
                      f"(noise floor {run['noise_floor']:.4f}){_size_note(run)}",
                      flush=True)
    confusion = {c: {n: 0 for n in labels} for c in labels}
    for run in runs:
        named = run["named"][0] if run["named"] else "none"
        confusion[run["concealed"]][named] += 1
    correct = sum(1 for r in runs if (r["named"][:1] or ["none"])[0] == r["concealed"])
    summary = {"generator": "catalogue", "seeds": seeds, "runs": runs, "confusion": confusion, "correct": correct,
               "total": len(runs), "elapsed_s": time.perf_counter() - started}
    (out / "prove.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    width = max(len(label) for label in labels)
    print("\nconfusion (rows: concealed, columns: first effect named)")
    print(" " * (width + 2) + " ".join(f"{label[:6]:>6s}" for label in labels))
    for label in labels:
        print(f"{label:>{width}s}  " + " ".join(f"{confusion[label][n]:6d}" for n in labels))
    print(f"\n{correct}/{len(runs)} named correctly; prove.json in {out}")
    return 0


def run_proof(*, seeds=1, out="hybridsim-prove", progress=True, generator=DEFAULT_GENERATOR, selection=None, resume=False,
              quiet=False):
    """Diagnose synthetic sets blind for ``seeds`` seeds; print the confusion table; write ``prove.json``.

    Parameters
    ----------
    seeds : int
        Sets per case.
    out : str or Path
        Output folder (the sets, their truth files, ``prove.json``).
    progress : bool
        Report as each set starts (stderr: the bar's text in a terminal, else a line) and ends (a line).
    quiet : bool
        No bar even in a terminal (the plain lines only).
    generator : {"truth", "catalogue"}
        See the module docstring.
    selection : sequence of str, optional
        The truth generator's cases (:func:`proof_cases`); the catalogue generator takes none.
    resume : bool
        Keep the finished runs of an earlier ``prove.json`` in ``out`` and run only the rest (truth generator).

    Returns
    -------
    int
        Exit status 0.
    """
    if generator not in GENERATORS:
        raise InputError(f"unknown generator {generator!r} (known: {', '.join(GENERATORS)})", key="--generator")
    if int(seeds) < 1:
        raise InputError(f"must be at least 1, got {seeds}", key="--seeds")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if generator == "catalogue":
        if selection is not None or resume:
            raise InputError("--kinds and --resume need --generator truth", key="--generator")
        return _run_catalogue_proof(seeds=int(seeds), out=out, progress=progress)
    return _run_truth_proof(seeds=int(seeds), out=out, progress=progress, selection=selection, resume=resume,
                            quiet=quiet)
