"""White-noise tests of an MR damper with a logged noisy on/off command (issue 14), and the step chosen for them (issue 16)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybridsim.effects import EffectContext
from hybridsim.fitting.preparation import MAX_STEP_S, prepare_recording
from hybridsim.simulation.batch import forces_at_sample_times
from hybridsim.synthetic.white_noise import (WhiteNoisePlan, nominal_white_noise_config, simulate_white_noise_test,
                                             white_noise_recordings)
from hybridsim.synthetic.white_noise import _command, _multisine

#: Two 1.5 s recordings (one fitted, one held out): the smallest set that still has a hold-out.
SHORT_PLAN = WhiteNoisePlan(recordings=2, duration_s=1.5)


def test_generator_is_converged_and_logs_a_noisy_two_level_command():
    plan = dataclasses.replace(SHORT_PLAN, duration_s=1.0)
    rng = np.random.default_rng(3)
    amplitudes, omegas, phases = _multisine(rng, plan)
    command = _command(rng, plan, int(plan.duration_s * plan.sample_hz) + 1)
    _, coarse, x, _ = simulate_white_noise_test(plan, amplitudes, omegas, phases, command)
    _, fine, _, _ = simulate_white_noise_test(dataclasses.replace(plan, substeps=4 * plan.substeps), amplitudes, omegas,
                                              phases, command)
    # RK4 at 1/16 of a sample against 1/64: far below the 1 % force noise
    assert np.sqrt(np.mean((coarse - fine) ** 2)) < 1e-6 * np.sqrt(np.mean(fine**2))
    assert abs(np.std(x) / plan.displacement_rms_m - 1.0) < 0.3
    recordings, truth = white_noise_recordings(1, SHORT_PLAN)
    logged = recordings[0].control
    deviation = logged - np.where(logged > 0.5 * plan.command_on_V, plan.command_on_V, 0.0)
    assert 2e-3 < np.std(deviation) < 4e-3  # a few mV at every sample: every sample's value differs
    assert np.unique(logged).size > 0.9 * logged.size


def test_noisy_command_set_is_accepted_field_lag_named_and_beats_spencer():
    from hybridsim.diagnosis.pipeline import diagnose

    recordings, truth = white_noise_recordings(0, SHORT_PLAN)
    config = nominal_white_noise_config()
    # one round, the top-ranked candidate only: the test is that the noisy column is read and the lag named
    result = diagnose(recordings, config, rounds=1, shortlist=1, discovery=False, peers=("spencer",))
    assert result.missing_physics == ["field_lag"]
    tau = result.final.effects["field_lag"]["time_constant_s"]
    stderr = result.final.effect_stderr["field_lag"]["time_constant_s"]
    true_tau = SHORT_PLAN.lag_time_constant_s
    assert abs(tau / true_tau - 1.0) < 0.15
    assert 0.0 < stderr < 0.1 * tau
    spencer = result.peers["spencer"]
    assert result.final.nrmse_holdout < spencer.nrmse_holdout
    assert result.final.nrmse_fit < spencer.nrmse_fit
    assert result.final.nrmse_holdout < 2.0 * truth["noise_floor_nrmse"]


def test_step_choice_accuracy_on_a_3kHz_recording():
    """The step chosen at 3 kHz (one per sample): technique 1's force error against 1/8 of it, over the force noise.

    Reference: the same kernel at an eighth of the step (second order, so its own error is 1/64 of
    the tested one's).  The seed model and the field-lagged model are both within a tenth of the
    noise at one step per sample, and the lag's error falls as the square of the step.  Before the
    lag's trapezoid start (``hooks.lag_start_weight``) the lag's error was first order, 0.1-0.35 of
    the noise at half a sample, and the step could not be coarsened (docs/notes.md, round 25).
    """
    plan = dataclasses.replace(SHORT_PLAN, recordings=1, duration_s=1.5)
    recordings, truth = white_noise_recordings(2, plan)
    prepared = prepare_recording(recordings[0])
    interval = recordings[0].sample_interval_s
    assert prepared.dt_s == pytest.approx(interval) and prepared.dt_s <= MAX_STEP_S * (1 + 1e-9)
    config = nominal_white_noise_config()
    damper = config.damper().replace(damping_N_s_m=plan.damping_N_s_m, yield_force_coeff_N=plan.yield_force_coeff_N,
                                     stiffness_N_m=plan.stiffness_N_m)
    models = [damper, (damper, {"field_lag": {"time_constant_s": plan.lag_time_constant_s}})]

    def forces(dt_s):
        return forces_at_sample_times(models, prepared.motion, prepared.schedule, sample_times_s=prepared.recording.t_s,
                                      dt_s=dt_s, x1_initial_m=float(prepared.motion.x_m[0]),
                                      context=EffectContext.of(config))[:, prepared.mask]

    reference = forces(prepared.dt_s / 8.0)
    noise_rms = truth["noise_floor_nrmse"] * np.sqrt(np.mean(reference**2, axis=1))

    def error_over_noise(dt_s):
        return np.sqrt(np.mean((forces(dt_s) - reference) ** 2, axis=1)) / noise_rms

    chosen, half_sample = error_over_noise(prepared.dt_s), error_over_noise(interval / 2.0)
    assert chosen[0] < 0.1 and chosen[1] < 0.1  # the seed model and the lagged one: the bound holds at the chosen step
    assert 2.5 < chosen[1] / half_sample[1] < 6.0  # the lag's error as the square of the step (4 at second order)


def test_synth_writes_the_white_noise_set(tmp_path):
    from hybridsim.app.cli import main
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.model.config import load_config

    assert main(["synth", "--generator", "white_noise", "--effect", "field_lag", "--seed", "1", "--out",
                 str(tmp_path / "set"), "--no-check"]) == 0
    config = load_config(tmp_path / "set" / "config.toml")
    recordings = read_recording_set(tmp_path / "set", config=config)
    assert len(recordings) == 4 and all(r.control_unit == "V" and r.t_s.size == 18001 for r in recordings)
    assert all(r.control_level is None for r in recordings)  # switching, read through the noise
    assert main(["synth", "--generator", "white_noise", "--effect", "seal_friction", "--out", str(tmp_path / "x"),
                 "--no-check"]) == 2
