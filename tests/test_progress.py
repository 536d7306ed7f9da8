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
