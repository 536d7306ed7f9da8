"""The synchronous-energy ratio of the recalibrated seed model's residual (the diagnosis's baseline), old
estimator beside new, on truth-generator nulls, the out-of-catalogue sets and the measured MR set.

Run: ``NUMBA_NUM_THREADS=1 PYTHONPATH=. python docs/noise/baselines.py [SEEDS] [--outside | --mr FOLDER]``
(FOLDER: the 25 measured tests, ``../shared/data/real/mr_damper_utfsm`` from the main checkout; a set's
baseline fit takes tens of seconds).  The sets are those of ``hybridsim prove`` (same set seeds).
"""

import math
import sys
import tempfile
from pathlib import Path

from hybridsim.diagnosis.noise import synchronous_energy, synchronous_energy_whole_fit
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.preparation import prepare_all
from hybridsim.fitting.recordings import read_recording_set
from hybridsim.model.config import load_config
from hybridsim.synthetic.proof import set_seed
from hybridsim.synthetic.truth import write_truth_set

MR_CONFIG = Path(__file__).resolve().parents[2] / "hybridsim" / "data" / "mr_lumped_default.toml"


def ratios(folder, config):
    prepared = prepare_all(read_recording_set(folder, config=config))
    fit = fit_recordings(prepared, config)
    result = []
    for energy in (synchronous_energy_whole_fit, synchronous_energy):
        parts = [energy(p.residual_N(fit.forces[p.name]), p.recording.frequency_Hz * p.recording.sample_interval_s)
                 for p in prepared]
        result.append(math.sqrt(sum(e for e, _ in parts) / sum(c for _, c in parts)))
    return result


def main():
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 10
    if "--mr" in sys.argv:
        old, new = ratios(Path(sys.argv[sys.argv.index("--mr") + 1]), load_config(MR_CONFIG))
        print(f"| measured MR (25 tests) | {old:.3f} | {new:.3f} |", flush=True)
        return
    labels = [("none/white", "none", False), ("none/coloured", "none", True)]
    if "--outside" in sys.argv:
        labels = [("free_play", "free_play", None), ("stroke_end_friction", "stroke_end_friction", None)]
    with tempfile.TemporaryDirectory() as scratch:
        for seed in range(seeds):
            for label, effects, coloured in labels:
                folder = Path(scratch) / f"seed{seed}_{label.replace('/', '_')}"
                truth, _ = write_truth_set(set_seed(seed, label), folder, effects=effects, coloured_noise=coloured)
                old, new = ratios(folder, load_config(folder / "config.toml"))
                noise = truth["noise"]
                print(f"| {seed} | {label} | {noise['kind']} {noise['force_correlation']:.3f} | {truth['sample_hz']:g} "
                      f"| {len(truth['recordings'])} | {old:.3f} | {new:.3f} |", flush=True)


if __name__ == "__main__":
    main()
