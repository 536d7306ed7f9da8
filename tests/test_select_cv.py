"""Cross-validated selection (blocked K-fold over recordings and a forecast in time) judged against coloured noise.

The diagnosis tests use hand-built sets of the independent truth generator (tests/cv_sets.py): ten
short recordings at 1 kHz, one of them field-switching.
"""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from cv_sets import plan, write_lag_set
from hybridsim.diagnosis import diagnose
from hybridsim.diagnosis.crossval import compare, cross_validate, recording_folds
from hybridsim.diagnosis.noise import NoiseModel, quadratic_form, synchronous_energy
from hybridsim.effects import EffectContext
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.preparation import prepare_all
from hybridsim.fitting.recordings import read_recording_set
from hybridsim.model.config import load_config

SWITCHING = plan()[-1].name


def _ar1(rng, size, correlation):
    return lfilter([1.0], [1.0, -correlation], rng.standard_normal(size))


def test_the_quadratic_form_is_the_ar_covariance_applied():
    # d' Sigma d from the spectrum against the dense Toeplitz matrix of the model's own autocovariance
    from scipy.linalg import toeplitz

    rng = np.random.default_rng(3)
    model = NoiseModel.fit(_ar1(rng, 20000, 0.97) + 0.2 * rng.standard_normal(20000))
    assert model.lag1_correlation == pytest.approx(0.97, abs=0.01)
    n = 600
    grid = 1 << 16
    autocovariance = np.real(np.fft.ifft(model.spectrum(np.arange(grid) / grid)))[:n]
    change = np.sin(np.arange(n) / 40.0) + 0.3 * rng.standard_normal(n)
    assert quadratic_form(model, change) == pytest.approx(change @ toeplitz(autocovariance) @ change, rel=1e-6)
    # a smooth change sees the colour: far above the white-noise figure var * |d|^2
    smooth = np.sin(np.arange(n) / 40.0)
    assert quadratic_form(model, smooth) > 20.0 * autocovariance[0] * (smooth @ smooth)


@pytest.mark.parametrize(("correlation", "amplitude"), [(0.0, 0.2), (0.95, 1.0), (0.99, 2.0)])
def test_coloured_noise_is_not_called_structure_and_a_cycle_repeating_error_is(correlation, amplitude):
    # ``amplitude``: a square wave (a Coulomb friction's shape) in units of the noise rms; the more coloured
    # the noise, the more of its power sits at the low harmonics, so the larger a structure must be to show
    rng = np.random.default_rng(7)
    period = 333.3  # samples per motion cycle
    ratios, with_friction = [], []
    for _ in range(10):  # ten recordings of twelve cycles, pooled as the diagnosis pools them
        noise = _ar1(rng, 4000, correlation)
        noise /= noise.std()
        square = amplitude * np.sign(np.sin(2 * np.pi * np.arange(4000) / period))
        ratios.append(synchronous_energy(noise, 1.0 / period))
        with_friction.append(synchronous_energy(noise + square, 1.0 / period))
    pooled = math.sqrt(sum(e for e, _ in ratios) / sum(c for _, c in ratios))
    assert 0.9 < pooled < 1.1  # the threshold of "structured" is 1.3
    pooled_friction = math.sqrt(sum(e for e, _ in with_friction) / sum(c for _, c in with_friction))
    assert pooled_friction > 1.3


def test_folds_cover_every_recording_once_and_spread_the_control_levels(tmp_path):
    class Fake:
        def __init__(self, name, level, frequency):
            self.name, self.control_level = name, level
            self.recording = type("R", (), {"frequency_Hz": frequency})()

    recordings = [Fake(f"{level}_{f}", level, f) for level in (0.0, 1.0, 2.0) for f in (1.0, 2.0, 3.0)]
    recordings.append(Fake("switching", None, 2.5))
    folds = recording_folds(recordings, 5)
    assert len(folds) == 5
    assert sorted(name for fold in folds for name in fold) == sorted(r.name for r in recordings)
    # no fold holds every recording of one control level
    for level in (0.0, 1.0, 2.0):
        assert all(sum(name.startswith(f"{level}_") for name in fold) < 3 for fold in folds)


@pytest.fixture(scope="module")
def lag_diagnosis(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cv") / "lag"
    config = write_lag_set(folder, lag_s=5e-3, correlation=0.95)
    recordings = read_recording_set(folder, config=config)
    return diagnose(recordings, config, shortlist=2, rounds=2)


def test_a_5ms_lag_in_the_one_switching_test_of_ten_is_named_field_lag(lag_diagnosis):
    result = lag_diagnosis
    # the default hold-out cannot see the lag: it holds out constant-field tests only
    assert SWITCHING not in result.baseline.holdout
    assert result.missing_physics == ["field_lag"]
    assert result.final.params["effects.field_lag.time_constant_s"] == pytest.approx(5e-3, rel=0.2)
    lag = next(c for c in result.candidates if c["name"] == "field_lag")
    assert lag["accepted"] and lag["cv_passed"]
    # the K-fold fit that held the switching test out could not learn a lag: that test is judged by
    # the blocks within it instead (each predicted by a fit that saw the test's other switches) ...
    assert SWITCHING in lag["cv_judged_within_recording"]
    kfold = lag["cv_gain_by_recording"]["kfold"]
    assert kfold[SWITCHING] > 0.0 and kfold[SWITCHING] > 0.9 * sum(kfold.values())
    # ... and by the forecast of its unseen last part
    forecast = lag["cv_gain_by_recording"]["forecast"]
    assert forecast[SWITCHING] > 0.9 * sum(forecast.values())
    assert lag["cv_gain"] > 3.0 * lag["cv_sigma"]
    assert result.cross_validation["final"]["nrmse_cv"] < 0.5 * result.cross_validation["baseline"]["nrmse_cv"]


@pytest.mark.parametrize("lag_s", [5e-3, None])
def test_a_lag_whose_switches_all_precede_the_forecast_is_judged_within_its_recording(tmp_path, lag_s):
    """The one switching test (four cycles) switches in its first 75 % only, so the forecast's last
    30 % holds no switch and sees the lag only through the base parameters it frees; the K-fold fit that holds the test out cannot learn
    one.  The test's blocks in time, each predicted by a fit of the rest, judge it: a concealed 5 ms
    lag passes there, and with no lag concealed the candidate does not."""
    config = write_lag_set(tmp_path / "set", lag_s=lag_s, correlation=0.95, switching_share=0.75, switching_cycles=4.0)
    prepared = prepare_all(read_recording_set(tmp_path / "set", config=config))
    baseline = fit_recordings(prepared, config)
    lagged = fit_recordings(prepared, config, start=baseline.damper, effects={"field_lag": {}}, holdout=baseline.holdout)
    context, folds = EffectContext.of(config), recording_folds(prepared)
    test = compare(cross_validate(baseline, prepared, context=context, folds=folds),
                   cross_validate(lagged, prepared, context=context, folds=folds), "field_lag")
    forecast, kfold = test["cv_gain_by_recording"]["forecast"], test["cv_gain_by_recording"]["kfold"]
    if lag_s is None:
        assert not test["cv_passed"]
        return
    assert SWITCHING in test["cv_judged_within_recording"] and kfold[SWITCHING] > 0.0
    assert lagged.params["effects.field_lag.time_constant_s"] == pytest.approx(lag_s, rel=0.2)
    # no switch of the test falls in its last 30 %: the forecast sees the tail of the last switch's
    # transient (12 ms, 2.4 lag constants, before the tail) and what the lag's fit gives back to the
    # base parameters, a fifth of what the blocks see here
    assert abs(forecast[SWITCHING]) < 0.25 * kfold[SWITCHING]
    assert test["cv_passed"] and test["cv_gain"] > 3.0 * test["cv_sigma"]


def test_nothing_concealed_under_strongly_coloured_noise_names_nothing(tmp_path):
    folder = tmp_path / "null"
    config = write_lag_set(folder, lag_s=None, correlation=0.99, seed=2)
    result = diagnose(read_recording_set(folder, config=config), config, shortlist=2, rounds=2)
    assert result.missing_physics == []
    assert result.verdict == "no missing physics found"
    # the white-noise view would have called this noise structure
    assert result.location["structure"]["rms_to_white_floor"] > 1.3
    assert not result.location["structure"]["structured"]


def test_the_cv_refits_reuse_the_prepared_recordings(tmp_path):
    # fold fits are warm-started steps on the prepared list: no recording is prepared again
    from hybridsim.diagnosis.crossval import cross_validate
    from hybridsim.effects import EffectContext
    from hybridsim.fitting import preparation
    from hybridsim.fitting.calibration import fit_recordings

    folder = tmp_path / "small"
    config = write_lag_set(folder, lag_s=None, correlation=0.9, seed=3)
    prepared = prepare_all(read_recording_set(folder, config=config)[:4])
    fit = fit_recordings(prepared, config, max_nfev=5)
    calls = []
    original = preparation.prepare_recording
    preparation.prepare_recording = lambda *a, **k: calls.append(1) or original(*a, **k)
    try:
        cv = cross_validate(fit, prepared, context=EffectContext.of(config))
    finally:
        preparation.prepare_recording = original
    assert calls == []
    assert set(cv.units["kfold"]) == {p.name for p in prepared}
    # the warm-started fold fits predict unseen data at about the fit's own error, never better than noise allows
    assert 0.5 * fit.nrmse_fit < cv.nrmse("kfold") < 3.0 * fit.nrmse_fit


def test_a_set_of_one_recording_is_cross_validated_without_a_crash(tmp_path):
    """One recording: its K-fold fold has nothing to train on, so it is predicted by the full fit
    itself (blind to every effect: no gain, no loss there); the forecast split still fits its head."""
    from hybridsim.diagnosis.crossval import cross_validate
    from hybridsim.effects import EffectContext
    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim import nominal_config

    folder = tmp_path / "set"
    folder.mkdir()
    lines = ["# hybridsim recording v1", "t_s,x_m,F_N,E_kV_per_mm"]
    lines += [f"{i / 500:.3f},{8e-3 * math.sin(4 * math.pi * i / 500):.9f},{1500 * math.cos(4 * math.pi * i / 500):.3f},2.0"
              for i in range(750)]
    (folder / "rec.csv").write_text("\n".join(lines) + "\n")
    prepared = prepare_all(read_recording_set(folder))
    assert sorted(map(len, recording_folds(prepared))) == [0, 1]
    fit = fit_recordings(prepared, nominal_config(), holdout=[], max_nfev=3, effects={"seal_friction": {}})
    cv = cross_validate(fit, prepared, context=EffectContext.of(nominal_config()))
    (name,) = [p.name for p in prepared]
    unit = cv.units["kfold"][name]
    assert unit.model_N.shape == unit.measured_N.shape and np.all(np.isfinite(unit.model_N))
    assert unit.effect_share == {"seal_friction": 0.0} and unit.blind_to("seal_friction")
    assert not cv.units["forecast"][name].blind_to("seal_friction")


def test_the_early_stop_bound_on_linear_models():
    # a linear model: the Gauss-Newton prediction is the fit's exact least cost, so the rule's verdict is checkable
    # (an optimism of 3: the still-to-fall cost taken as three times the prediction)
    from types import SimpleNamespace

    from hybridsim.diagnosis.select import EarlyStop, linear_least_cost

    rng = np.random.default_rng(11)
    residual = rng.standard_normal(400)
    residual /= np.linalg.norm(residual)  # cost 1, the current model's
    current = SimpleNamespace(ssr=1.0, n_varying=2)  # the candidate adds one parameter: a decisive fit needs cost < 0.864
    free = (np.full(3, -1e3), np.full(3, 1e3))

    # orthonormal directions beside the residual's own
    beside = np.linalg.qr(np.column_stack([residual, rng.standard_normal((400, 3))]))[0][:, 1:]

    def jacobian(explained):
        # three columns whose least-squares fit removes exactly ``explained`` of the residual's energy
        column = -math.sqrt(explained) * residual + math.sqrt(1.0 - explained) * beside[:, 0]
        return np.column_stack([column / math.sqrt(explained), beside[:, 1], beside[:, 2]])

    small = jacobian(0.01)
    assert linear_least_cost(residual, small, free) == pytest.approx(0.99, rel=1e-9)
    rule = EarlyStop(current, 100.0, safety=3.0)
    assert rule(residual, small, free) and rule.reason == "cannot pass"  # 1 - 3 x 0.01 > 0.864
    large = jacobian(0.1)
    rule = EarlyStop(current, 100.0, safety=3.0)
    assert not rule(residual, large, free) and rule.reason is None  # 1 - 3 x 0.1 < 0.864: it may pass
    # the bounds count: the same column, its parameter at the bound the step would cross, explains nothing
    blocked = (np.array([-1e3, -1e3, -1e3]), np.array([0.0, 1e3, 1e3]))
    step = np.linalg.lstsq(large, -residual, rcond=None)[0]
    assert step[0] > 0
    assert linear_least_cost(residual, large, blocked) > 0.99
    assert EarlyStop(current, 100.0, safety=3.0)(residual, large, blocked)
    # a decisive fit with almost nothing left to gain has settled: the CV can be judged there
    rule = EarlyStop(current, 100.0, safety=3.0)
    assert rule(0.7 * residual, jacobian(0.001), free) and rule.reason == "settled"
    assert not EarlyStop(current, 100.0, safety=3.0, settle=False)(0.7 * residual, jacobian(0.001), free)


def test_a_candidate_that_cannot_pass_is_stopped_early_and_one_that_passes_is_fitted_fully():
    # four short 1 kHz tests, a 100 N seal friction concealed: seal friction passes, the others cannot
    from hybridsim.diagnosis.select import DECISIVE_DELTA_BIC, Refit, Selection, effective_bic
    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim.model.config import nominal_config
    from hybridsim.synthetic.generator import synthetic_recording

    config = nominal_config()
    damper = config.damper()
    truth = damper.replace(damping_N_s_m=0.5 * damper.damping_N_s_m, stiffness_N_m=0.3 * damper.stiffness_N_m)
    rng = np.random.default_rng(5)
    prepared = prepare_all([synthetic_recording(truth, frequency_Hz=f, amplitude_m=8e-3, field=field,
                                                duration_s=2.0 / f, rng=rng, name=f"{f:g}Hz_{field:g}.csv",
                                                effects={"seal_friction": {"friction_force_N": 100.0}})
                            for f in (2.0, 3.0) for field in (0.0, 2.0)])
    baseline = fit_recordings(prepared, config, holdout=[])
    baseline_bic, baseline_n_eff, _ = effective_bic(baseline, prepared)
    selection = Selection(Refit(prepared, config, []), baseline)
    assert selection.forward([("seal_friction", 1.0), ("gas_spring", 0.0), ("field_viscosity", 0.0)], 1)
    entries = {c["name"]: c for c in selection.candidates}
    passed = entries["seal_friction"]
    assert passed["accepted"] and not passed["stopped_early"] and passed["cv_passed"]
    # fitted fully: exactly the fit without any stop rule
    full = fit_recordings(prepared, config, start=baseline.damper, effects={"seal_friction": {}}, holdout=[])
    assert passed["nrmse_fit"] == full.nrmse_fit and selection.current.ssr == full.ssr
    for name in ("gas_spring", "field_viscosity"):
        stopped = entries[name]
        assert stopped["stopped_early"] and not stopped["passed"] and not stopped["accepted"]
        assert stopped["stop_reason"] == "its BIC gain cannot become decisive" and "cv_gain" not in stopped
        # the bound was honest: fitted to the end, the candidate fails the BIC rule
        unstopped = fit_recordings(prepared, config, start=baseline.damper, effects={name: {}}, holdout=[])
        assert effective_bic(unstopped, prepared, n_eff=baseline_n_eff)[0] - baseline_bic > -DECISIVE_DELTA_BIC


def test_an_effect_that_passed_but_lost_its_round_is_tested_again_with_the_winner_in():
    # the bookkeeping alone, on a hand-written candidate log (no fits): round 1's passing loser is re-tested
    # first in round 2; a failed re-test ends its pending
    from hybridsim.diagnosis.select import Selection

    selection = Selection.__new__(Selection)
    selection.accepted = {"field_lag": {}}
    selection.candidates = [
        {"name": "field_lag", "passed": True, "cv_gain": 3.0},
        {"name": "seal_friction", "passed": True, "cv_gain": 2.0},
        {"name": "recorder_filter", "passed": True, "cv_gain": 1.0},
        {"name": "preyield_flow", "passed": False, "cv_gain": 0.5},
    ]
    assert selection.pending == ["seal_friction", "recorder_filter"]
    ranking = [("entrained_air", 0.5), ("recorder_filter", 0.2), ("seal_friction", 0.1), ("gas_spring", 0.05)]
    assert selection.shortlist_of(ranking, 3) == [("seal_friction", 0.1), ("recorder_filter", 0.2), ("entrained_air", 0.5)]
    # the share of its earlier gain a re-tested effect keeps: a second true effect keeps most, a proxy little
    assert selection.kept_share("seal_friction", 1.5) == pytest.approx(0.75)
    assert selection.kept_share("recorder_filter", 0.04) == pytest.approx(0.04)
    assert selection.kept_share("entrained_air", 1.0) is None  # never passed before: no earlier gain to keep
    selection.candidates.append({"name": "recorder_filter", "passed": False, "cv_gain": -1.0})
    assert selection.pending == ["seal_friction"]


def test_a_lag_and_a_friction_that_both_pass_round_one_are_both_named(tmp_path):
    """The 5 ms lag of the one switching test and a Stribeck seal friction: both pass round 1, the lag wins it.
    The friction must be tried again beside the lag (it used to be left out of round 2's ranking, and the
    diagnosis then named the lag alone, or the lag and a discovered sign(v) term as the friction's proxy)."""
    from hybridsim.synthetic.truth import StribeckFriction

    folder = tmp_path / "lag_friction"
    friction = StribeckFriction(coulomb_force_N=40.0, static_force_N=60.0, stribeck_speed_m_s=0.01,
                                regularising_speed_m_s=1e-3)
    config = write_lag_set(folder, lag_s=5e-3, correlation=0.95, others=(friction,))
    result = diagnose(read_recording_set(folder, config=config), config, shortlist=2, rounds=2, discovery=False)
    first = [c for c in result.candidates if c["round"] == 1]
    assert {c["name"] for c in first if c["passed"]} == {"field_lag", "seal_friction"}
    assert sorted(result.missing_physics) == ["field_lag", "seal_friction"]
    again = next(c for c in result.candidates if c["round"] == 2 and c["name"] == "seal_friction")
    assert again["accepted"] and again["cv_gain"] > 3.0 * again["cv_sigma"]
    # the friction's signature is its own: with the lag in the model it keeps (here: more than) its round-1 gain
    assert again["cv_gain_kept_share"] > 0.5
    # the Coulomb level comes back near the truth's (the catalogue form has no Stribeck peak: 40-60 N)
    assert 35.0 < result.final.effects["seal_friction"]["friction_force_N"] < 65.0


def test_a_parameter_the_model_does_not_feel_leaves_its_effect_judged_by_the_others():
    # the fold step's information shares on hand-written rows (no fits): a Stribeck speed whose column is
    # rounding (no breakaway excess) neither blinds a unit to seal_friction nor moves; with no column of
    # the effect felt at all, the unit is blind to it
    from types import SimpleNamespace

    from hybridsim.diagnosis.crossval import MIN_INFORMATION_SHARE, FoldFitter

    rng = np.random.default_rng(5)
    rows = {name: (rng.standard_normal(50), np.column_stack([rng.standard_normal(50), rng.standard_normal(50),
                                                             1e-20 * rng.standard_normal(50)]), 1.0)
            for name in ("a.csv", "b.csv")}
    fitter = FoldFitter.__new__(FoldFitter)
    fitter.rows, fitter.vector = rows, np.zeros(3)
    fitter.information = sum(np.sum((j - j.mean(axis=0)) ** 2, axis=0) for _, j, _ in rows.values())
    fitter.parameters = SimpleNamespace(varying=[SimpleNamespace(effect=None), SimpleNamespace(effect="seal_friction"),
                                                 SimpleNamespace(effect="seal_friction")])
    step, shares = fitter._step({"a.csv": np.arange(50)})
    assert 0.3 < shares["seal_friction"] < 0.7  # the level's share of the information, about a half
    assert shares["seal_friction"] > MIN_INFORMATION_SHARE and step[2] == 0.0
    for _, jacobian, _ in rows.values():
        jacobian[:, 1] *= 1e-20  # now no column of the effect is felt
    fitter.information = sum(np.sum((j - j.mean(axis=0)) ** 2, axis=0) for _, j, _ in rows.values())
    assert fitter._step({"a.csv": np.arange(50)})[1]["seal_friction"] == 0.0


@pytest.mark.parametrize("delta_bic, cv_passed, enters, stays", [
    (-2.8, True, False, True),     # pre-yield flow beside the discovered terms, measured MR set: +28 % CV at 13.7 sigma
    (-14.6, True, True, True),     # the same effect entering in round 3
    (1.7, True, False, False),     # channel skew beside the discovered term, split fluid mass (BIC prefers without)
    (18.2, True, False, False),    # seal friction beside the discovered term, stroke-end friction
    (-264.9, False, False, False),  # entrained air beside the hysteresis and the term, free play seed 2 (CV +1.0 %)
])
def test_stricter_to_enter_than_to_stay(delta_bic, cv_passed, enters, stays):
    """The forward rule asks a decisive BIC gain, the backward step only that the BIC is still lower with the effect;
    both ask the CV test.  The cases are drops and entries read off the round-23 runs (docs/notes.md)."""
    from hybridsim.diagnosis.select import decisive, still_earns_its_place

    test = {"cv_passed": cv_passed}
    assert decisive(delta_bic, test) is enters
    assert still_earns_its_place(delta_bic, test) is stays


def test_the_backward_step_takes_the_model_the_last_effect_joined_instead_of_refitting_it(monkeypatch):
    """Bookkeeping only (the numerics stubbed): without the effect accepted last, the model is the one
    it joined, with that model's CV, and is not refitted; once an effect is dropped the models differ
    and every later one is refitted."""
    from hybridsim.diagnosis import select

    class Model:
        def __init__(self, label, names):
            self.label, self.effects, self.damper = label, {name: {} for name in names}, None

    def run(keep):
        refits, judged = [], []

        def refit(effects, start, **_):
            refits.append(tuple(sorted(effects)))
            return Model("refit", effects)

        def compare(reduced_cv, current_cv, name):
            judged.append((name, reduced_cv))
            return {"cv_passed": True, "cv_relative_gain": 0.0}

        monkeypatch.setattr(select, "effective_bic", lambda fit, prepared, n_eff=None: (0.0, 100.0, 0.5))
        monkeypatch.setattr(select, "holdout_gain", lambda full, reduced: 0.0)
        monkeypatch.setattr(select, "compare", compare)
        monkeypatch.setattr(select, "_cv_text", lambda test: "")
        monkeypatch.setattr(select, "still_earns_its_place", lambda delta, test: keep[judged[-1][0]])
        selection = select.Selection.__new__(select.Selection)
        selection.refit, selection.progress, selection.prepared, selection.candidates = refit, False, [], []
        selection.cross_validate = lambda fit: ("cv of", fit.label)
        selection.current, selection.current_cv, selection.accepted, selection.before_last = (
            Model("baseline", []), ("cv of", "baseline"), {}, None)
        for names in (["a"], ["a", "b"], ["a", "b", "c"]):
            selection.accept(names[-1], Model("+".join(names), names), ("cv of", "+".join(names)))
        selection.backward()
        return refits, judged, selection

    refits, judged, selection = run({"a": True, "b": True, "c": True})
    assert refits == [("b", "c"), ("a", "c")]  # without a, without b: refitted; without c: the model c joined
    assert judged[-1] == ("c", ("cv of", "a+b"))
    assert list(selection.accepted) == ["a", "b", "c"] and selection.current.label == "a+b+c"
    refits, judged, selection = run({"a": False, "b": True, "c": True})
    assert refits == [("b", "c"), ("c",), ("b",)]  # a dropped: the model c joined is no longer the one without c
    assert list(selection.accepted) == ["b", "c"] and selection.before_last is None
