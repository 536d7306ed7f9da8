"""Progress on stderr: a tqdm bar in a terminal, the plain lines in logs and with --quiet."""

import io

import numpy as np

from hybridsim.app.cli import main
from hybridsim.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def report(stream, **options):
    with Progress(10, description="sweep", unit="sets", stream=stream, **options) as progress:
        progress.update(4)
        progress.update(6, status="last chunk")
    return progress


def test_plain_lines_when_not_a_terminal():
    stream = io.StringIO()
    progress = report(stream)
    assert not progress.shows_bar
    assert stream.getvalue().splitlines() == ["sweep: 4/10 sets", "sweep: 10/10 sets (last chunk)"]


def test_plain_lines_in_a_terminal_with_quiet():
    stream = Terminal()
    assert not report(stream, quiet=True).shows_bar
    assert stream.getvalue().splitlines() == ["sweep: 4/10 sets", "sweep: 10/10 sets (last chunk)"]


def test_a_bar_in_a_terminal():
    stream = Terminal()
    progress = report(stream)
    assert progress.shows_bar
    text = stream.getvalue()
    assert "sweep" in text and "10/10" in text and "last chunk" in text
    assert "sweep: 4/10 sets" not in text  # the bar, not the plain lines


def test_sweep_command_reports_every_set_and_keeps_its_table(tmp_path, capsys):
    ranges = tmp_path / "ranges.toml"
    ranges.write_text('[job]\nduration_s = 0.5\ndt = 2e-5\n[ranges]\n"fluid.viscosity_Pa_s" = [0.1, 0.2, 0.3]\n')
    table = {}
    for flag in ([], ["--quiet"]):
        out = tmp_path / f"table{len(flag)}.csv"
        assert main(["sweep", str(ranges), "--out", str(out), *flag]) == 0
        err = capsys.readouterr().err.splitlines()
        assert err and err[-1] == "sweep: 3/3 sets"  # captured stderr is no terminal: the plain lines
        table[len(flag)] = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.array_equal(table[0], table[1]) and table[0].shape == (3, 5)


# --- fit, diagnose and prove: a bar in a terminal, their own lines otherwise and with --quiet ---

import math
import sys

import pytest


def test_steps_with_notes_print_only_the_notes_without_a_bar():
    stream = io.StringIO()
    with Progress(3, description="fit", unit="evaluations", stream=stream, count_lines=False) as progress:
        progress.update(1)
        progress.note("step 1, viscosity")
        progress.update(2, status="cost 4")
    assert not progress.shows_bar
    assert stream.getvalue().splitlines() == ["fit: step 1, viscosity"]
    terminal = Terminal()
    with Progress(3, description="fit", unit="evaluations", stream=terminal, count_lines=False) as progress:
        progress.note("step 1, viscosity")
        progress.update(3)
    assert progress.shows_bar
    assert "step 1, viscosity" in terminal.getvalue() and "3/3" in terminal.getvalue()
    assert "fit: step 1, viscosity" not in terminal.getvalue()


def test_a_result_line_goes_to_its_file_with_or_without_a_bar():
    for stream in (io.StringIO(), Terminal()):
        out = io.StringIO()
        with Progress(1, description="prove", stream=stream, count_lines=False) as progress:
            progress.write("prove: seed 0 -> none", file=out)
        assert out.getvalue() == "prove: seed 0 -> none\n"


@pytest.fixture(scope="module")
def one_recording(tmp_path_factory):
    # 1.5 s at 500 Hz, one control level: a fit of a few evaluations takes about a second
    from hybridsim.fitting.recordings import read_recording_set

    folder = tmp_path_factory.mktemp("progress") / "set"
    folder.mkdir()
    t = [i / 500 for i in range(750)]
    lines = ["# hybridsim recording v1", "t_s,x_m,F_N,E_kV_per_mm"]
    lines += [f"{ti:.3f},{8e-3 * math.sin(4 * math.pi * ti):.9f},{1500 * math.cos(4 * math.pi * ti):.3f},2.0" for ti in t]
    (folder / "rec.csv").write_text("\n".join(lines) + "\n")
    return read_recording_set(folder)


@pytest.mark.parametrize("terminal, quiet, bar", [(True, False, True), (True, True, False), (False, False, False)])
def test_fit_shows_a_bar_only_in_a_terminal_without_quiet(one_recording, monkeypatch, terminal, quiet, bar):
    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim.model.config import nominal_config

    stream = Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    result = fit_recordings(one_recording, nominal_config(), holdout=[], progress=True, quiet=quiet, max_nfev=4)
    text = stream.getvalue()
    assert ("evaluations" in text) == bar  # the bar's unit
    if terminal and not bar:
        assert "\rfit: evaluation 1, cost" in text  # the line rewritten in place, as before
    if not terminal:
        # a log: one line per residual evaluation, none for a Jacobian's base point (the same cost)
        evaluations = [line for line in text.splitlines() if line.startswith("fit: evaluation")]
        assert evaluations and "\r" not in text
        # numbered 1, 2, 3, ...: a Jacobian's base point (it repeated the cost just before it) has no line
        numbers = [int(line.split(",")[0].split()[-1]) for line in evaluations]
        assert numbers == list(range(1, len(numbers) + 1)), evaluations
    assert ("fit: step 2, stiffness" in text) == (not bar)  # the updating procedure's lines
    # the report changes nothing of the fit
    silent = fit_recordings(one_recording, nominal_config(), holdout=[], max_nfev=4)
    assert result.params == silent.params and result.nfev == silent.nfev >= 1


def test_diagnose_shows_a_bar_only_in_a_terminal_without_quiet(one_recording, monkeypatch):
    from hybridsim.diagnosis.pipeline import diagnose
    from hybridsim.model.config import nominal_config

    texts = {}
    for quiet in (False, True):
        stream = Terminal()
        monkeypatch.setattr(sys, "stderr", stream)
        # rounds=0: the baseline and the location only, enough to see the bar and the lines
        diagnose(one_recording, nominal_config(), progress=True, quiet=quiet, rounds=0)
        texts[quiet] = stream.getvalue()
    assert "steps" in texts[False] and "diagnose: baseline: calibrating" not in texts[False]
    assert "steps" not in texts[True] and "diagnose: baseline: calibrating the seed model on 1 recordings" in texts[True]


@pytest.mark.parametrize("command, target", [("fit", "hybridsim.fitting.calibration.fit_recordings"),
                                             ("diagnose", "hybridsim.diagnosis.pipeline.diagnose"),
                                             ("prove", "hybridsim.synthetic.proof.run_proof")])
def test_the_commands_pass_quiet(command, target, tmp_path, monkeypatch, capsys):
    module_name, function = target.rsplit(".", 1)
    module = __import__(module_name, fromlist=[function])
    seen = []

    class Stop(Exception):
        pass

    def record(*arguments, **options):
        seen.append(options.get("quiet"))
        raise Stop

    monkeypatch.setattr(module, function, record)
    folder = tmp_path / "set"
    folder.mkdir()
    (folder / "rec.csv").write_text("# hybridsim recording v1\nt_s,x_m,F_N,E_kV_per_mm\n"
                                    + "".join(f"{i / 500:.3f},{1e-3 * math.sin(i / 10):.6f},{i % 7}.0,2.0\n" for i in range(600)))
    arguments = ["prove", "--out", str(tmp_path / "out")] if command == "prove" else [command, str(folder), "--out", str(tmp_path / "out")]
    for flag in ([], ["--quiet"]):
        assert main(arguments + flag) == 1  # Stop is an internal error: exit 1
    capsys.readouterr()
    assert seen == [False, True]


def test_a_progress_line_without_a_hold_out_says_so():
    from hybridsim.diagnosis.progress import holdout_text

    # a set of one recording holds nothing out: its hold-out NRMSE and gain are NaN
    assert holdout_text(float("nan"), float("nan")) == "no hold-out"
    assert holdout_text(float("nan")) == "no hold-out"
    assert holdout_text(0.12345, 0.05) == "hold-out 0.1235 (+5.0%)"
    assert holdout_text(0.1) == "hold-out 0.1000"
