"""Seed Figs. 12, 13, 15, 17: predicted force/velocity and force/displacement loops.

8 mm amplitude; 1, 2 and 3 Hz; 0 and 2 kV/mm; nominal rig ("manufacturer's data").
Technique 1 (lock logic) solid, technique 2 (inverse function) dashed.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hybridsim import FieldSchedule, SineMotion, compare, nominal_config  # noqa: E402

CASES = [("fig12", 1.0, 0.0), ("fig13", 1.0, 2.0), ("fig15", 2.0, 2.0), ("fig17", 3.0, 2.0)]


def main(out="examples/output"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, frequency, field in CASES:
        both = compare(nominal_config(), SineMotion(8e-3, frequency), FieldSchedule.constant(field),
                       with_reference=False, duration_s=2.0 / frequency, dt_s=1e-5)
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        last = both.lock.t >= both.lock.loop_window_s[0]
        for result, style, label in ((both.lock, "-", "technique 1 (lock logic)"), (both.inverse, "--", "technique 2 (inverse)")):
            axes[0].plot(result.v[last], result.force[last] / 1e3, style, label=label)
            axes[1].plot(result.x[last] * 1e3, result.force[last] / 1e3, style, label=label)
        axes[0].set(xlabel="velocity (m/s)", ylabel="force (kN)", title=f"(a) force/velocity, {frequency:g} Hz, {field:g} kV/mm")
        axes[1].set(xlabel="displacement (mm)", ylabel="force (kN)", title=f"(b) force/displacement; loop {both.lock.loop_area_J:.2f} J")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"{name}_{frequency:g}Hz_{field:g}kVmm.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        print(f"wrote {path}: loop area lock {both.lock.loop_area_J:.6g} J, inverse {both.inverse.loop_area_J:.6g} J")
        paths.append(path)
    return paths


if __name__ == "__main__":
    main(*sys.argv[1:])
