"""hybridsim synth --generator catalogue: every effect and none, deterministic bytes, the truth kept outside the set.

The truth generator (the default since it was wired in) is tested in tests/test_prove.py.
"""

import hashlib
import json

import pytest

from hybridsim import effects
from hybridsim.app.cli import main
from hybridsim.model.config import load_config
from hybridsim.fitting.recordings import read_recording_set


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("effect", ["none"] + effects.catalogue_names())
def test_synth_writes_a_readable_set_and_the_truth_beside_it(tmp_path, effect):
    out = tmp_path / "set"
    assert main(["synth", "--generator", "catalogue", "--effect", effect, "--seed", "5", "--out", str(out), "--no-check"]) == 0
    truth_path = tmp_path / "set.truth.json"
    truth = json.loads(truth_path.read_text())
    assert truth["effect"] == effect and truth["seed"] == 5
    assert not any("truth" in p.name for p in out.iterdir())  # nothing in the set tells the answer
    config = load_config(out / "config.toml")
    recordings = read_recording_set(out, config=config)
    assert len(recordings) == 11
    assert {r.name for r in recordings} == set(truth["recordings"])
    # the seed's situation: viscosity about half, stiffness 3-4x low, yield higher than nominal
    factors = truth["base_factors_vs_nominal"]
    assert 0.4 <= factors["viscosity"] <= 0.6 and 0.25 <= factors["stiffness"] <= 0.35 and 1.1 <= factors["yield"] <= 1.3
    if effect != "none":
        size = effects.get(effect).size.name
        assert truth["effect_params"][size] != 0.0


def test_synth_is_deterministic_for_a_seed(tmp_path):
    for name in ("a", "b"):
        assert main(["synth", "--generator", "catalogue", "--effect", "field_lag", "--seed", "9", "--out", str(tmp_path / name), "--no-check"]) == 0
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert (tmp_path / "a.truth.json").read_bytes() == (tmp_path / "b.truth.json").read_bytes()
    assert main(["synth", "--generator", "catalogue", "--effect", "field_lag", "--seed", "10", "--out", str(tmp_path / "c"), "--no-check"]) == 0
    assert digest(tmp_path / "a") != digest(tmp_path / "c")


def test_synth_reports_plausibility_against_the_noise_floor(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["synth", "--generator", "catalogue", "--effect", "seal_friction", "--seed", "1", "--out", str(out), "--truth", str(tmp_path / "t.json")]) == 0
    truth = json.loads((tmp_path / "t.json").read_text())
    check = truth["baseline_check"]
    # the recalibrated seed model looks plausible overall (within a few noise floors), not perfect
    assert 1.0 < check["ratio_to_noise_floor"] < 5.0
    assert "noise floor" in capsys.readouterr().out


def test_synth_refuses_unknown_effect(tmp_path):
    assert main(["synth", "--effect", "magic", "--out", str(tmp_path / "x")]) == 2
