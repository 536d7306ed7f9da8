"""The noise battery of docs/notes.md ("A noise model blind to the motion harmonics"): the synchronous-energy
ratio on noise alone and on noise plus a small cycle-repeating structure, old estimator beside new.

Run: ``PYTHONPATH=. python docs/noise/battery.py`` (about a minute).  Every recording is drawn from
``numpy.random.default_rng(seed)``: motion 0.8 to 5 Hz, 500 Hz to 3 kHz sampling, 2 to 20 motion
cycles (non-integer), noise white, AR(1) (lag-1 0.9 to 0.995, started stationary) or their sum.
A set is ten recordings pooled as :func:`hybridsim.diagnosis.noise.coloured_structure_ratio`
pools them.
"""

import math
import sys
from pathlib import Path

import numpy as np

from hybridsim.diagnosis.noise import synchronous_energy, synchronous_energy_whole_fit

# the same noise kinds as the unbiasedness test draws: one definition, in the test
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from test_noise_model import _noise as draw_noise  # noqa: E402

KINDS = ("white", "ar1", "white+ar1")


def draw_recording(rng, kind, cycles_range=(2.0, 20.0)):
    """(noise, cycles per sample, phase per sample) of one recording."""
    frequency = rng.uniform(0.8, 5.0)
    rate = rng.uniform(500.0, 3000.0)
    cycles = rng.uniform(*cycles_range)
    size = int(cycles / frequency * rate)
    return draw_noise(rng, kind, size), frequency / rate


def pooled(parts):
    energy = sum(e for e, _ in parts)
    count = sum(c for _, c in parts)
    return math.sqrt(energy / count)


def structure(kind_of_structure, cycles_per_sample, size, amplitude):
    phase = 2.0 * np.pi * cycles_per_sample * np.arange(size)
    if kind_of_structure == "square":  # a Coulomb friction: sign of the velocity
        return amplitude * np.sign(np.cos(phase))
    return amplitude * np.sin(phase) ** 3  # a cubic stiffening: x^3


def run(sets=40, recordings=10, seed=20, cycles_range=(2.0, 20.0), extra=None):
    rng = np.random.default_rng(seed)
    rows = {}
    for kind in KINDS:
        old, new = [], []
        for _ in range(sets):
            parts_old, parts_new = [], []
            for _ in range(recordings):
                noise, cps = draw_recording(rng, kind, cycles_range)
                if extra is not None:
                    noise = noise + extra(cps, noise.size)
                parts_old.append(synchronous_energy_whole_fit(noise, cps))
                parts_new.append(synchronous_energy(noise, cps))
            old.append(pooled(parts_old))
            new.append(pooled(parts_new))
        rows[kind] = (np.array(old), np.array(new))
    return rows


def show(title, rows):
    print(f"\n{title}")
    print("| noise | old mean | old sd | old min-max | new mean | new sd | new min-max |")
    print("|---|---|---|---|---|---|---|")
    for kind, (old, new) in rows.items():
        print(f"| {kind} | {old.mean():.3f} | {old.std(ddof=1):.3f} | {old.min():.2f}-{old.max():.2f} "
              f"| {new.mean():.3f} | {new.std(ddof=1):.3f} | {new.min():.2f}-{new.max():.2f} |")


if __name__ == "__main__":
    sets = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    show("noise alone, 2-20 cycles", run(sets))
    show("noise alone, 2-3 cycles", run(sets, cycles_range=(2.0, 3.0), seed=21))
    for name, amplitude in (("square", 0.1), ("square", 0.3), ("cubic", 0.3), ("cubic", 1.0)):
        show(f"noise + {name} wave of amplitude {amplitude} x noise rms, 2-20 cycles",
             run(sets // 2, seed=22, extra=lambda cps, size, n=name, a=amplitude: structure(n, cps, size, a)))
