"""Small hand-built recording sets of the independent truth generator, for the cross-validated selection tests.

Ten short tests at 1 kHz (three motion cycles at 3 to 5 Hz each): nine at constant fields (0 to 3 kV/mm) and one
field-switching test, so only one recording can show a field lag.  The physics is
:mod:`hybridsim.synthetic.truth`'s (none of the package's force laws); the force noise is AR(1).
"""

import math

import numpy as np
from scipy.signal import lfilter

from hybridsim.fitting.recordings import write_recording
from hybridsim.model.config import nominal_config
from hybridsim.synthetic.truth import SlewLimitedFieldLag, TestSpec, TrueBase, TruthModel, simulate_truth, step_for

SAMPLE_HZ = 1000.0
#: (frequency Hz, amplitude m, constant field kV/mm) of the nine constant-field tests.
CONSTANT_TESTS = ((3.37, 8e-3, 0.0), (4.43, 6e-3, 0.0), (3.91, 9e-3, 1.0), (4.87, 7e-3, 1.0), (3.53, 10e-3, 2.0),
                  (4.61, 8e-3, 2.0), (3.73, 7e-3, 3.0), (4.17, 6e-3, 3.0), (4.19, 9e-3, 1.5))
CYCLES = 3.0


def plan(switching_share=1.0, switching_cycles=CYCLES):
    """The ten :class:`TestSpec` (the switching test last: 0 <-> 3 kV/mm square, 0.1 s half period).

    ``switching_share``: the switches fall in this first share of the switching test, its field
    held after them (1: switches throughout); ``switching_cycles``: its length in motion cycles."""
    tests = []
    for index, (frequency, amplitude, field) in enumerate(CONSTANT_TESTS):
        duration = math.floor(CYCLES / frequency * SAMPLE_HZ) / SAMPLE_HZ
        tests.append(TestSpec(f"{index + 1:02d}_{frequency:.3f}Hz_{field:.2f}kVmm.csv", frequency, amplitude, 0.3 * index,
                              duration, (0.0,), (field,)))
    frequency = 3.07
    duration = math.floor(switching_cycles / frequency * SAMPLE_HZ) / SAMPLE_HZ
    times = tuple(np.arange(0.0, switching_share * duration, 0.1))
    tests.append(TestSpec(f"10_{frequency:.3f}Hz_square_switching.csv", frequency, 8e-3, 0.7, duration, times,
                          tuple(3.0 if i % 2 == 0 else 0.0 for i in range(len(times)))))
    return tuple(tests)


def write_lag_set(folder, *, lag_s=5e-3, noise_fraction=0.01, correlation=0.95, seed=1, others=(), switching_share=1.0,
                  switching_cycles=CYCLES):
    """Write the set (and the nominal ``config.toml``) into ``folder``; ``lag_s = None`` conceals no lag.

    ``switching_share``, ``switching_cycles``: as :func:`plan`.
    ``others``: further truth effects concealed beside the lag (``hybridsim.synthetic.truth`` instances).
    Returns the nominal config.  The true base is the nominal one with the seed's kind of errors
    (viscosity 0.5x, stiffness 0.3x, yield 1.2x).
    """
    rng = np.random.default_rng(seed)
    nominal = nominal_config()
    damper = nominal.damper()
    base = TrueBase(damping_N_s_m=0.5 * damper.damping_N_s_m, stiffness_N_m=0.3 * damper.stiffness_N_m,
                    yield_force_coeff_N=1.2 * damper.yield_force_coeff_N, yield_exponent=damper.yield_exponent,
                    mass_kg=damper.mass_kg)
    # a slew limit far above what a 5 ms lag asks for: the lag alone is concealed
    effects = () if lag_s is None else (SlewLimitedFieldLag(time_constant_s=lag_s, slew_rate_N_per_s=1e9),)
    model = TruthModel(base, effects + tuple(others))
    folder.mkdir(parents=True, exist_ok=True)
    for test in plan(switching_share, switching_cycles):
        times = np.arange(int(math.floor(test.duration_s * SAMPLE_HZ + 1e-9)) + 1) / SAMPLE_HZ
        trace = simulate_truth(model, test, sample_times_s=times, max_step_s=step_for(SAMPLE_HZ))
        white = rng.standard_normal(times.size)
        coloured = lfilter([math.sqrt(1.0 - correlation**2)], [1.0, -correlation], white[1:], zi=[correlation * white[0]])[0]
        noise = noise_fraction * float(np.sqrt(np.mean(trace.force_N**2))) * np.concatenate([white[:1], coloured])
        force = trace.force_N + noise + float(rng.uniform(-10.0, 10.0))
        x = trace.x_m + 2e-3 * test.amplitude_m * rng.standard_normal(times.size)
        write_recording(folder / test.name, np.round(times, 3), x, force, trace.control_kV_mm,
                        metadata={"frequency_Hz": f"{test.frequency_Hz:.6g}"})
    nominal.save(folder / "config.toml")
    return nominal
