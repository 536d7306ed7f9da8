"""The example scripts run (so they cannot rot) and the command line keeps its contract."""

import json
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
