"""White-noise displacement tests of an MR damper with its on/off command voltage logged beside F and x.

The set issue 14 describes (a rig's raw export): band-limited white-noise
displacement, a two-level command (0 or 2.25 V) switched at random no faster
than every ~50 ms and logged with a few mV of noise at every sample, 3 kHz,
coloured force noise, and the yield force following the command through a
concealed first-order lag of about 8 ms.  The physics is the generator's own
(:mod:`hybridsim.synthetic.multisine_kernel`, on the truth kernel's spring and
valve): nothing here imports the effect catalogue's force laws, so the diagnosis
cannot meet its own code.  ``numpy.random.default_rng(seed)`` is the only randomness.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from hybridsim.errors import InputError
from hybridsim.synthetic import multisine_kernel as kernel
from hybridsim.synthetic import truth_kernel

#: The nominal config handed to the diagnosis beside the set (lumped, volts): a bought damper's
#: generic starting point, deliberately off the truth (the fit updates every value).
NOMINAL_TOML = """[meta]
description = "generic starting point for an MR damper driven in volts (lumped form): the fit updates every value"

[lumped]
damping_N_s_m = 1000.0
yield_force_coeff_N = 300.0
yield_exponent = 1.0
control_unit = "V"
stiffness_N_m = 1.0e6
mass_kg = 0.0
control_max = 5.0
"""


@dataclass(frozen=True)
class WhiteNoisePlan:
    """What the rig did and what the damper is (the truth; never written into the set).

    Attributes are in SI units; the command is in volts.
    """

    recordings: int = 4
    duration_s: float = 6.0
    sample_hz: float = 3000.0
    displacement_rms_m: float = 3e-3
    band_Hz: tuple = (0.5, 12.0)
    components: int = 60
    command_on_V: float = 2.25
    command_noise_V: float = 3e-3
    min_dwell_s: float = 0.05
    mean_extra_dwell_s: float = 0.15
    damping_N_s_m: float = 1500.0
    yield_force_coeff_N: float = 450.0   # per volt: F_y = 1012 N at 2.25 V
    stiffness_N_m: float = 3e5
    lag_time_constant_s: float = 8e-3    # 0: no lag concealed
    lag_slew_N_per_s: float = 1e12       # effectively unlimited: a plain first-order lag
    white_force_fraction: float = 0.005
    coloured_force_fraction: float = 0.01
    coloured_correlation: float = 0.95
    displacement_noise_m: float = 5e-6
    force_offset_N: float = 8.0
    substeps: int = 16                   # RK4 steps per sample interval (21 us at 3 kHz)

    def __post_init__(self):
        if self.recordings < 1 or self.duration_s <= 0.0 or self.sample_hz <= 0.0 or self.substeps < 1:
            raise InputError("a white-noise plan needs >= 1 recording, a positive duration, rate and substeps", key="plan")
        low, high = self.band_Hz
        if not 0.0 < low < high < 0.5 * self.sample_hz:
            raise InputError(f"band {self.band_Hz} Hz must lie in (0, Nyquist)", key="band_Hz")
        if self.min_dwell_s * self.sample_hz < 4:
            raise InputError("the command must dwell at least 4 samples", key="min_dwell_s")


def _multisine(rng, plan):
    """(amplitudes m, angular rates rad/s, phases rad): a flat spectrum over the band, scaled to the rms."""
    low, high = plan.band_Hz
    frequencies = np.linspace(low, high, plan.components) * (1.0 + 0.01 * rng.uniform(-1.0, 1.0, plan.components))
    phases = rng.uniform(0.0, 2.0 * math.pi, plan.components)
    amplitudes = np.full(plan.components, plan.displacement_rms_m * math.sqrt(2.0 / plan.components))
    return amplitudes, 2.0 * math.pi * frequencies, phases


def _command(rng, plan, n):
    """The true two-level command on the sample clock, V, shape (n,): random dwells of at least ``min_dwell_s``."""
    command = np.empty(n)
    index, level = 0, float(rng.integers(2)) * plan.command_on_V
    while index < n:
        dwell = int(math.ceil((plan.min_dwell_s + rng.exponential(plan.mean_extra_dwell_s)) * plan.sample_hz))
        command[index:index + dwell] = level
        index += dwell
        level = plan.command_on_V - level
    return command


def _ar1(rng, n, correlation):
    """Unit-variance stationary AR(1) noise."""
    from scipy.signal import lfilter

    white = rng.standard_normal(n)
    rest, _ = lfilter([math.sqrt(1.0 - correlation**2)], [1.0, -correlation], white[1:], zi=[correlation * white[0]])
    return np.concatenate([white[:1], rest])


def simulate_white_noise_test(plan, amplitudes, omegas, phases, command_V):
    """The noise-free true force (N), displacement (m) and yield force (N) at the samples of one test."""
    n = command_V.size
    t = np.arange(n) / plan.sample_hz
    spring = np.zeros(truth_kernel.N_PARAMS)
    spring[truth_kernel.P_STIFFNESS] = plan.stiffness_N_m
    constants = np.zeros(kernel.N_CONSTANTS)
    constants[kernel.C_DAMPING] = plan.damping_N_s_m
    constants[kernel.C_LAG_TIME] = plan.lag_time_constant_s
    constants[kernel.C_LAG_SLEW] = plan.lag_slew_N_per_s
    commands = np.ascontiguousarray(plan.yield_force_coeff_N * command_V)
    x0 = float(np.sum(amplitudes * np.sin(phases)))
    state = np.array([x0, commands[0]])  # the spring relaxed at the first sample, as the calibration assumes
    force, x, yield_force = np.empty(n), np.empty(n), np.empty(n)
    status = kernel.run_multisine_truth(t, commands, amplitudes, omegas, phases, spring, constants, plan.substeps,
                                        state, force, x, yield_force, np.zeros((10, max(2, amplitudes.size))))
    if status != truth_kernel.STATUS_OK:
        raise RuntimeError("true-model integration of a white-noise test stopped with a non-finite state")
    return t, force, x, yield_force


def make_white_noise_set(seed, plan=None):
    """Draw the recordings of a white-noise set.

    Returns
    -------
    recordings : list of (file name, t s, x m, F N, U V) tuples
        What the rig logs: the command with its noise at every sample.
    truth : dict
        The plan, the seed and the noise floor (written beside the set, never in it).
    """
    plan = plan or WhiteNoisePlan()
    rng = np.random.default_rng(seed)
    n = int(round(plan.duration_s * plan.sample_hz)) + 1
    recordings, floors, energies = [], [], {}
    for index in range(plan.recordings):
        amplitudes, omegas, phases = _multisine(rng, plan)
        command = _command(rng, plan, n)
        t, clean, x, _ = simulate_white_noise_test(plan, amplitudes, omegas, phases, command)
        rms = float(np.sqrt(np.mean(clean**2)))
        noise = (plan.white_force_fraction * rms * rng.standard_normal(n)
                 + plan.coloured_force_fraction * rms * _ar1(rng, n, plan.coloured_correlation))
        force = clean + noise + plan.force_offset_N
        measured_x = x + plan.displacement_noise_m * rng.standard_normal(n)
        logged_command = command + plan.command_noise_V * rng.standard_normal(n)
        floors.append(float(np.std(noise) / rms))
        name = f"white_noise_{index + 1}.csv"
        energies[name] = {"noise_energy_N2": float(np.sum((noise + plan.force_offset_N) ** 2)),
                          "noise_energy_offset_removed_N2": float(np.sum((noise - noise.mean()) ** 2)),
                          "force_energy_N2": float(np.sum(force**2))}
        recordings.append((name, t, measured_x, force, logged_command))
    truth = {"generator": "hybridsim.synthetic.white_noise", "seed": int(seed), "plan": asdict(plan),
             "expected_names": ["field_lag"] if plan.lag_time_constant_s > 0.0 else [],
             "noise_floor_nrmse": float(np.sqrt(np.mean(np.square(floors)))),
             "noise_energy_by_recording": energies,
             "recordings": [r[0] for r in recordings]}
    return recordings, truth


def white_noise_recordings(seed, plan=None):
    """The set as :class:`~hybridsim.fitting.recordings.Recording` objects (in memory) and its truth."""
    from hybridsim.fitting.recordings import Recording, count_cycles

    plan = plan or WhiteNoisePlan()
    drawn, truth = make_white_noise_set(seed, plan)
    recordings = [Recording(path=name, t_s=t, x_m=x, force_N=force, control=command, control_unit="V",
                            temperature_K=None, metadata={}, sample_interval_s=1.0 / plan.sample_hz,
                            cycles=float(count_cycles(t, x)))
                  for name, t, x, force, command in drawn]
    return recordings, truth


def nominal_white_noise_config():
    """The nominal config of the set (:data:`NOMINAL_TOML`) as a RigConfig."""
    import tomllib

    from hybridsim.model.config import config_from_dict

    return config_from_dict(tomllib.loads(NOMINAL_TOML), source="white-noise nominal", text=NOMINAL_TOML)


def write_white_noise_set(seed, out, *, truth_path=None, plan=None):
    """Write the set (CSV recordings with a ``U_V`` column, and ``config.toml``) into ``out``, the truth beside it."""
    import json
    from pathlib import Path

    from hybridsim.fitting.recordings import write_recording

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recordings, truth = make_white_noise_set(seed, plan)
    for name, t, x, force, command in recordings:
        write_recording(out / name, t, x, force, command, control_column="U_V", metadata={"source": "hybridsim synth"})
    (out / "config.toml").write_text(NOMINAL_TOML, encoding="utf-8")
    truth_path = Path(truth_path) if truth_path is not None else out.parent / f"{out.name}.truth.json"
    truth_path.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return truth, truth_path
