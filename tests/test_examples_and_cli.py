"""The example scripts run (so they cannot rot) and the command line keeps its contract."""

import json
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from hybridsim.app.cli import main

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_writes_its_figures(script, tmp_path):
    module = runpy.run_path(str(script))
    paths = module["main"](str(tmp_path))
    assert paths
    for path in paths:
        assert Path(path).stat().st_size > 10_000  # a real PNG with content
        assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_writes_contract_files(tmp_path):
    csv, js, png = tmp_path / "s.csv", tmp_path / "s.json", tmp_path / "s.png"
    status = main(["simulate", "--amplitude-mm", "8", "--frequency-hz", "2", "--field-kv-mm", "2", "--duration-s", "1",
                   "--dt", "1e-5", "--method", "lock", "--sample-hz", "1000", "--csv", str(csv), "--json", str(js), "--plot", str(png)])
    assert status == 0
    data = json.loads(js.read_text())
    for key in ("method", "dt_s", "steps", "loop_area_J", "peak_force_N", "events", "elapsed_s"):
        assert key in data
    assert data["method"] == "lock" and data["steps"] == 100000
    assert set(data["events"][0]) >= {"t_s", "from", "to", "cause"}
    lines = [line for line in csv.read_text().splitlines() if not line.startswith("#")]
    assert lines[0] == "t_s,x_m,F_N,E_kV_per_mm,x1_m,mode"
    assert len(lines) == 1 + 1001
    assert {line.rsplit(",", 1)[1] for line in lines[1:]} <= {"-1", "0", "1"}
    assert png.stat().st_size > 10_000


def test_compare_json(tmp_path):
    js = tmp_path / "c.json"
    status = main(["compare", "--field-schedule", "0:4,0.25:0,0.5:4", "--frequency-hz", "4", "--duration-s", "0.75", "--json", str(js)])
    assert status == 0
    data = json.loads(js.read_text())
    assert set(data) >= {"lock", "inverse", "reference", "loop_area_rel_diff", "force_max_abs_diff_N", "force_rms_diff_N"}
    assert data["loop_area_rel_diff"] < 1e-4


@pytest.mark.parametrize(
    "argv, words",
    [
        (["simulate", "--dt", "-1"], "--dt"),
        (["simulate", "--method", "inverse", "--dt", "4e-3", "--frequency-hz", "1"], "too large for stability"),
        (["simulate", "--field-kv-mm", "40"], "rated range"),
        (["simulate", "--field-schedule", "0:4,zero:1"], "--field-schedule"),
        (["simulate", "--config", "/nonexistent/rig.toml"], "/nonexistent/rig.toml"),
        (["simulate", "--no-such-option"], "unrecognized arguments"),
        (["diagnose", "/nonexistent", "--out", "/nonexistent/out", "--rounds", "0"], "--rounds"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, words):
    run = subprocess.run([sys.executable, "-m", "hybridsim", *argv], capture_output=True, text=True)
    assert run.returncode == 2
    assert words in run.stderr
    assert "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_bad_config_key_exit_2(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[lumped]\ndamping_N_s_m = -1\n")
    run = subprocess.run([sys.executable, "-m", "hybridsim", "simulate", "--config", str(path)], capture_output=True, text=True)
    assert run.returncode == 2
    assert "lumped.damping_N_s_m" in run.stderr and "line 2" in run.stderr


# --- exit status: 2 for the user's input, 1 for our own failures (one line, no traceback) ---

import math
import types

from hybridsim.errors import InputError as _InputError
from hybridsim.errors import NumericalError


def one_recording_set(folder):
    folder.mkdir()
    t = [i / 500 for i in range(2000)]
    lines = ["# hybridsim recording v1", "t_s,x_m,F_N,E_kV_per_mm"]
    lines += [f"{ti:.3f},{8e-3 * math.sin(4 * math.pi * ti):.9f},{1500 * math.cos(4 * math.pi * ti):.3f},2.0" for ti in t]
    (folder / "rec.csv").write_text("\n".join(lines) + "\n")
    return folder


def fake_fit(nrmse_fit, holdout=("rec.csv",)):
    data = {"params": {"fluid.viscosity_Pa_s": 0.1}, "stderr": {"fluid.viscosity_Pa_s": 0.01},
            "nrmse": {"rec.csv": nrmse_fit}, "nrmse_fit": nrmse_fit, "nrmse_holdout": float("nan") if not holdout else 0.05,
            "holdout": list(holdout)}
    return types.SimpleNamespace(to_json=lambda: dict(data), holdout=list(holdout))


def test_a_fit_ending_in_nan_exits_1_and_writes_nothing(tmp_path, monkeypatch, capsys):
    import hybridsim.fitting.calibration as calibration

    monkeypatch.setattr(calibration, "fit_recordings", lambda recordings, config, **options: fake_fit(float("nan")))
    folder = one_recording_set(tmp_path / "set")
    status = main(["fit", str(folder), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 1
    assert not (tmp_path / "out" / "fit.json").exists()
    assert "non-finite" in err and "nrmse_fit" in err and "calibration of" in err
    assert "Traceback" not in err and len([l for l in err.splitlines() if l.startswith("hybridsim:")]) == 1


def test_a_set_of_passive_tests_is_fitted_without_its_yield_law(tmp_path, capsys):
    """At zero field the yield force is zero whatever its coefficient: fitted, the coefficient had no
    standard error and ``fit`` refused the whole result.  Now it keeps the config's value and the rest
    is fitted.  The truth is the nominal damper itself (a passive Maxwell element: damping in series
    with the column stiffness), so the fitted damping must come back to it."""
    import numpy as np

    from hybridsim import nominal_config
    from hybridsim.fitting.recordings import write_recording
    from hybridsim.synthetic.generator import synthetic_recording

    folder = tmp_path / "passive"
    folder.mkdir()
    damper = nominal_config().damper()
    rng = np.random.default_rng(3)
    for frequency in (1.0, 2.0, 4.0):
        recording = synthetic_recording(damper, frequency_Hz=frequency, amplitude_m=8e-3, field=0.0,
                                        duration_s=2.5 / frequency, rng=rng, name=f"{frequency:g}Hz.csv")
        write_recording(folder / recording.name, recording.t_s, recording.x_m, recording.force_N, recording.control)
    assert main(["fit", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    data = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert data["params"]["fluid.yield_coeff_Pa"] == nominal_config().geometry.yield_coeff_Pa
    assert "fluid.yield_coeff_Pa" not in data["stderr"] and "fluid.viscosity_Pa_s" in data["stderr"]
    assert data["params"]["fluid.viscosity_Pa_s"] == pytest.approx(nominal_config().geometry.viscosity_Pa_s, rel=0.02)
    assert "fluid.yield_coeff_Pa = 943 (fixed)" in capsys.readouterr().out


def test_fit_json_check():
    from hybridsim.app.cli import _fit_json

    assert _fit_json(fake_fit(0.05), "set")["nrmse_fit"] == 0.05
    # nothing held out: the hold-out NRMSE is absent (null), not NaN, and that is no failure
    assert _fit_json(fake_fit(0.05, holdout=()), "set")["nrmse_holdout"] is None
    with pytest.raises(NumericalError, match="nrmse.rec.csv"):
        _fit_json(fake_fit(float("inf")), "set")


@pytest.mark.parametrize("error, status, words", [
    (NumericalError("chattering: the mode switched too often", status=1, time_s=0.5), 1, "numerical failure in simulate"),
    (RuntimeError("the flow step did not converge"), 1, "internal failure in simulate, simulation (lock)"),
    (FloatingPointError("overflow in the residual"), 1, "numerical failure in simulate"),
    (_InputError("must be positive", key="fluid.viscosity_Pa_s"), 2, "key 'fluid.viscosity_Pa_s'"),
])
def test_exit_status_by_kind_of_failure(monkeypatch, capsys, error, status, words):
    import hybridsim.simulation.methods as methods

    def fail(*arguments, **options):
        raise error

    monkeypatch.setattr(methods, "simulate", fail)
    assert main(["simulate"]) == status
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_diagnose_takes_its_rounds_from_the_command_line(tmp_path, monkeypatch):
    import hybridsim.diagnosis.pipeline as pipeline

    asked = {}

    def stop(recordings, config, **options):
        asked.update(options)
        raise NumericalError("stopped by the test", step="baseline")

    monkeypatch.setattr(pipeline, "diagnose", stop)
    folder = one_recording_set(tmp_path / "set")
    assert main(["diagnose", str(folder), "--out", str(tmp_path / "out"), "--rounds", "4", "--quiet"]) == 1
    assert asked["rounds"] == 4
    assert main(["diagnose", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    assert asked["rounds"] == 2


def test_a_single_recording_is_diagnosed_with_no_hold_out_and_says_so(tmp_path, capsys):
    """One recording leaves nothing to hold out: the hold-out NRMSE is NaN inside (null in JSON), and the
    command line and the report say "none held out" instead of printing nan."""
    folder = one_recording_set(tmp_path / "set")
    assert main(["diagnose", str(folder), "--out", str(tmp_path / "out"), "--peers", "none", "--rounds", "1", "--quiet"]) == 0
    assert "no recording held out" in capsys.readouterr().out
    report = (tmp_path / "out" / "report.md").read_text()
    assert "none held out" in report and not re.search(r"\bnan\b", report, flags=re.IGNORECASE)
    assert json.loads((tmp_path / "out" / "diagnosis.json").read_text())["final"]["nrmse_holdout"] is None


def test_a_numerical_failure_names_the_recording_and_the_step(tmp_path, monkeypatch, capsys):
    import hybridsim.diagnosis.pipeline as pipeline

    def fail(recordings, config, **options):
        raise NumericalError("sample times are not strictly increasing after the skew", recording="rec.csv",
                             step="refit of channel_skew")

    monkeypatch.setattr(pipeline, "diagnose", fail)
    folder = one_recording_set(tmp_path / "set")
    assert main(["diagnose", str(folder), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "numerical failure in diagnose, diagnosis of" in err
    assert "recording rec.csv" in err and "refit of channel_skew" in err


def test_internal_failure_in_a_subprocess_has_no_traceback(tmp_path):
    # the same through a real process and the console entry: exit 1, one line on stderr
    code = ("import sys, hybridsim.simulation.methods as m\n"
            "from hybridsim.errors import NumericalError\n"
            "def fail(*a, **k): raise NumericalError('the state became non-finite', status=2, time_s=0.1)\n"
            "m.simulate = fail\n"
            "from hybridsim.app.cli import main\n"
            "sys.exit(main(['simulate']))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 1
    assert "Traceback" not in run.stderr and "non-finite" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


# --- output paths, refused before any work (round 32: a new user's sweep) --------------------


@pytest.mark.parametrize("argv_tail, option, words", [
    (["--csv", "{tmp}/missing/run.csv"], "--csv", "does not exist"),
    (["--json", "{tmp}"], "--json", "is a folder"),
    (["--plot", "{tmp}/missing/run.png"], "--plot", "does not exist"),
])
def test_an_output_file_that_cannot_be_written_is_bad_input(tmp_path, capsys, argv_tail, option, words):
    argv = ["simulate", "--duration-s", "0.5", *[a.format(tmp=tmp_path) for a in argv_tail]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"key '{option}'" in err[0] and words in err[0]


def test_an_output_folder_that_is_a_file_is_bad_input_before_the_fit(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a folder\n")
    # the set is never read: the refusal comes first (a missing folder would otherwise be the error)
    for out in (blocker, blocker / "inside"):
        assert main(["fit", str(tmp_path / "no_such_set"), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "key '--out'" in err[0] and "is a file" in err[0]


def test_a_sample_rate_that_would_fill_the_memory_is_refused(capsys):
    from hybridsim.simulation.job import MAX_OUTPUT_SAMPLES

    # 0.1 s at 1e9 Hz is 1e8 samples: refused at once, not after gigabytes
    assert 0.1 * 1e9 > MAX_OUTPUT_SAMPLES
    assert main(["simulate", "--duration-s", "0.1", "--sample-hz", "1e9"]) == 2
    assert "key '--sample-hz'" in capsys.readouterr().err
    # 1e308 Hz: the count is infinite before it is an integer (it once exited 1 converting it)
    assert main(["simulate", "--duration-s", "10", "--sample-hz", "1e308"]) == 2
    assert "key '--sample-hz'" in capsys.readouterr().err


def test_an_existing_writable_file_is_an_output_whatever_its_folder(capsys):
    # /dev/null: the file itself is checked (for a user other than root its folder /dev is not writable)
    assert main(["simulate", "--duration-s", "0.5", "--json", "/dev/null"]) == 0


def test_a_run_shorter_than_a_period_says_its_loop_area_is_not_a_cycles(tmp_path, capsys):
    js = tmp_path / "short.json"
    assert main(["simulate", "--duration-s", "0.2", "--frequency-hz", "2", "--json", str(js)]) == 0
    captured = capsys.readouterr()
    assert "(0-0.2 s)" in captured.out and "shorter than one motion period" in captured.err
    summary = json.loads(js.read_text())
    assert summary["loop_window_s"] == [0.0, 0.2] and any("not a closed cycle" in w for w in summary["warnings"])
    # a whole period: the last cycle, and no warning
    assert main(["simulate", "--duration-s", "1", "--frequency-hz", "2", "--json", str(js)]) == 0
    assert "(0.5-1 s)" in capsys.readouterr().out and json.loads(js.read_text())["warnings"] == []


def test_a_config_with_a_byte_order_mark_reads_as_without(tmp_path):
    from hybridsim.model.config import load_config

    source = Path(__file__).parent.parent / "hybridsim" / "data" / "mr_lumped_default.toml"
    marked = tmp_path / "notepad.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + source.read_bytes())
    assert load_config(marked).damper() == load_config(source).damper()


def test_a_control_beyond_an_mr_range_is_not_told_about_er_breakdown(capsys):
    config = Path(__file__).parent.parent / "hybridsim" / "data" / "mr_lumped_default.toml"
    assert main(["simulate", "--config", str(config), "--field-kv-mm", "30", "--duration-s", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "30 A is beyond" in err and "ER fluids" not in err
    assert main(["simulate", "--field-kv-mm", "nan", "--duration-s", "0.5"]) == 2
    assert "key '--field-kv-mm/--field-schedule'" in capsys.readouterr().err


def test_an_amplitude_beyond_the_stroke_is_bad_input(capsys):
    # 1e300 mm once ran into the integrator and exited 1 as a numerical instability
    for amplitude in ("1e300", "600"):
        assert main(["simulate", "--amplitude-mm", amplitude, "--duration-s", "0.5"]) == 2
        assert "key '--amplitude-mm'" in capsys.readouterr().err
    assert main(["simulate", "--amplitude-mm", "50", "--frequency-hz", "0.5", "--duration-s", "2"]) == 0
