"""Recording I/O: units, metadata, .mat, and one clear refusal per kind of bad input."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridsim.model.config import load_config, nominal_config
from hybridsim.errors import InputError
from hybridsim.fitting.recordings import read_recording, read_recording_set

SHIPPED = Path(__file__).parent.parent / "hybridsim" / "data" / "mr_damper_utfsm"
MR_CONFIG = load_config(Path(__file__).parent.parent / "hybridsim" / "data" / "mr_lumped_default.toml")


def good_csv(n=400, dt=0.005, header="t_s,x_mm,F_kN,E_kV_per_mm", frequency=2.0, extra_meta=""):
    t = np.arange(n) * dt
    lines = ["# hybridsim recording v1", f"# frequency_Hz: {frequency}", "# operator: test" + extra_meta, header]
    for ti in t:
        lines.append(f"{ti:.4f},{8 * np.sin(2 * np.pi * frequency * ti):.6f},{1.2 * np.cos(2 * np.pi * frequency * ti):.6f},2.0")
    return lines


def write(tmp_path, lines, name="rec.csv"):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_units_converted_and_metadata_kept(tmp_path):
    recording = read_recording(write(tmp_path, good_csv()), config=nominal_config())
    assert recording.x_m.max() == pytest.approx(8e-3, rel=1e-3)
    assert recording.force_N[0] == pytest.approx(1200.0)
    assert recording.control_unit == "kV_per_mm"
    assert recording.metadata == {"frequency_Hz": "2.0", "operator": "test"}
    assert recording.frequency_Hz == 2.0
    assert recording.sample_interval_s == pytest.approx(0.005)


@pytest.mark.parametrize("header, column, factor", [("t_ms,x_m,F_N,E_V_per_m", "E_V_per_m", 1e-6)])
def test_other_units(tmp_path, header, column, factor):
    lines = good_csv(header=header)
    # times in ms, field in V/m: rewrite the data accordingly
    rows = []
    for line in lines[4:]:
        t, x, f, e = (float(v) for v in line.split(","))
        rows.append(f"{t * 1e3:.3f},{x * 1e-3:.9f},{f * 1e3:.6f},{e * 1e6:.1f}")
    recording = read_recording(write(tmp_path, lines[:4] + rows))
    assert recording.sample_interval_s == pytest.approx(0.005)
    assert recording.control[0] == pytest.approx(2.0)
    assert recording.force_N[0] == pytest.approx(1200.0)


def test_temperature_column(tmp_path):
    lines = good_csv(header="t_s,x_mm,F_kN,E_kV_per_mm,T_C")
    lines = lines[:4] + [line + ",25.0" for line in lines[4:]]
    assert read_recording(write(tmp_path, lines)).temperature_K[0] == pytest.approx(298.15)


def test_mat_file_with_the_same_names(tmp_path):
    from scipy.io import savemat

    t = np.arange(600) * 0.002
    savemat(tmp_path / "rec.mat", {"t_s": t, "x_mm": 5 * np.sin(2 * np.pi * 2 * t), "F_N": 100 * np.cos(2 * np.pi * 2 * t),
                                   "I_A": np.full(t.size, 0.5), "meta_frequency_Hz": "2"})
    recording = read_recording(tmp_path / "rec.mat", config=MR_CONFIG)
    assert recording.control_unit == "A" and recording.frequency_Hz == 2.0
    assert recording.x_m.max() == pytest.approx(5e-3, rel=1e-3)


def test_shipped_subset_reads_with_licence():
    recordings = read_recording_set(SHIPPED, config=MR_CONFIG)
    assert len(recordings) == 9
    assert (SHIPPED / "LICENSE").read_text().startswith("MIT License")
    assert {r.control_level for r in recordings} == {0.0, 0.5, 1.0}


def replace_cell(lines, line_index, column, value):
    cells = lines[line_index].split(",")
    cells[column] = value
    lines[line_index] = ",".join(cells)
    return lines


# line numbers: 1 magic, 2-3 metadata, 4 header, data from line 5 (lines[4])
BAD = [
    ("missing column", lambda L: L[:3] + ["t_s,x_mm,F_kN"] + [",".join(l.split(",")[:3]) for l in L[4:]], 4, None, "missing control column"),
    ("unknown column", lambda L: L[:3] + ["t_s,x_mm,F_kN,B_T"] + L[4:], 4, 4, "unknown column or unit 'B_T'"),
    ("unknown unit", lambda L: L[:3] + ["t_s,x_in,F_kN,E_kV_per_mm"] + L[4:], 4, 2, "unknown column or unit 'x_in'"),
    ("non-numeric", lambda L: replace_cell(L, 14, 2, "abc"), 15, "F_kN", "not a number"),
    ("nan", lambda L: replace_cell(L, 20, 1, "nan"), 21, "x_mm", "not finite"),
    ("inf", lambda L: replace_cell(L, 21, 2, "inf"), 22, "F_kN", "not finite"),
    ("time not increasing", lambda L: replace_cell(L, 30, 0, "0.1000"), 31, "t_s", "not strictly increasing"),
    ("uneven sampling", lambda L: replace_cell(L, 30, 0, "0.1310"), 31, "t_s", "uneven sampling"),
    ("short row", lambda L: L[:40] + [",".join(L[40].split(",")[:3])] + L[41:], 41, None, "3 cells"),
    ("field out of range", lambda L: replace_cell(L, 50, 3, "40"), 51, "E_kV_per_mm", "beyond the config's rated range"),
    # a spreadsheet export in a decimal-comma locale: named by its header, not by the cell count of its first row
    ("semicolons and decimal commas", lambda L: L[:3] + [l.replace(",", ";").replace(".", ",") for l in L[3:]], 4, 1,
     "header is separated by ';'"),
    ("tabs", lambda L: L[:3] + [l.replace(",", "\t") for l in L[3:]], 4, 1, "header is separated by tabs"),
    ("displacement in the wrong unit", lambda L: L[:3] + ["t_s,x_m,F_kN,E_kV_per_mm"] + L[4:], 6, "x_m", "beyond the stroke"),
    # Python's float() reads both as numbers: 6_60.1 as 660.1, Arabic-Indic digits as 0.5
    ("digit-group underscore", lambda L: replace_cell(L, 60, 2, "6_60.1"), 61, "F_kN", "not a number"),
    ("non-ASCII digits", lambda L: replace_cell(L, 61, 3, "\u0660.\u0665"), 62, "E_kV_per_mm", "not a number"),
    # the metadata frequency stands in for the motion's wherever a test's frequency is needed
    ("metadata frequency zero", lambda L: [L[0], "# frequency_Hz: 0"] + L[2:], 2, None, "positive finite number"),
    ("metadata frequency negative", lambda L: [L[0], "# frequency_Hz: -2"] + L[2:], 2, None, "positive finite"),
    ("metadata frequency nan", lambda L: [L[0], "# frequency_Hz: nan"] + L[2:], 2, None, "positive finite"),
    ("metadata frequency text", lambda L: [L[0], "# frequency_Hz: two"] + L[2:], 2, None, "positive finite"),
    ("metadata frequency above Nyquist", lambda L: [L[0], "# frequency_Hz: 2e6"] + L[2:], 2, None, "Nyquist"),
]


@pytest.mark.parametrize("name, mutate, line, column, words", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_line_and_column(tmp_path, name, mutate, line, column, words):
    path = write(tmp_path, mutate(good_csv()))
    with pytest.raises(InputError) as caught:
        read_recording(path, config=nominal_config())
    error = caught.value
    assert words in str(error)
    assert error.file == str(path)
    assert error.line == line
    assert error.column == column


def test_a_metadata_frequency_is_named_as_a_key_and_may_carry_its_unit(tmp_path):
    lines = good_csv()
    with pytest.raises(InputError) as caught:
        read_recording(write(tmp_path, [lines[0], "# frequency_Hz: 0"] + lines[2:], name="zero.csv"))
    assert caught.value.key == "frequency_Hz" and caught.value.line == 2 and "key 'frequency_Hz'" in str(caught.value)
    # the key's own unit written out is the same number
    assert read_recording(write(tmp_path, [lines[0], "# frequency_Hz: 2 Hz"] + lines[2:], name="unit.csv")).frequency_Hz == 2.0


@pytest.mark.parametrize("given, warned", [("2.0", False), ("2.3", False), ("3.0", True), ("1.5", True)])
def test_a_metadata_frequency_the_motion_contradicts_is_used_and_reported(tmp_path, given, warned):
    # the sine is 2 Hz; a given frequency more than 1.25x from its zero crossings' is listed by line
    lines = good_csv()
    path = write(tmp_path, [lines[0], f"# frequency_Hz: {given}"] + lines[2:])
    recording = read_recording(path)
    assert recording.frequency_Hz == float(given)
    found = [w for w in recording.warnings if "frequency_Hz" in w]
    assert bool(found) == warned
    if warned:
        assert f"{path}, line 2" in found[0] and "2 Hz" in found[0]


def test_fewer_than_two_cycles(tmp_path):
    path = write(tmp_path, good_csv(n=150))  # 0.75 s of a 2 Hz sine: 1.5 cycles
    with pytest.raises(InputError, match="cycles") as caught:
        read_recording(path)
    assert caught.value.file == str(path)


def test_not_a_recording(tmp_path):
    path = tmp_path / "notes.csv"
    path.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match="not a hybridsim recording") as caught:
        read_recording(path)
    assert caught.value.line == 1


def test_wrong_control_unit_for_config(tmp_path):
    with pytest.raises(InputError, match="config's control is in A") as caught:
        read_recording(write(tmp_path, good_csv()), config=MR_CONFIG)
    assert caught.value.column == "E_kV_per_mm"


def test_empty_folder_and_stray_files(tmp_path):
    with pytest.raises(InputError, match="no recordings"):
        read_recording_set(tmp_path)
    write(tmp_path, good_csv())
    (tmp_path / "photo.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(InputError, match="not a recording") as caught:
        read_recording_set(tmp_path)
    assert caught.value.file.endswith("photo.jpg")
    with pytest.raises(InputError, match="not found"):
        read_recording_set(tmp_path / "absent")


def test_a_subfolder_of_recordings_is_refused_and_other_subfolders_and_hidden_files_skipped(tmp_path):
    write(tmp_path, good_csv())
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "loop.png").write_bytes(b"\x89PNG")
    (tmp_path / ".DS_Store").write_bytes(b"\x00")
    assert [r.name for r in read_recording_set(tmp_path)] == ["rec.csv"]
    (tmp_path / "day2").mkdir()
    write(tmp_path / "day2", good_csv(), name="second.csv")
    with pytest.raises(InputError, match="subfolder holding recordings") as caught:
        read_recording_set(tmp_path)
    assert caught.value.file.endswith("day2") and "second.csv" in str(caught.value)


def test_cli_exit_2_on_bad_recording(tmp_path):
    folder = tmp_path / "set"
    folder.mkdir()
    write(folder, replace_cell(good_csv(), 14, 2, "abc"))
    run = subprocess.run([sys.executable, "-m", "hybridsim", "fit", str(folder), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert "rec.csv" in run.stderr and "line 15" in run.stderr and "column F_kN" in run.stderr
    assert "Traceback" not in run.stderr


def rig_csv(n=4000, rate_hz=1000.0, amplitude_N=2000.0, noise_N=20.0, seed=0):
    """A 2 kN, 2 Hz test at 1 kHz with white force noise (data from line 4: magic, metadata, header)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    force = amplitude_N * np.cos(2 * np.pi * 2.0 * t) + rng.normal(0.0, noise_N, n)
    lines = ["# hybridsim recording v1", "# frequency_Hz: 2.0", "t_s,x_m,F_N,E_kV_per_mm"]
    lines += [f"{ti:.3f},{8e-3 * np.sin(2 * np.pi * 2.0 * ti):.9f},{fi:.3f},2.0" for ti, fi in zip(t, force)]
    return lines


LINE_2000 = 2000 - 1  # index into the list of lines of the sample written on line 2000


@pytest.mark.parametrize("cell", ["1e300", "-1e300", "5e6", "1.5e308"])
def test_a_force_physics_rules_out_is_refused_by_file_line_and_column(tmp_path, cell):
    lines = replace_cell(rig_csv(), LINE_2000, 2, cell)
    path = write(tmp_path, lines)
    with pytest.raises(InputError, match="not a physical sample") as caught:
        read_recording(path, config=nominal_config())
    assert (caught.value.file, caught.value.line, caught.value.column) == (str(path), 2000, "F_N")


def test_the_force_limit_scales_with_the_recording(tmp_path):
    # the same 5 MN sample that is refused in a 2 kN test is a lone spike, not impossible, in a 4 MN test
    big = [line if i < 3 else ",".join(c if j != 2 else f"{float(c) * 2e3:.6g}" for j, c in enumerate(line.split(",")))
           for i, line in enumerate(rig_csv())]
    recording = read_recording(write(tmp_path, replace_cell(big, LINE_2000, 2, "5e6")), config=nominal_config())
    assert recording.force_N[LINE_2000 - 3] == 5e6


def test_a_lone_spike_is_reported_by_line_and_kept(tmp_path):
    clean = rig_csv()
    value = float(clean[LINE_2000].split(",")[2]) + 20 * 20.0  # 20 noise standard deviations
    path = write(tmp_path, replace_cell(list(clean), LINE_2000, 2, f"{value:.3f}"))
    recording = read_recording(path, config=nominal_config())
    assert len(recording.warnings) == 1
    assert str(path) in recording.warnings[0] and "line 2000" in recording.warnings[0]
    assert "column F_N" in recording.warnings[0] and "lone spike" in recording.warnings[0]
    # nothing dropped or clipped: the sample is the file's value
    assert recording.force_N.size == 4000 and recording.force_N[LINE_2000 - 3] == pytest.approx(value)


@pytest.mark.parametrize("case", ["noise only", "5-sigma sample", "field step", "written without noise"])
def test_no_spike_reported_where_there_is_none(tmp_path, case):
    lines = rig_csv()
    if case == "5-sigma sample":
        value = float(lines[LINE_2000].split(",")[2]) + 5 * 20.0
        lines = replace_cell(lines, LINE_2000, 2, f"{value:.3f}")
    elif case == "field step":  # the force jumps by 800 N within one sample where the field steps
        lines = lines[:3] + [",".join(c if j != 2 else f"{float(c) + (800.0 if i >= 2000 else 0.0):.3f}"
                                      for j, c in enumerate(line.split(",")))
                             for i, line in enumerate(lines[3:])]
    elif case == "written without noise":
        lines = good_csv()
    recording = read_recording(write(tmp_path, lines), config=nominal_config())
    assert recording.warnings == ()


def test_the_shipped_measured_set_has_no_spike_warnings():
    # a filtered real force has sharp corners at the reversals; they are not spikes
    assert all(r.warnings == () for r in read_recording_set(SHIPPED, config=MR_CONFIG))


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    plain = read_recording(write(tmp_path, good_csv(), name="plain.csv"), config=nominal_config())
    path = tmp_path / "exported.csv"
    path.write_bytes(b"\xef\xbb\xbf" + ("\n".join(good_csv()) + "\n").encode("utf-8"))
    exported = read_recording(path, config=nominal_config())
    assert np.array_equal(exported.force_N, plain.force_N) and exported.metadata == plain.metadata


def test_cli_fit_refuses_the_corrupt_cell_with_exit_2(tmp_path):
    folder = tmp_path / "set"
    folder.mkdir()
    write(folder, replace_cell(rig_csv(), LINE_2000, 2, "1e300"))
    run = subprocess.run([sys.executable, "-m", "hybridsim", "fit", str(folder), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert "rec.csv" in run.stderr and "line 2000" in run.stderr and "column F_N" in run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "out" / "fit.json").exists()


@pytest.mark.parametrize("noise", [0.0, 1e-3, 1e-2])
def test_zero_crossings_are_counted_once_under_displacement_noise(noise):
    from hybridsim.fitting.recordings import count_cycles

    # a 2.97 Hz sine (closed form) with white displacement noise of `noise` x the amplitude: without
    # hysteresis the noise's dither about each crossing read 4.28 Hz at 1e-3 (the truth generator's seed 3)
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1.7552, 1.0 / 5000.0)
    x = 6.9e-3 * np.sin(2 * np.pi * 2.97 * t + 0.3) + noise * 6.9e-3 * rng.standard_normal(t.size)
    assert count_cycles(t, x) / (t[-1] - t[0]) == pytest.approx(2.97, rel=2e-3)
