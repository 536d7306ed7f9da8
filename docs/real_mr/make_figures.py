"""The measured MR damper (../shared/data/real/): the recalibrated seed model and where its residual lies.

Writes ``docs/real_mr/`` figures: the worst recording's overlay and the residual map over cycle
phase and regime (the diagnosis's step 2, "locate").  Usage::

    python docs/real_mr/make_figures.py [DATA_DIR] [OUT_DIR]
"""

import sys
from pathlib import Path

from hybridsim.fitting.calibration import fit_recordings, prepare_recording
from hybridsim.model.config import load_config
from hybridsim.diagnosis.pipeline import locate
from hybridsim.plots import plot_recording_overlay, plot_residual_map
from hybridsim.fitting.recordings import read_recording_set

ROOT = Path(__file__).resolve().parent.parent.parent


class _Located:
    """What the residual map reads from a diagnosis: its location step."""

    def __init__(self, location):
        self.location = location


def main(data=ROOT.parent / "shared" / "data" / "real" / "mr_damper_utfsm", out=ROOT / "docs" / "real_mr"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(ROOT / "hybridsim" / "data" / "mr_lumped_default.toml")
    recordings = read_recording_set(data, config=config)
    fit = fit_recordings(recordings, config)
    prepared = [prepare_recording(r) for r in recordings]
    location = locate(fit, prepared)
    plot_residual_map(_Located(location), out / "residual_map.png")
    for name in (max(fit.nrmse, key=fit.nrmse.get), min(fit.nrmse, key=fit.nrmse.get)):
        p = next(p for p in prepared if p.name == name)
        plot_recording_overlay(p.recording, fit.forces[name], out / f"{Path(name).stem}.png", mask=p.mask,
                               title=f"{name}: recalibrated seed model (NRMSE {fit.nrmse[name]:.3f})", label="seed model")
    print(f"NRMSE fit {fit.nrmse_fit:.4f}, hold-out {fit.nrmse_holdout:.4f}; residual {location['structure']['rms_to_white_floor']:.2f}x "
          f"the white floor; figures in {out}")
    print("concentrated in: " + ", ".join(f"{m['regime']} ({m['share']:.0%} of the energy in {m['time_share']:.0%} of the time)"
                                          for m in location["mismatch"]))
    print("params", {k: round(v, 4) for k, v in fit.params.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
