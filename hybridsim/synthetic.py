"""Synthetic recordings: the seed model (later: with a concealed effect) sampled like a rig.

The generator simulates with **technique 2** (inverse function, RK4) at a fine
step, so a calibration with technique 1 at its own coarser step does not meet
its own discretisation (no "inverse crime").  Noise comes only from a seeded
``numpy.random.default_rng``.
"""

from __future__ import annotations

import numpy as np

from .inputs import SineMotion
from .recordings import Recording, count_cycles
from .solvers import simulate


def synthetic_recording(damper, *, frequency_Hz, amplitude_m, field, duration_s, sample_hz=1000.0, rng=None,
                        force_noise=0.01, displacement_noise=0.0, dt_s=1e-5, name="synthetic.csv", phase_rad=0.0):
    """One sinusoidal test of ``damper`` as a :class:`Recording`.

    Parameters
    ----------
    force_noise : float
        White force noise, as a fraction of the rms force.
    displacement_noise : float
        White displacement noise, as a fraction of the amplitude.
    rng : numpy.random.Generator
        Source of the noise (seeded by the caller).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    result = simulate(damper, SineMotion(amplitude_m, frequency_Hz, phase_rad=phase_rad), field, method="inverse",
                      duration_s=duration_s, dt_s=dt_s, sample_hz=sample_hz)
    force = result.force.copy()
    force += force_noise * np.sqrt(np.mean(force**2)) * rng.standard_normal(force.size)
    x = result.x + displacement_noise * amplitude_m * rng.standard_normal(force.size)
    control = np.asarray(result.field, dtype=float)
    cycles = count_cycles(result.t, x)
    return Recording(
        path=name, t_s=result.t.copy(), x_m=x, force_N=force, control=control, control_unit=damper.control_unit,
        temperature_K=None, metadata={"frequency_Hz": repr(frequency_Hz)}, sample_interval_s=1.0 / sample_hz,
        cycles=float(cycles),
    )
