"""synth and prove on the truth generator (the default): selections, sets that the fit reads, prove.json end to end.

The end-to-end runs use a tiny drawn set (four short tests at 500 Hz, patched into
the generator's plan) so the diagnosis takes seconds; the full proof is the
``hybridsim prove`` command itself.
"""

import json

import pytest

from hybridsim.app.cli import main
from hybridsim.errors import InputError
from hybridsim.synthetic import proof
from hybridsim.synthetic import truth as T


def _tiny_plan(rng, sample_hz, **_):
    """Four short tests: two field levels (two tests at one, so a hold-out exists) and one square switching test."""
    return (
        T.TestSpec("01_1.370Hz_2.00kVmm.csv", 1.37, 6e-3, 0.4, 2.2, (0.0,), (2.0,)),
        T.TestSpec("02_2.730Hz_2.00kVmm.csv", 2.73, 5e-3, 1.1, 1.2, (0.0,), (2.0,)),
        T.TestSpec("03_1.910Hz_0.00kVmm.csv", 1.91, 8e-3, 2.0, 1.6, (0.0,), (0.0,)),
        T.TestSpec("04_2.170Hz_square_switching.csv", 2.17, 6e-3, 0.7, 1.4, (0.0, 0.35, 0.7, 1.05), (3.0, 0.5, 3.0, 0.5)),
    )


@pytest.fixture
def tiny_sets(monkeypatch):
    monkeypatch.setattr(T, "draw_plan", _tiny_plan)
    monkeypatch.setattr(T, "SAMPLE_RATES_HZ", (500.0,))


def test_default_selection_has_nulls_singles_and_seven_rig_pairs():
    cases = proof.proof_cases()
    by = {category: [c for c in cases if c.category == category] for category in ("null", "single", "pair")}
    assert [c.coloured_noise for c in by["null"]] == [False, True]
    assert len(by["pair"]) >= 7 and ("slew_limited_field_lag", "two_node_thermal") in [c.effects for c in by["pair"]]
    # the default runs what the catalogue can name; out-of-catalogue forms only with "outside"/"all"
    assert all(T.EFFECT_KINDS[k].catalogue_name != "discovered" for c in cases for k in c.effects)
    assert {c.effects[0] for c in by["single"]} == {k for k, cls in T.EFFECT_KINDS.items() if cls.catalogue_name != "discovered"}
    outside = proof.proof_cases(["outside"])
    assert {"free_play", "stroke_end_friction"} <= {c.label for c in outside}
    assert len(proof.proof_cases(["all"])) == 2 + len(T.EFFECT_KINDS) + len(T.EFFECT_PAIRS)
    # catalogue names choose the truth form the catalogue names; a pair by '+'
    assert [c.effects for c in proof.proof_cases(["seal_friction", "field_lag+thermal_drift", "none"])] == [
        (), (), ("stribeck_friction",), ("slew_limited_field_lag", "two_node_thermal")]
    for bad in (["magic"], ["seal_friction+seal_friction"], [" "]):
        with pytest.raises(InputError):
            proof.proof_cases(bad)
    seeds = {proof.set_seed(s, c.label) for s in range(5) for c in cases}
    assert len(seeds) == 5 * len(cases)  # every set of a proof is drawn from its own seed


def test_synth_uses_the_truth_generator_by_default_and_fit_reads_the_set(tiny_sets, tmp_path):
    out = tmp_path / "set"
    assert main(["synth", "--effect", "seal_friction+entrained_air", "--seed", "4", "--out", str(out), "--no-check"]) == 0
    truth = json.loads((tmp_path / "set.truth.json").read_text())
    assert truth["generator"] == "hybridsim.synthetic.truth" and truth["seed"] == 4
    assert truth["expected_names"] == ["entrained_air", "seal_friction"]
    assert sorted(e["kind"] for e in truth["effects"]) == ["polytropic_air", "stribeck_friction"]
    assert not any("truth" in p.name for p in out.iterdir())
    assert main(["fit", str(out), "--out", str(tmp_path / "fit")]) == 0
    fitted = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert set(fitted["nrmse"]) == set(truth["recordings"]) and fitted["holdout"]


def test_synth_refuses_bad_truth_effects(tmp_path):
    for effect in ("magic", "seal_friction+magic", "stribeck_friction+seal_friction", "a+b+c"):
        assert main(["synth", "--effect", effect, "--out", str(tmp_path / "x")]) == 2
    assert main(["prove", "--kinds", "nulls", "--generator", "catalogue", "--out", str(tmp_path / "p")]) == 2
    assert main(["prove", "--seeds", "0", "--out", str(tmp_path / "p")]) == 2


def test_prove_on_a_tiny_coloured_null_writes_the_contract(tiny_sets, tmp_path, monkeypatch, capsys):
    out = tmp_path / "prove"
    assert main(["prove", "--kinds", "none/coloured", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "prove [1/1] seed 0 none/coloured" in printed and "confusion" in printed
    summary = json.loads((out / "prove.json").read_text())
    assert summary["generator"] == "truth" and summary["complete"] and summary["total"] == summary["planned"] == 1
    (run,) = summary["runs"]
    assert "error" not in run, run.get("error")
    assert run["noise"]["kind"] == "AR(1)" and 0.9 <= run["noise"]["correlation"] <= 0.99
    assert run["expected"] == [] and run["exact"] == (run["named"] == [])
    assert sum(summary["confusion"]["none/coloured"].values()) == 1
    assert summary["rates"]["null"]["total"] == 1
    assert summary["rates"]["null"]["false_alarms"] == (1 if run["named"] else 0)
    for key in ("nrmse_fit_before", "nrmse_fit_after", "nrmse_holdout_before", "nrmse_holdout_after",
                "noise_floor", "holdout_after_to_floor", "verdict", "cross_validation", "candidates", "sample_hz", "recordings"):
        assert key in run
    assert run["recordings"] == 4 and run["sample_hz"] == 500.0
    assert 0.0 < run["noise_floor"] < 0.05 and run["holdout_after_to_floor"] > 0.5

    # --resume keeps the finished run and diagnoses nothing again
    def refuse(folder):
        raise AssertionError("a finished run was diagnosed again")

    monkeypatch.setattr(proof, "_diagnose_folder", refuse)
    assert main(["prove", "--kinds", "none/coloured", "--out", str(out), "--resume"]) == 0
    again = json.loads((out / "prove.json").read_text())
    assert again["runs"] == summary["runs"]
