"""The open vocabulary: the feature library, the sparse regression, the kernel's discovered force, truth sets."""

import math

import numpy as np
import pytest

from hybridsim import SineMotion, FieldSchedule, effects, simulate
from hybridsim.diagnosis.discovery import (
    TERMS,
    WINDOWS_S,
    RecordingData,
    feature_matrix,
    reading,
    regress,
    run_discovery,
    since_last_reversal,
    stlsq,
    stlsq_gram,
)
from hybridsim.diagnosis.locate import structure_ratio
from hybridsim.diagnosis.pipeline import structured_residual_remains
from hybridsim.diagnosis.select import Refit, Selection
from hybridsim.effects import EffectContext
from hybridsim.effects.discovered import UNITS
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.preparation import prepare_all
from hybridsim.fitting.recordings import read_recording_set
from hybridsim.model.config import load_config, nominal_config
from hybridsim.synthetic.truth import write_truth_set


def column(matrix, term):
    return matrix[:, TERMS.index(term)]


def test_feature_library_values_and_units_on_a_hand_built_signal():
    t = np.arange(0.0, 1.0, 1e-3)
    x = 0.01 * np.sin(2 * math.pi * t)
    v = 0.02 * math.pi * np.cos(2 * math.pi * t)
    control = np.where(t >= 0.5, 2.0, 0.0)
    mode = np.where(np.abs(x) > 0.009, 0, 1)
    force = 300.0 * t
    library = feature_matrix(t, x, v, control, mode, force, control_lag_s=0.01, window_s=0.02)
    assert library.shape == (t.size, len(TERMS)) and set(UNITS) == set(TERMS)
    # reversals at 0.25 s and 0.75 s (the start counts as one)
    since = since_last_reversal(t, v)
    for time_s, expected in ((0.1, 0.1), (0.3, 0.05), (0.9, 0.15)):
        k = int(round(time_s * 1e3))
        assert since[k] == pytest.approx(expected, abs=1e-9)
    np.testing.assert_array_equal(column(library, "since_reversal_N_per_s"), since)
    # the control held between samples through tau u_lag' = u - u_lag, exactly
    after = t >= 0.5
    np.testing.assert_allclose(column(library, "u_lag_N")[after], 2.0 * (1.0 - np.exp(-(t[after] - 0.5) / 0.01)), atol=1e-12)
    np.testing.assert_array_equal(column(library, "u_lag_N")[~after], 0.0)
    # dF/dt: backward difference of the force, 0 at the first sample
    np.testing.assert_allclose(column(library, "force_rate_s")[1:], 300.0, rtol=1e-9)
    assert column(library, "force_rate_s")[0] == 0.0
    sign = np.sign(v)
    np.testing.assert_array_equal(column(library, "u_sign_v_N"), control * sign)
    np.testing.assert_array_equal(column(library, "x2_sign_v_N_per_m2"), x**2 * sign)
    np.testing.assert_array_equal(column(library, "x_abs_x_N_per_m2"), x * np.abs(x))
    np.testing.assert_array_equal(column(library, "locked_sign_v_N"), (mode == 0) * sign)
    np.testing.assert_array_equal(column(library, "window_sign_v_N"), (since < 0.02) * sign)
    np.testing.assert_array_equal(column(library, "time_N_per_s"), t)


def test_gram_stlsq_is_pysindy_stlsq():
    rng = np.random.default_rng(4)
    design = rng.standard_normal((2000, 8))
    design /= np.linalg.norm(design, axis=0)
    target = 3.0 * design[:, 1] - 1.5 * design[:, 5] + 0.05 * rng.standard_normal(2000)
    for threshold in (0.0, 0.5, 1.0, 2.0):
        np.testing.assert_allclose(stlsq_gram(design.T @ design, design.T @ target, threshold),
                                   stlsq(design, target, threshold), rtol=1e-8, atol=1e-10)


def _planted(rng, residual_of):
    """Five recordings' :class:`RecordingData` with the residual ``residual_of(t, v, u)`` and a base that holds v."""
    data = []
    for i, (frequency, level) in enumerate([(1.0, 0.5), (2.0, 1.0), (3.0, 2.0), (1.5, 0.0), (2.5, 1.5)]):
        t = np.arange(0.0, 3.0 / frequency, 1e-3)
        x = 0.008 * np.sin(2 * math.pi * frequency * t)
        v = 0.008 * 2 * math.pi * frequency * np.cos(2 * math.pi * frequency * t)
        mode = np.where(np.abs(np.sin(2 * math.pi * frequency * t)) > 0.9, 0, 1)
        control = np.full(t.size, level)
        raw = {w: feature_matrix(t, x, v, control, mode, 1e3 * np.tanh(v / 0.01), control_lag_s=0.01, window_s=w)
               for w in WINDOWS_S}
        centre = lambda a: a - a.mean(axis=0)  # noqa: E731
        base = centre(np.column_stack([v, np.tanh(v / 0.01) * (1 + level)]))  # a viscosity and a yield direction
        state = {"x": x, "locked": mode == 0, "since_reversal": since_last_reversal(t, v),
                 "after_step": np.zeros(t.size, dtype=bool), "period_s": 1.0 / frequency}
        data.append(RecordingData(f"r{i}", centre(residual_of(t, v, control)), {w: centre(m) for w, m in raw.items()},
                                  raw, base, state, 1.0))
    return data


def test_sparse_regression_recovers_a_planted_term_and_rejects_noise():
    rng = np.random.default_rng(3)
    # 50 N x (u / 1 unit) x sign(v) under 5 N of white noise
    data = _planted(rng, lambda t, v, u: 50.0 * u * np.sign(v) + rng.normal(0.0, 5.0, t.size))
    proposal = regress(data)
    assert proposal.terms == ["u_sign_v_N"]
    assert proposal.coefficients["u_sign_v_N"] == pytest.approx(50.0, abs=4 * proposal.stderr["u_sign_v_N"])
    assert 0 < proposal.stderr["u_sign_v_N"] < 1.0 and proposal.cv_gain > 0.5
    # the term in v only refits the base's viscosity: removed before any fit
    assert "v_N_s_per_m" in proposal.removed and "refits the base" in proposal.removed["v_N_s_per_m"]
    noise = regress(_planted(rng, lambda t, v, u: rng.normal(0.0, 5.0, t.size)))
    assert noise.terms == [] and noise.cv_gain < 0.03


def test_reading_names_units_regime_and_resemblance():
    text, resembles = reading("u_sign_v_N", 64.0, 3.0, regime="in the flow regime (post-yield)", stiffness_N_m=1e6,
                              control_unit="A", window_s=0.005, reach_m=0.01)
    assert "64 ± 3 N × (u / 1 A) × sign(v) in the flow regime" in text and "not in the catalogue" in text
    assert resembles is None
    text, _ = reading("locked_sign_v_N", -200.0, 5.0, regime="while the damper is locked (pre-yield)",
                      stiffness_N_m=1e6, control_unit="kV_per_mm", window_s=0.005, reach_m=0.01)
    assert "free play of about 0.1 mm" in text  # 200 N / (2 x 1e6 N/m)
    assert reading("sign_v_N", 40.0, 2.0, regime="in every regime", stiffness_N_m=1e6, control_unit="A",
                   window_s=0.005, reach_m=0.01)[1] == "seal_friction"
    text, resembles = reading("window_sign_v_N", 19.5, 2.0, regime="in a window after each piston reversal",
                              stiffness_N_m=1e6, control_unit="A", window_s=0.005, reach_m=0.01)
    assert "breakaway friction" in text and resembles == "seal_friction"
    # a force falling with speed in proportion to the control is a yield loss, not a viscosity
    text, resembles = reading("u_v_N_s_per_m", -308.0, 2.0, regime="in every regime", stiffness_N_m=1e6,
                              control_unit="kV_per_mm", window_s=0.005, reach_m=0.01)
    assert "yield lost" in text and resembles == "flow_yield_loss"
    assert reading("u_v_N_s_per_m", 57.0, 4.0, regime="in every regime", stiffness_N_m=1e6, control_unit="A",
                   window_s=0.005, reach_m=0.01)[1] == "field_viscosity"
    # what a term resembles is a name of the catalogue as it is now, of either sign
    for term in UNITS:
        for value in (-5.0, 5.0):
            _, resembles = reading(term, value, 1.0, regime="in every regime", stiffness_N_m=1e6, control_unit="A",
                                   window_s=0.005, reach_m=0.01)
            assert resembles is None or resembles in effects.catalogue_names(), (term, resembles)
    from hybridsim.diagnosis.report import _resemblance
    assert "accepted above" in _resemblance("seal_friction", ["seal_friction", "entrained_air"])
    assert "not accepted" in _resemblance("field_viscosity", ["seal_friction"]) and _resemblance(None, []) == ""


def test_discovered_is_registered_but_no_catalogue_candidate():
    assert "discovered" in effects.names() and "discovered" not in effects.catalogue_names()
    effect = effects.get("discovered")
    assert effect.sparse and not effect.catalogue


def test_kernel_discovered_force_is_the_closed_form():
    damper = nominal_config().damper()
    schedule = FieldSchedule.square_wave(2.0, 0.5, 2.0, 1.5)
    motion = SineMotion(0.008, 2.0)
    # a window that no sample time sits on the edge of (the indicator is discontinuous there)
    coefficients = {"sign_v_N": 30.0, "u_sign_v_N": 20.0, "locked_sign_v_N": -50.0, "x2_sign_v_N_per_m2": 1e5,
                    "window_sign_v_N": 40.0, "u_lag_N": 7.0, "force_rate_s": 1e-3, "time_N_per_s": 3.0,
                    "reversal_window_s": 0.0047}
    seed = simulate(damper, motion, schedule, duration_s=1.5, dt_s=1e-4)
    extended = simulate(damper, motion, schedule, duration_s=1.5, dt_s=1e-4, effects={"discovered": coefficients})
    # a parallel force: the damper's own state is untouched
    np.testing.assert_array_equal(extended.x1, seed.x1)
    np.testing.assert_array_equal(extended.mode, seed.mode)
    x, v, _ = motion.evaluate(extended.t)
    library = feature_matrix(extended.t, x, v, schedule.value_at(extended.t), extended.mode, seed.force,
                             control_lag_s=0.01, window_s=0.0047)
    expected = sum(value * column(library, term) for term, value in coefficients.items() if term in TERMS)
    # rounding only: the kernel's reversal times are interpolated between steps, the library's between samples
    np.testing.assert_allclose(extended.force - seed.force, expected, atol=1e-6 * np.max(np.abs(seed.force)))
    assert np.max(np.abs(expected)) > 50.0


def _short_diagnosis(tmp_path, seed, kind):
    """Baseline and discovery (the catalogue rounds left out, to keep the test short) on a truth set."""
    folder = tmp_path / f"{kind}_{seed}"
    write_truth_set(seed, folder, effects=kind, measure_visibility=False)
    config = load_config(folder / "config.toml")
    prepared = prepare_all(read_recording_set(folder, config=config))
    baseline = fit_recordings(prepared, config)
    selection = Selection(Refit(prepared, config, baseline.holdout), baseline)
    gate = structured_residual_remains(baseline, prepared), structure_ratio(baseline, prepared)
    discovered, summary = run_discovery(selection, context=EffectContext.of(config), round_number=1)
    return baseline, selection, discovered, summary, gate


def test_free_play_truth_set_gives_an_accepted_discovered_term_in_the_right_regime(tmp_path):
    baseline, selection, discovered, summary, (structured, _) = _short_diagnosis(tmp_path, 1, "free_play")
    assert structured  # the pipeline's gate opens discovery here
    assert summary["accepted"] and list(selection.accepted) == ["discovered"]
    (entry,) = discovered
    read = " ".join(r["reading"] for r in entry["readings"])
    assert "free play" in read
    assert any(r["regime"] in ("while the damper is locked (pre-yield)", "in a window after each piston reversal")
               for r in entry["readings"])
    assert selection.current.nrmse_holdout < 0.7 * baseline.nrmse_holdout


def test_no_discovered_term_on_a_null_set(tmp_path):
    _, selection, discovered, summary, (structured, white_ratio) = _short_diagnosis(tmp_path, 2, "none")  # AR(1) noise
    # the gate judges against the coloured noise: this null's rms is far above a white floor (4.3x
    # when measured), a gate on that would have opened discovery on noise alone
    assert white_ratio > 2.0 and not structured
    assert discovered == [] and not summary["accepted"] and "discovered" not in selection.accepted


def test_the_projection_basis_has_no_direction_a_zero_column_would_add():
    # closed form: the span of [a, 0, b] is that of [a, b]; a QR of the three returns a third, arbitrary
    # direction, and a feature orthogonal to a and b would lose its part along it
    from hybridsim.diagnosis.discovery import orthonormal_basis

    rng = np.random.default_rng(11)
    a, b, feature = rng.standard_normal((3, 400))
    basis = orthonormal_basis(np.column_stack([a, np.zeros(400), b]))
    assert basis.shape == (400, 2)
    np.testing.assert_allclose(basis.T @ basis, np.eye(2), atol=1e-12)
    reference = np.linalg.qr(np.column_stack([a, b]))[0]
    np.testing.assert_allclose(basis @ (basis.T @ feature), reference @ (reference.T @ feature), atol=1e-10)
    assert orthonormal_basis(np.zeros((400, 2))).shape == (400, 0)


def test_discovery_steps_a_fluid_mass_behind_a_joint_as_the_fit_does(tmp_path):
    """The discovery's simulation of the current model takes the fit's step (``Assembly.fit_step_s``): a
    joint ringing at about 500 Hz on 1 kHz samples is more than a radian per recording step, which
    ``simulate`` refused in this round's first form (a proof set's diagnosis stopped there, exit 1);
    the discovery's data are then built from a simulation that follows the ringing."""
    from types import SimpleNamespace

    from hybridsim import effects
    from hybridsim.diagnosis.discovery import recording_data
    from hybridsim.fitting.calibration import prepare_recording
    from hybridsim.fitting.recordings import read_recording
    from hybridsim.model.config import nominal_config
    from hybridsim.synthetic.generator import write_set

    root = tmp_path / "set"
    write_set("none", 0, root)
    config = nominal_config()
    p = prepare_recording(read_recording(root / "field_steps_4Hz.csv", config=config))
    damper = config.damper()
    active = {"fluid_inertia": effects.get("fluid_inertia").complete({"fluid_mass_kg": 2.0, "joint_compliance_share": 0.4})}
    ring = effects.assemble(active, damper).joint_ring_rate_rad_s
    assert ring * p.dt_s > effects.JOINT_STEP_LIMIT  # the recording's step alone is refused
    fit = SimpleNamespace(damper=damper, free=["damping_N_s_m"], force_offsets_N={})
    data = recording_data(p, fit, active, None, control_lag_s=0.05)
    assert data is not None
