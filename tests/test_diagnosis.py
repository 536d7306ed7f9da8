"""The diagnosis: its contract (diagnosis.json keys, report, figures) and blind runs on concealed data."""

import json

import pytest

from hybridsim import effects
from hybridsim.app.cli import main
from hybridsim.errors import InputError
from hybridsim.model.config import load_config, nominal_config
from hybridsim.diagnosis import diagnose
from hybridsim.fitting.recordings import read_recording_set
from hybridsim.synthetic.generator import write_set


@pytest.fixture(scope="module")
def friction_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sets") / "friction"
    write_set("seal_friction", 2, folder)
    return folder


@pytest.fixture(scope="module")
def friction_diagnosis(friction_set):
    config = load_config(friction_set / "config.toml")
    return diagnose(read_recording_set(friction_set, config=config), config, peers=("bouc_wen",))


def test_diagnose_command_writes_the_contract(friction_set, friction_diagnosis, tmp_path, monkeypatch):
    # the command's own work (reading the set and config, the report, the exit status) on the
    # diagnosis computed once for this module -- the diagnosis itself is tested below
    import hybridsim.diagnosis
    import hybridsim.diagnosis.pipeline

    seen = {}

    def diagnose_once(recordings, config, **options):
        seen["recordings"] = sorted(r.name for r in recordings)
        return friction_diagnosis

    # the public name and the module that defines it (whichever the command imports)
    for module in (hybridsim.diagnosis, hybridsim.diagnosis.pipeline):
        monkeypatch.setattr(module, "diagnose", diagnose_once)
    out = tmp_path / "diag"
    assert main(["diagnose", str(friction_set), "--config", str(friction_set / "config.toml"), "--out", str(out)]) == 0
    assert seen["recordings"] == sorted(p.name for p in friction_set.glob("*.csv"))
    data = json.loads((out / "diagnosis.json").read_text())
    for key in ("baseline", "mismatch", "candidates", "missing_physics", "final"):
        assert key in data
    for key in ("params", "nrmse_fit", "nrmse_holdout"):
        assert key in data["baseline"] and key in data["final"]
    for entry in data["mismatch"]:
        assert set(entry) >= {"regime", "recordings", "windows_s", "share"}
    for candidate in data["candidates"]:
        assert set(candidate) >= {"name", "params", "nrmse_fit", "nrmse_holdout", "delta_bic", "accepted"}
        assert candidate["name"] in effects.names()
    assert all(name in effects.names() for name in data["missing_physics"])
    assert data["final_structure"]["rms_to_white_floor"] == pytest.approx(
        friction_diagnosis.final_location["structure"]["rms_to_white_floor"])
    assert [m["regime"] for m in data["final_mismatch"]] == [m["regime"] for m in friction_diagnosis.final_location["mismatch"]]
    assert data["search"] == {"rounds": 2, "shortlist": 3}
    report = (out / "report.md").read_text()
    assert "Verdict" in report and "hold-out" in report
    worst = max(friction_diagnosis.final.nrmse, key=friction_diagnosis.final.nrmse.get)
    assert "## What remains" in report and f"{worst} {friction_diagnosis.final.nrmse[worst]:.3f}" in report
    for figure in ("before_worst.png", "after_worst.png", "residual_map.png"):
        assert (out / "figures" / figure).stat().st_size > 10_000


def test_concealed_seal_friction_is_named_and_the_holdout_improves(friction_set, friction_diagnosis):
    result = friction_diagnosis
    truth = json.loads((friction_set.parent / "friction.truth.json").read_text())
    assert result.missing_physics[:1] == ["seal_friction"]
    assert result.final.nrmse_holdout < result.baseline.nrmse_holdout
    fitted = result.final.params["effects.seal_friction.friction_force_N"]
    assert fitted == pytest.approx(truth["effect_params"]["friction_force_N"], rel=0.25)
    # a Coulomb force is a square wave in sign(v): its residual spreads over the whole cycle, so no
    # regime need stand out -- but the baseline residual is structured and the diagnosed model removes it
    from hybridsim.diagnosis.locate import structure_ratio

    assert result.location["structure"]["structured"]
    assert structure_ratio(result.final, result.prepared) < 0.8 * result.location["structure"]["rms_to_white_floor"]
    # what remains is located on the diagnosed model itself (the white-floor ratio above, computed again here)
    assert result.final_location["structure"]["rms_to_white_floor"] == pytest.approx(structure_ratio(result.final, result.prepared))
    from hybridsim.diagnosis.noise import coloured_structure_ratio

    assert result.final_location["structure"]["synchronous_to_coloured_floor"] == pytest.approx(
        coloured_structure_ratio(result.final, result.prepared), rel=1e-12)


def test_nothing_concealed_nothing_named(tmp_path):
    folder = tmp_path / "none"
    write_set("none", 4, folder)
    config = load_config(folder / "config.toml")
    result = diagnose(read_recording_set(folder, config=config), config)
    assert result.missing_physics == []
    assert "no candidate explains" in result.verdict or result.verdict == "no missing physics found"


def test_peers_are_fitted_with_the_same_split_and_reported_beside(friction_diagnosis, tmp_path):
    # the report's peer section and the diagnosis.json "peers" key, on a Bouc-Wen fitted to the same
    # prepared recordings with the baseline's hold-out split
    from dataclasses import replace

    from hybridsim.diagnosis import write_report
    from hybridsim.peers import fit_peer

    # the diagnosis fitted the peer itself, with the baseline's split; a refit from outside agrees
    peer = friction_diagnosis.peers["bouc_wen"]
    assert peer.holdout == friction_diagnosis.baseline.holdout
    again = fit_peer(friction_diagnosis.prepared, "bouc_wen", holdout=friction_diagnosis.baseline.holdout)
    assert again.params == peer.params
    assert set(peer.nrmse) == {p.name for p in friction_diagnosis.prepared}
    # a Bouc-Wen has no yield lock: on this ER set it must do worse than the recalibrated seed model
    assert friction_diagnosis.baseline.nrmse_fit < peer.nrmse_fit < 1.0
    json_path, report_path = write_report(friction_diagnosis, tmp_path / "out")
    data = json.loads(json_path.read_text())
    assert data["peers"]["bouc_wen"]["nrmse_holdout"] == pytest.approx(peer.nrmse_holdout)
    assert set(data["peers"]["bouc_wen"]["params"]) == set(peer.params)
    report = report_path.read_text()
    assert "## Beside the models engineers fit today" in report
    assert f"| bouc_wen | {len(peer.params)} | {peer.nrmse_fit:.4f} | {peer.nrmse_holdout:.4f} |" in report


def test_the_diagnose_command_fits_both_peers_by_default_and_refuses_unknown_ones(friction_set, friction_diagnosis,
                                                                                  tmp_path, monkeypatch):
    import hybridsim.diagnosis.pipeline

    seen = {}

    def diagnose_once(recordings, config, **options):
        seen.update(options)
        return friction_diagnosis

    monkeypatch.setattr(hybridsim.diagnosis.pipeline, "diagnose", diagnose_once)
    arguments = ["diagnose", str(friction_set), "--config", str(friction_set / "config.toml"), "--out", str(tmp_path)]
    assert main(arguments) == 0
    assert seen["peers"] == ["bouc_wen", "spencer"]
    assert main(arguments + ["--peers", "none"]) == 0 and seen["peers"] == []
    assert main(arguments + ["--peers", "bouc_wen,wiener"]) == 2


def test_the_report_says_where_a_peer_does_better(friction_diagnosis, tmp_path):
    # a stand-in peer that reproduces one recording exactly and equals the diagnosed model elsewhere: the
    # report must name that recording (and only it) and the regimes where its pooled error is lower
    from dataclasses import replace

    import numpy as np

    from hybridsim.diagnosis import write_report
    from hybridsim.peers import PeerFit

    prepared = friction_diagnosis.prepared
    best = prepared[0]
    final = friction_diagnosis.final
    forces = {p.name: (p.recording.force_N.copy() if p is best else final.forces[p.name].copy()) for p in prepared}
    nrmse = {p.name: (0.0 if p is best else final.nrmse[p.name]) for p in prepared}
    stand_in = PeerFit(name="bouc_wen", params={"alpha_a_N_m": 1.0}, stderr={"alpha_a_N_m": None}, nrmse=nrmse,
                       nrmse_fit=0.5, nrmse_holdout=float("nan"), aic=0.0, bic=0.0, nfev=1,
                       holdout=friction_diagnosis.baseline.holdout, forces=forces)
    json_path, report_path = write_report(replace(friction_diagnosis, peers={"bouc_wen": stand_in},
                                                  peer_errors={"spencer": "spencer: the state became non-finite"}),
                                          tmp_path / "out")
    report = report_path.read_text()
    assert f"bouc_wen does better on 1 of {len(prepared)} recordings: {best.name} (0.000 against" in report
    assert "its squared error is lower in:" in report
    assert "| spencer | | could not be fitted: spencer: the state became non-finite | |" in report
    data = json.loads(json_path.read_text())  # strict JSON: the NaN hold-out is null
    assert data["peers"]["bouc_wen"]["nrmse_holdout"] is None
    assert data["peers"]["spencer"] == {"error": "spencer: the state became non-finite"}


def test_unknown_peer_names_are_refused_before_any_work():
    from hybridsim.diagnosis.pipeline import check_peer_names
    from hybridsim.errors import InputError

    assert check_peer_names("spencer") == ("spencer",)
    assert check_peer_names(["bouc_wen", "spencer", "bouc_wen"]) == ("bouc_wen", "spencer")
    with pytest.raises(InputError, match="unknown peer model 'spencr'"):
        diagnose([], None, peers=("spencr",))


@pytest.mark.parametrize("option, value", [("rounds", -1), ("shortlist", 0), ("rounds", 1.5)])
def test_the_search_limits_are_refused_before_any_work(option, value):
    with pytest.raises(InputError) as caught:
        diagnose([], nominal_config(), **{option: value})
    assert caught.value.key == option
