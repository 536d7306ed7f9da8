"""Seed Fig. 14: the response at 1, 2, 3 Hz, 2 kV/mm: the hysteresis at flow reversal grows with frequency."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hybridsim import SineMotion, nominal_config, simulate  # noqa: E402


def main(out="examples/output"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    areas = {}
    for frequency, style in ((1.0, ":"), (2.0, "--"), (3.0, "-")):
        result = simulate(nominal_config(), SineMotion(8e-3, frequency), 2.0, duration_s=2.0 / frequency, dt_s=1e-5)
        last = result.t >= result.loop_window_s[0]
        ax.plot(result.v[last], result.force[last] / 1e3, style, label=f"{frequency:g} Hz")
        areas[frequency] = result.loop_area_J
    ax.set(xlabel="velocity (m/s)", ylabel="force (kN)", title="predicted response at 2 kV/mm, 8 mm")
    ax.grid(alpha=0.3)
    ax.legend()
    path = out / "fig14_frequency_trend.png"
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {path}; loop areas " + ", ".join(f"{f:g} Hz: {a:.3f} J" for f, a in areas.items()))
    return [path]


if __name__ == "__main__":
    main(*sys.argv[1:])
