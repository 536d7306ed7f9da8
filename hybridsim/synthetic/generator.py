"""Synthetic recordings: the seed model (later: with a concealed effect) sampled like a rig.

The generator simulates with **technique 2** (inverse function, RK4) at a fine
step, so a calibration with technique 1 at its own coarser step does not meet
its own discretisation (no "inverse crime").  Noise comes only from a seeded
``numpy.random.default_rng``.
"""

from __future__ import annotations

import numpy as np

from hybridsim.model.inputs import SineMotion
from hybridsim.fitting.recordings import Recording, count_cycles
from hybridsim.effects import get as get_effect
from hybridsim.effects import catalogue_names as effect_names
from hybridsim.simulation.methods import simulate


def synthetic_recording(damper, *, frequency_Hz, amplitude_m, field, duration_s, sample_hz=1000.0, rng=None,
                        force_noise=0.01, displacement_noise=0.0, dt_s=1e-5, name="synthetic.csv", phase_rad=0.0,
                        effects=None, effect_context=None):
    """One sinusoidal test of ``damper`` as a :class:`Recording`.

    Parameters
    ----------
    force_noise : float
        White force noise, as a fraction of the rms force.
    displacement_noise : float
        White displacement noise, as a fraction of the amplitude.
    rng : numpy.random.Generator
        Source of the noise (seeded by the caller).
    effects : dict, optional
        Physics to conceal (``{name: {parameter: value}}``): then technique 1 with
        the extensions generates the data (the effects live in technique 1 only).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    motion = SineMotion(amplitude_m, frequency_Hz, phase_rad=phase_rad)
    if effects:
        result = simulate(damper, motion, field, method="lock", duration_s=duration_s, dt_s=dt_s, sample_hz=sample_hz,
                          effects=effects, effect_context=effect_context)
    else:
        result = simulate(damper, motion, field, method="inverse", duration_s=duration_s, dt_s=dt_s, sample_hz=sample_hz)
    force = result.force.copy()
    force += force_noise * np.sqrt(np.mean(force**2)) * rng.standard_normal(force.size)
    x = result.x + displacement_noise * amplitude_m * rng.standard_normal(force.size)
    control = np.asarray(result.field, dtype=float)
    cycles = count_cycles(result.t, x)
    return Recording(
        path=name, t_s=result.t.copy(), x_m=x, force_N=force, control=control, control_unit=damper.control_unit,
        temperature_K=None, metadata={"frequency_Hz": repr(float(frequency_Hz))}, sample_interval_s=1.0 / sample_hz,
        cycles=float(cycles),
    )


# --- recording sets with a concealed effect (hybridsim synth) -----------------------------------

#: Concealed sizes by effect (varied +-20 % with the seed), each effect's own ``generator`` defaults:
#: chosen so that the recalibrated seed model still fits within a few times the noise floor --
#: plausible overall, wrong in its details.
CONCEALED = {name: dict(get_effect(name).generator) for name in effect_names()}

FREQUENCIES_HZ = (1.0, 2.0, 3.0)
FIELDS_KV_MM = (0.0, 2.0, 4.0)
AMPLITUDE_M = 8e-3
CYCLES = 4
FORCE_FULL_SCALE_N = 1e4  # +-10 kN on a 16-bit converter
DISPLACEMENT_FULL_SCALE_M = 0.02


def _quantise(values, full_scale, bits=16):
    step = 2.0 * full_scale / 2**bits
    return np.round(values / step) * step


def make_set(effect, seed, *, nominal=None):
    """A recording set with ``effect`` (a vocabulary name or ``"none"``) concealed.

    Returns
    -------
    recordings : list of (file name, t, x, F, E) arrays
    truth : dict
        Everything the generator knew (written beside the set, never in it).
    """
    from hybridsim.model.config import nominal_config
    from hybridsim.effects import EffectContext, get
    from hybridsim.model.inputs import FieldSchedule

    if effect != "none":
        get(effect)  # refuse unknown names early
    rng = np.random.default_rng(seed)
    nominal = nominal or nominal_config()
    base = nominal.damper()
    factors = {"viscosity": float(rng.uniform(0.4, 0.6)), "stiffness": float(rng.uniform(0.25, 0.35)),
               "yield": float(rng.uniform(1.1, 1.3))}
    truth_damper = base.replace(damping_N_s_m=base.damping_N_s_m * factors["viscosity"],
                                stiffness_N_m=base.stiffness_N_m * factors["stiffness"],
                                yield_force_coeff_N=base.yield_force_coeff_N * factors["yield"])
    effects = {}
    if effect != "none":
        scale = float(rng.uniform(0.8, 1.2))
        values = dict(get(effect).generator)
        size_name = get(effect).size.name
        values[size_name] = values[size_name] * scale
        effects = {effect: get(effect).complete(values)}
    noise = {"white_force_fraction": 0.005, "coloured_force_fraction": 0.005, "coloured_correlation": 0.95,
             "displacement_fraction": 0.002, "force_offset_N": float(rng.uniform(-10.0, 10.0)),
             "force_adc": f"16 bit over +-{FORCE_FULL_SCALE_N:g} N", "displacement_adc": f"16 bit over +-{DISPLACEMENT_FULL_SCALE_M:g} m",
             "sample_hz": 1000.0}
    tests = [(f"{f:g}Hz_{e:g}kVmm.csv", f, FieldSchedule.constant(e), CYCLES / f) for f in FREQUENCIES_HZ for e in FIELDS_KV_MM]
    # two field-switching tests, so one can be held out (default_holdout groups them)
    tests.append(("field_steps_2Hz.csv", 2.0, FieldSchedule.square_wave(4.0, 0.0, 2.0, 3.0), 3.0))
    tests.append(("field_steps_4Hz.csv", 4.0, FieldSchedule.square_wave(4.0, 0.0, 4.0, 2.5), 2.5))
    context = EffectContext.of(nominal)
    recordings = []
    noise_floor = []
    energies = {}
    for name, frequency, schedule, duration in tests:
        phase = float(rng.uniform(0.0, 2.0 * np.pi))
        motion = SineMotion(AMPLITUDE_M, frequency, phase_rad=phase)
        result = simulate(truth_damper, motion, schedule, method="lock", duration_s=duration, dt_s=1e-5, sample_hz=1000.0,
                          effects=effects or None, effect_context=context)
        force = np.array(result.force)
        rms = float(np.sqrt(np.mean(force**2)))
        white = noise["white_force_fraction"] * rms * rng.standard_normal(force.size)
        coloured = np.empty(force.size)
        state = 0.0
        rho = noise["coloured_correlation"]
        innovations = rng.standard_normal(force.size) * np.sqrt(1.0 - rho**2)
        for i in range(force.size):
            state = rho * state + innovations[i]
            coloured[i] = state
        coloured *= noise["coloured_force_fraction"] * rms
        measured_force = _quantise(force + white + coloured + noise["force_offset_N"], FORCE_FULL_SCALE_N)
        x = result.x + noise["displacement_fraction"] * AMPLITUDE_M * rng.standard_normal(force.size)
        measured_x = _quantise(x, DISPLACEMENT_FULL_SCALE_M)
        noise_floor.append(float(np.sqrt(np.mean((measured_force - force) ** 2)) / rms))
        error = measured_force - force
        energies[name] = {"noise_energy_N2": float(np.sum(error**2)),
                          # what remains once a load-cell zero offset is fitted (the calibration fits one)
                          "noise_energy_offset_removed_N2": float(np.sum((error - error.mean()) ** 2)),
                          "force_energy_N2": float(np.sum(measured_force**2))}
        recordings.append((name, frequency, np.array(result.t), measured_x, measured_force, np.array(result.field)))
    truth = {
        "effect": effect,
        "effect_params": effects.get(effect, {}),
        "seed": int(seed),
        "base_factors_vs_nominal": factors,
        "base": {"damping_N_s_m": truth_damper.damping_N_s_m, "stiffness_N_m": truth_damper.stiffness_N_m,
                 "yield_force_coeff_N": truth_damper.yield_force_coeff_N, "yield_exponent": truth_damper.yield_exponent,
                 "mass_kg": truth_damper.mass_kg},
        "noise": noise,
        "noise_floor_nrmse": float(np.sqrt(np.mean(np.square(noise_floor)))),
        "noise_energy_by_recording": energies,
        "recordings": [r[0] for r in recordings],
    }
    return recordings, truth


def write_set(effect, seed, out, *, truth_path=None):
    """Write a set (recordings and the nominal ``config.toml``) into ``out`` and the truth beside it.

    Returns the truth dict and its path.  Same ``seed``, same bytes.
    """
    import json
    from pathlib import Path

    from hybridsim.model.config import nominal_config
    from hybridsim.fitting.recordings import write_recording

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recordings, truth = make_set(effect, seed)
    for name, frequency, t, x, force, field in recordings:
        write_recording(out / name, t, x, force, field, metadata={"frequency_Hz": f"{frequency:g}", "source": "hybridsim synth"})
    nominal_config().save(out / "config.toml")
    truth_path = Path(truth_path) if truth_path is not None else out.parent / f"{out.name}.truth.json"
    truth_path.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return truth, truth_path
