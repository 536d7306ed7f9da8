"""``hybridsim prove``: the diagnosis run blind on synthetic sets with each effect (or none) concealed.

For every seed and every concealed effect (and ``none``) a set is written with
:func:`hybridsim.synthetic.generator.write_set`; the diagnosis reads only the set's files
and its nominal ``config.toml``; the truth file beside the set is opened only
afterwards, to score the answer.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from hybridsim import effects as registry
from hybridsim.progress import Progress


def _size_note(run):
    return f", size error {run['size_error']:+.1%}" if "size_error" in run else ""


def run_proof(*, seeds=1, out="hybridsim-prove", progress=True, quiet=False):
    """Diagnose every effect and none for ``seeds`` seeds; print the confusion table; write ``prove.json``.

    ``progress``: a line per set on stdout, and in a terminal a bar of the sets on
    stderr with the time left (``quiet``: no bar, the lines only).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    labels = ["none"] + registry.catalogue_names()
    runs = []
    started = time.perf_counter()
    with Progress(seeds * len(labels), description="prove", unit="sets", quiet=quiet or not progress,
                  count_lines=False) as bar:
        for seed in range(seeds):
            for concealed in labels:
                if bar.shows_bar:
                    bar.note(f"diagnosing seed {seed}, {concealed} concealed")
                run = _prove_one(out, seed, concealed)
                runs.append(run)
                if progress:
                    named = run["named"]
                    bar.write(f"prove: seed {seed}, concealed {concealed:16s} -> named {', '.join(named) or 'none':28s} "
                              f"hold-out {run['nrmse_holdout_before']:.4f} -> {run['nrmse_holdout_after']:.4f} "
                              f"(noise floor {run['noise_floor']:.4f}){_size_note(run)}")
                bar.update(1)
    # a column for the open vocabulary's term too: the diagnosis may name it, no set conceals it by that name
    columns = labels + ["discovered"]
    confusion = {c: {n: 0 for n in columns} for c in labels}
    for run in runs:
        named = run["named"][0] if run["named"] else "none"
        confusion[run["concealed"]][named] += 1
    correct = sum(1 for r in runs if (r["named"][:1] or ["none"])[0] == r["concealed"])
    summary = {"seeds": seeds, "runs": runs, "confusion": confusion, "correct": correct, "total": len(runs),
               "elapsed_s": time.perf_counter() - started}
    (out / "prove.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    width = max(len(label) for label in labels)
    print("\nconfusion (rows: concealed, columns: first effect named)")
    print(" " * (width + 2) + " ".join(f"{label[:6]:>6s}" for label in columns))
    for label in labels:
        print(f"{label:>{width}s}  " + " ".join(f"{confusion[label][n]:6d}" for n in columns))
    print(f"\n{correct}/{len(runs)} named correctly; prove.json in {out}")
    return 0


def _prove_one(out, seed, concealed):
    """Write the set with ``concealed`` hidden (seed ``seed``), diagnose it blind, score it: the run's record."""
    from hybridsim.model.config import load_config
    from hybridsim.diagnosis import diagnose
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.synthetic.generator import write_set

    folder = out / f"{concealed}_seed{seed}"
    write_set(concealed, seed, folder)
    config = load_config(folder / "config.toml")
    result = diagnose(read_recording_set(folder, config=config), config)
    truth = json.loads((out / f"{folder.name}.truth.json").read_text())  # opened only to score
    named = result.missing_physics
    energies = truth["noise_energy_by_recording"]
    held = result.baseline.holdout
    floor = (sum(energies[n]["noise_energy_offset_removed_N2"] for n in held) / sum(energies[n]["force_energy_N2"] for n in held)) ** 0.5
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
    return run
