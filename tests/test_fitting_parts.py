"""The fitting's parts: named parameters and their vector, prepared recordings reused, effects kept structured."""

import math

import numpy as np
import pytest

from hybridsim import effects
from hybridsim.errors import InputError
from hybridsim.fitting import preparation
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.parameters import LOG_RANGE_FACTOR, Parameter, Parameters, check_free, model_of, model_parameters
from hybridsim.fitting.preparation import prepare_all, prepare_recording
from hybridsim.model.config import nominal_config
from hybridsim.synthetic.generator import synthetic_recording

NOMINAL = nominal_config()
DAMPER = NOMINAL.damper()
TRUTH = DAMPER.replace(damping_N_s_m=0.5 * DAMPER.damping_N_s_m, stiffness_N_m=0.3 * DAMPER.stiffness_N_m)


@pytest.fixture(scope="module")
def small_set():
    rng = np.random.default_rng(7)
    return [synthetic_recording(TRUTH, frequency_Hz=frequency, amplitude_m=8e-3, field=field, duration_s=3.0 / frequency,
                                rng=rng, force_noise=0.01, name=f"{frequency:g}Hz_{field:g}kVmm.csv")
            for frequency in (1.0, 2.0) for field in (0.0, 3.0)]


def test_parameters_vector_round_trip_in_log_and_linear_units():
    parameters = Parameters([Parameter("a", 200.0, math.log(2.0), math.log(2e4), transform="log"),
                             Parameter("b", 0.5, 0.0, 1.0, effect="e"),
                             Parameter("c", 7.0, vary=False, effect="e")])
    vector = parameters.vector()
    assert vector == pytest.approx([math.log(200.0), 0.5])
    lower, upper = parameters.bounds()
    assert list(lower) == [math.log(2.0), 0.0] and list(upper) == [math.log(2e4), 1.0]
    moved = parameters.with_vector(np.array([math.log(50.0), 0.25]))
    assert moved[(None, "a")].value == pytest.approx(50.0, rel=1e-15)
    assert moved[("e", "b")].value == 0.25 and moved[("e", "c")].value == 7.0
    assert parameters[(None, "a")].value == 200.0  # the set is immutable
    # a log parameter's error in log units is a relative error: times the value in physical units
    assert moved.stderr([0.01, 0.02]) == {(None, "a"): pytest.approx(0.5), ("e", "b"): 0.02}
    # steps: relative to the value, never below relative_step * step_floor
    assert parameters.steps(np.array([0.0, 10.0])) == pytest.approx([1e-6, 1e-5])
    with pytest.raises(ValueError):
        Parameters([Parameter("a", 1.0), Parameter("a", 2.0)])
    with pytest.raises(ValueError):
        Parameter("a", 1.0, transform="sqrt")


def test_model_parameters_follow_the_effect_catalogue_and_give_back_the_model():
    thermal = effects.get("thermal_drift")
    active = {"thermal_drift": thermal.complete({})}
    parameters = model_parameters(DAMPER, ["damping_N_s_m", "yield_exponent"], active)
    varying = [p.key for p in parameters.varying]
    fitted_names = [p.name for p in thermal.parameters if p.fit]
    assert varying == [(None, "damping_N_s_m"), (None, "yield_exponent")] + [("thermal_drift", n) for n in fitted_names]
    lower, upper = parameters.bounds()
    assert upper[0] - lower[0] == pytest.approx(2 * math.log(LOG_RANGE_FACTOR))
    assert (lower[1], upper[1]) == (0.1, 4.0)
    scanned = parameters.indices(scanned=True)
    assert [parameters.varying[j].name for j in scanned] == [p.name for p in thermal.parameters if p.fit and p.scan]
    vector = parameters.vector()
    vector[0] += math.log(2.0)
    damper, model_effects = model_of(parameters.with_vector(vector), DAMPER)
    assert damper.damping_N_s_m == pytest.approx(2.0 * DAMPER.damping_N_s_m, rel=1e-14)
    assert damper.stiffness_N_m == DAMPER.stiffness_N_m  # not in the set: left as it was
    assert model_effects == {"thermal_drift": thermal.complete({})}  # every parameter, fixed ones included
    with pytest.raises(InputError):
        check_free(["damping_N_s_m", "viscosity"])


def test_a_prepared_set_is_fitted_without_preparing_again(small_set, monkeypatch):
    from_recordings = fit_recordings(small_set, NOMINAL)
    prepared = prepare_all(small_set)
    assert prepare_all(prepared) == prepared  # kept as they are

    def refuse(recording, **options):
        raise AssertionError("prepared again")

    monkeypatch.setattr(preparation, "prepare_recording", refuse)
    from_prepared = fit_recordings(prepared, NOMINAL)
    assert from_prepared.params == from_recordings.params
    assert from_prepared.nrmse == from_recordings.nrmse and from_prepared.nfev == from_recordings.nfev


def test_a_parameter_the_model_does_not_feel_gets_no_standard_error_and_spoils_none_of_the_others():
    """Closed form: for a linear model the standard errors are sqrt(diag((X^T X)^-1) SSR / (N - p)); a zero
    column (a Stribeck speed with no breakaway excess) is NaN, the others are those of the model without it,
    with p counting every fitted parameter."""
    from hybridsim.fitting.least_squares import Solution

    rng = np.random.default_rng(3)
    design = np.column_stack([np.ones(200), np.linspace(-1.0, 1.0, 200)])
    residual = 0.1 * rng.standard_normal(200)
    expected = np.sqrt(np.diag(np.linalg.inv(design.T @ design)) * (residual @ residual) / (200 - 3))
    with_unfelt = np.column_stack([design[:, 0], np.zeros(200), design[:, 1]])
    errors = Solution(vector=np.zeros(3), residual=residual, jacobian=with_unfelt, nfev=1).stderr(3)
    assert math.isnan(errors[1])
    np.testing.assert_allclose(errors[[0, 2]], expected, rtol=1e-12)


def test_fitted_effects_are_structured_and_match_the_fit_json_keys(small_set):
    prepared = [prepare_recording(r) for r in small_set]
    fit = fit_recordings(prepared, NOMINAL, start=TRUTH, effects={"seal_friction": {}}, max_nfev=5)
    seal = effects.get("seal_friction")
    assert list(fit.effects) == ["seal_friction"]
    assert list(fit.effects["seal_friction"]) == [p.name for p in seal.parameters]
    assert list(fit.effect_stderr["seal_friction"]) == [p.name for p in seal.parameters if p.fit]
    for name, value in fit.effects["seal_friction"].items():
        assert fit.params[f"effects.seal_friction.{name}"] == value
    for name, error in fit.effect_stderr["seal_friction"].items():
        assert fit.stderr[f"effects.seal_friction.{name}"] == pytest.approx(error, nan_ok=True)
    assert fit.n_varying == len(fit.free) + len(fit.effect_stderr["seal_friction"])
    keys = list(fit.to_json())
    assert keys == ["params", "stderr", "nrmse", "nrmse_fit", "nrmse_holdout", "holdout", "aic", "bic", "nfev", "free",
                    "updating_steps", "startup_window_s", "force_offsets_N", "elapsed_s"]
    # the statistics the result computes itself, from its own residual count and sum of squares
    p = fit.n_varying + len(prepared) - len(fit.holdout)
    assert fit.aic == pytest.approx(fit.n_samples * math.log(fit.ssr / fit.n_samples) + 2 * p)
    assert fit.bic == pytest.approx(fit.n_samples * math.log(fit.ssr / fit.n_samples) + p * math.log(fit.n_samples))


def test_a_diagnosis_prepares_each_recording_once(small_set, monkeypatch):
    from hybridsim.diagnosis import diagnose

    calls = []
    original = preparation.prepare_recording

    def counting(recording, **options):
        calls.append(recording.name)
        return original(recording, **options)

    monkeypatch.setattr(preparation, "prepare_recording", counting)
    result = diagnose(small_set, NOMINAL, shortlist=1, rounds=1)
    assert len(result.candidates) == 1  # the baseline and one refit ran
    assert sorted(calls) == sorted(r.name for r in small_set)
