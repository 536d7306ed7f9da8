"""``hybridsim demo``: the whole story on built-in data.

1. The seed's damper functions (Fig. 10).
2. Both techniques and the SciPy reference on the seed's conditions (8 mm,
   2 Hz, 2 kV/mm) and on the Fig. 19 field steps (0 <-> 4 kV/mm at 4 Hz):
   they agree, and the table says by how much.
3. A built-in recording set (made by the package's generator, seed 0, with seal
   friction concealed and the seed's parameter errors) is calibrated and
   diagnosed blind: the mismatch is located, the missing physics named,
   modelled and fitted, and the hold-out error before and after is reported.
   The demo runs one forward round of the search with the two best-ranked
   candidates refitted (:data:`DEMO_ROUNDS`, :data:`DEMO_SHORTLIST`): the
   concealed effect and a rival that the acceptance rule rejects.
   ``hybridsim diagnose`` searches further (two rounds of three); on this set
   its second round accepts nothing, so the named physics and the NRMSE before
   and after are the same, and the demo skips its refits (each a full fit of
   every parameter with another effect on, 1.5-5x the seed path's cost per
   step) for time.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

DEMO_EFFECT = "seal_friction"
DEMO_SEED = 0
#: Forward rounds and candidates refitted per round in the demo's diagnosis (see the module docstring).
DEMO_ROUNDS = 1
DEMO_SHORTLIST = 2


def run_demo(*, out="hybridsim-demo"):
    """Run the demo, write figures and ``summary.md`` into ``out``, return 0.

    On an empty numba cache with a core to spare, a child process compiles
    the lock kernel's hooks' loop while the demo compiles and runs the seed
    model's (:mod:`hybridsim.app.warm`); the demo waits for it before its
    recording set, the first run with an effect on.
    """
    from hybridsim.app import warm

    started = time.perf_counter()
    print("hybridsim demo: the electrorheological long-stroke damper model (Sims et al.)")
    with warm.head_start(report=lambda line: print(f"  {line}")) as head_start:
        return _run_demo(out, started, head_start)


def _run_demo(out, started, head_start=None):
    import numpy as np

    from hybridsim.model.config import nominal_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion
    from hybridsim.plots import plot_damper_functions
    from hybridsim.simulation.methods import compare

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = nominal_config()
    damper = config.damper()
    print(f"  nominal rig: c = {damper.damping_N_s_m:.0f} N s/m, k = {damper.stiffness_N_m:.3g} N/m, "
          f"m = {damper.mass_kg:.2f} kg, F_y(2 kV/mm) = {float(damper.yield_force(2.0)):.0f} N")
    plot_damper_functions(damper, out / "fig10_damper_functions.png")

    cases = [
        ("seed conditions: 8 mm, 2 Hz, 2 kV/mm", SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0), 1.0, "loops_2Hz_2kVmm.png"),
        ("Fig. 19 field steps: 8 mm, 4 Hz, 0 <-> 4 kV/mm", SineMotion(8e-3, 4.0),
         FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.5), 1.5, "field_steps_4Hz.png"),
    ]
    rows = []
    for title, motion, field, duration, figure in cases:
        both = compare(config, motion, field, duration_s=duration, dt_s=1e-5)
        both.plot(out / figure)
        reference = both.reference
        rows.append({
            "case": title,
            "loop_area_lock_J": both.lock.loop_area_J,
            "loop_area_inverse_J": both.inverse.loop_area_J,
            "loop_area_reference_J": reference.loop_area_J,
            "loop_area_rel_diff": both.loop_area_rel_diff,
            "force_max_abs_diff_N": both.force_max_abs_diff_N,
            "lock_vs_reference_force_N": float(np.max(np.abs(both.lock.force - reference.force))),
            "events": len(both.lock.events),
            "lock_ns_per_step": both.lock.elapsed_s / both.lock.steps * 1e9,
            "inverse_ns_per_step": both.inverse.elapsed_s / both.inverse.steps * 1e9,
        })
        print(f"  {title}:")
        print(f"    loop area  lock {both.lock.loop_area_J:.8g} J   inverse {both.inverse.loop_area_J:.8g} J   "
              f"reference {reference.loop_area_J:.8g} J")
        print(f"    lock vs inverse: loop area {both.loop_area_rel_diff:.1e} relative, force max |diff| "
              f"{both.force_max_abs_diff_N:.2e} N; {len(both.lock.events)} mode changes")

    lines = ["# hybridsim demo", "", "Both numerical techniques of the seed and a SciPy reference, on the nominal rig.", "",
             "| case | loop area, lock (J) | inverse (J) | reference (J) | lock vs inverse | max force diff (N) |",
             "|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['case']} | {row['loop_area_lock_J']:.8g} | {row['loop_area_inverse_J']:.8g} | "
                     f"{row['loop_area_reference_J']:.8g} | {row['loop_area_rel_diff']:.1e} | {row['force_max_abs_diff_N']:.2e} |")
    lines += ["", "Figures: fig10_damper_functions.png, loops_2Hz_2kVmm.png, field_steps_4Hz.png", ""]

    from hybridsim.model.config import load_config
    from hybridsim.diagnosis.pipeline import diagnose, write_report
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.synthetic.generator import write_set

    recordings_dir = out / "recordings"
    if head_start is not None:
        head_start.wait_for_hooks()  # the set's concealed effect runs on the hooks' loop
    write_set(DEMO_EFFECT, DEMO_SEED, recordings_dir, truth_path=out / "recordings.truth.json")
    config = load_config(recordings_dir / "config.toml")
    recordings = read_recording_set(recordings_dir, config=config)
    print(f"  recording set: {len(recordings)} tests in {recordings_dir} (the diagnosis reads only these and config.toml)")
    result = diagnose(recordings, config, rounds=DEMO_ROUNDS, shortlist=DEMO_SHORTLIST)
    _, report_path = write_report(result, out / "diagnosis")
    where = ", ".join(f"{m['regime']} ({m['share']:.0%} of the residual in {m['time_share']:.0%} of the time)"
                      for m in result.location["mismatch"][:2]) or "spread over the whole cycle"
    print(f"    calibrated seed model: NRMSE fit {result.baseline.nrmse_fit:.4f}, hold-out {result.baseline.nrmse_holdout:.4f}; "
          f"residual {result.location['structure']['rms_to_white_floor']:.2f}x the white-noise floor")
    print(f"    mismatch located: {where}")
    print(f"    {result.verdict}")
    for name in result.missing_physics:
        values = ", ".join(f"{k.split('.')[-1]} = {v:.4g}" for k, v in result.final.params.items() if k.startswith(f"effects.{name}."))
        print(f"    modelled and fitted: {name} ({values})")
    print(f"    NRMSE after: fit {result.final.nrmse_fit:.4f}, hold-out {result.final.nrmse_holdout:.4f}")
    print(f"    report: {report_path}")
    lines += ["## Diagnosis of the built-in recording set", "", f"Verdict: {result.verdict}.", "",
              f"NRMSE hold-out {result.baseline.nrmse_holdout:.4f} -> {result.final.nrmse_holdout:.4f}; "
              "full report in diagnosis/report.md.", ""]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    print(f"  wrote {out}/summary.md, summary.json and figures ({time.perf_counter() - started:.1f} s)")
    return 0
