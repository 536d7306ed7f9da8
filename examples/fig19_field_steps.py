"""Seed Figs. 19-20: the response to field steps 0 <-> 4 kV/mm at 4 Hz (on one cycle, off one), and a zoom."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hybridsim import FieldSchedule, SineMotion, compare, nominal_config  # noqa: E402


def main(out="examples/output"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    schedule = FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.5)
    both = compare(nominal_config(), SineMotion(8e-3, 4.0), schedule, with_reference=False, duration_s=1.5, dt_s=1e-5)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5))
    for result, style, label in ((both.lock, "-", "technique 1"), (both.inverse, "--", "technique 2")):
        axes[0].plot(result.t, result.force / 1e3, style, lw=1, label=label)
        zoom = (result.t > 0.95) & (result.t < 1.1)
        axes[1].plot(result.t[zoom], result.force[zoom] / 1e3, style, lw=1, label=label)
    ax2 = axes[0].twinx()
    ax2.step(both.lock.t, both.lock.field, "k:", where="post", lw=0.8)
    ax2.set_ylabel("field (kV/mm)")
    axes[0].set(xlabel="time (s)", ylabel="force (kN)", title="Fig. 19: field steps 0 <-> 4 kV/mm, 4 Hz, 8 mm")
    axes[1].set(xlabel="time (s)", ylabel="force (kN)", title="Fig. 20: zoom on the switch-on at 1.0 s")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    path = out / "fig19_20_field_steps.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"wrote {path}; lock vs inverse loop area difference {both.loop_area_rel_diff:.2e}")
    return [path]


if __name__ == "__main__":
    main(*sys.argv[1:])
