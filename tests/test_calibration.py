"""Calibration: the seed's updating steps and the joint fit recover known parameters."""

import json
from pathlib import Path

import numpy as np
import pytest

from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.preparation import default_holdout, prepare_recording
from hybridsim.fitting.updating import stiffness_from_flow_reversal, viscosity_from_zero_field, yield_by_error
from hybridsim.app.cli import main
from hybridsim.model.config import load_config, nominal_config
from hybridsim.synthetic.generator import synthetic_recording

NOMINAL = nominal_config()
DAMPER = NOMINAL.damper()
# the seed's situation: viscosity about half, stiffness 3-4x low, yield higher than predicted
TRUTH = DAMPER.replace(damping_N_s_m=0.5 * DAMPER.damping_N_s_m, stiffness_N_m=0.3 * DAMPER.stiffness_N_m,
                       yield_force_coeff_N=1.2 * DAMPER.yield_force_coeff_N)
DATA = Path(__file__).parent.parent / "hybridsim" / "data"


@pytest.fixture(scope="module")
def synthetic_set():
    rng = np.random.default_rng(2026)
    recordings = []
    for frequency in (1.0, 2.0, 3.0):
        for field in (0.0, 2.0, 4.0):
            recordings.append(synthetic_recording(TRUTH, frequency_Hz=frequency, amplitude_m=8e-3, field=field,
                                                  duration_s=3.0 / frequency, rng=rng, force_noise=0.01,
                                                  name=f"{frequency:g}Hz_{field:g}kVmm.csv"))
    return recordings


def test_updating_steps_individually(synthetic_set):
    prepared = [prepare_recording(r) for r in synthetic_set]
    viscosity = viscosity_from_zero_field(prepared)
    # at zero field the force/velocity line has slope c / (1 + (w c / k)^2) ~ c
    assert viscosity["damping_N_s_m"] == pytest.approx(TRUTH.damping_N_s_m, rel=0.02)
    assert viscosity["r_squared"] > 0.99
    stiffness = stiffness_from_flow_reversal(prepared, mass_kg=TRUTH.mass_kg)
    assert stiffness["stiffness_N_m"] == pytest.approx(TRUTH.stiffness_N_m, rel=0.1)
    start = DAMPER.replace(damping_N_s_m=viscosity["damping_N_s_m"], stiffness_N_m=stiffness["stiffness_N_m"])
    yielding = yield_by_error(prepared, start)
    for level in yielding["levels"]:
        assert level["yield_force_N"] == pytest.approx(float(TRUTH.yield_force(level["control"])), rel=0.05)
    assert yielding["yield_exponent"] == pytest.approx(1.5, abs=0.1)


@pytest.fixture(scope="module")
def plain_fit(synthetic_set):
    # the joint fit of the set as it is, computed once: recovered below, and the reference of the offsets test
    return fit_recordings(synthetic_set, NOMINAL)


def test_joint_fit_recovers_the_seed_situation(plain_fit):
    fit = plain_fit
    for name in ("damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"):
        assert getattr(fit.damper, name) == pytest.approx(getattr(TRUTH, name), rel=0.03), name
    # the fit reaches the noise floor (1 % white force noise) on fit and held-out recordings
    assert 0.009 < fit.nrmse_fit < 0.0115
    assert 0.009 < fit.nrmse_holdout < 0.0115
    assert fit.holdout == ["3Hz_0kVmm.csv", "3Hz_2kVmm.csv", "3Hz_4kVmm.csv"]
    # reported in config keys of the full form, with standard errors
    assert fit.params["fluid.viscosity_Pa_s"] == pytest.approx(0.1, rel=0.03)
    for key, error in fit.stderr.items():
        assert 0 < error < 0.01 * abs(fit.params[key]), key
    assert fit.aic < 0 and fit.bic > fit.aic and fit.nfev > 0


def test_load_cell_offsets_are_fitted_per_recording(synthetic_set, plain_fit):
    """Each recording gets its own constant transducer error; the fit returns each offset (to the
    noise's standard error, 1 % of rms force over ~2000 samples) and the damper as without them."""
    from dataclasses import replace

    offsets = {r.name: 25.0 * (i - 4) for i, r in enumerate(synthetic_set)}  # -100 ... +100 N
    shifted = [replace(r, force_N=r.force_N + offsets[r.name]) for r in synthetic_set]
    plain = plain_fit
    fit = fit_recordings(shifted, NOMINAL)
    for r in synthetic_set:
        rms = float(np.sqrt(np.mean(r.force_N**2)))
        standard_error = 0.01 * rms / np.sqrt(r.t_s.size * 2 / 3)  # the first of three cycles is start-up
        assert fit.force_offsets_N[r.name] - plain.force_offsets_N[r.name] == pytest.approx(offsets[r.name], abs=5 * standard_error + 1e-6 * rms)
    for name in ("damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"):
        assert getattr(fit.damper, name) == pytest.approx(getattr(plain.damper, name), rel=1e-4), name
    assert fit.nrmse_fit == pytest.approx(plain.nrmse_fit, rel=0.05)
    assert fit.to_json()["force_offsets_N"] == fit.force_offsets_N
    # without the offsets the same data fit visibly worse: the offset is not damper physics
    assert fit_recordings(shifted, NOMINAL, force_offsets=False).nrmse_fit > 2 * fit.nrmse_fit


def test_default_holdout_is_highest_frequency_per_level(synthetic_set):
    assert default_holdout(synthetic_set[:4]) == ["2Hz_0kVmm.csv"]  # 0 kV/mm has 1 and 2 Hz; 2 and 4 kV/mm one each


def test_fit_command_on_the_shipped_mr_subset(tmp_path):
    out = tmp_path / "fit"
    assert main(["fit", str(DATA / "mr_damper_utfsm"), "--config", str(DATA / "mr_lumped_default.toml"), "--out", str(out)]) == 0
    result = json.loads((out / "fit.json").read_text())
    for key in ("params", "stderr", "nrmse", "nrmse_fit", "nrmse_holdout", "holdout"):
        assert key in result
    assert set(result["params"]) == {"lumped.damping_N_s_m", "lumped.yield_force_coeff_N", "lumped.yield_exponent",
                                      "lumped.stiffness_N_m", "lumped.mass_kg"}
    assert len(result["nrmse"]) == 9
    assert result["holdout"] == ["2mm5Hz0A.csv", "2mm5Hz0x5A.csv", "2mm5Hz1A.csv"]
    # converged from the generic lumped defaults: the seed model explains most of the force
    assert result["nrmse_fit"] < 0.25 and result["nrmse_holdout"] < 0.3
    fitted = load_config(out / "fitted.toml")
    assert fitted.damper().damping_N_s_m == pytest.approx(result["params"]["lumped.damping_N_s_m"])
    assert len(list((out / "figures").glob("*.png"))) == 9
    assert main(["simulate", "--config", str(out / "fitted.toml"), "--field-kv-mm", "0.5", "--duration-s", "0.5"]) == 0
