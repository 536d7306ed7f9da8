"""Rig config: round trip, nominal preset, and one clear error per kind of bad input."""

import math

import pytest

from hybridsim.model.config import load_config, nominal_config
from hybridsim.errors import InputError
from hybridsim.model.params import NOMINAL_RIG

FULL = """\
[valve]
length_m = 0.1
gap_m = 1.0e-3
breadth_m = 0.157

[piston]
area_m2 = 1.5e-3

[fluid]
density_kg_m3 = 1700
viscosity_Pa_s = 0.2
bulk_modulus_Pa = 1.0e9
yield_coeff_Pa = 943
yield_exponent = 1.5

[volumes]
column_m3 = 6.4e-4
total_m3 = 1.3e-3
"""

LUMPED = """\
[lumped]
damping_N_s_m = 2000.0
yield_force_coeff_N = 900.0
yield_exponent = 0.8
control_unit = "A"
stiffness_N_m = 2.0e5
mass_kg = 1.0
"""


def write(tmp_path, text, name="rig.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_full_config_equals_nominal_preset(tmp_path):
    config = load_config(write(tmp_path, FULL))
    assert config.form == "full"
    assert config.geometry == NOMINAL_RIG
    assert config.damper() == nominal_config().damper()


def test_round_trip_full_and_lumped(tmp_path):
    for text in (FULL + "\n[model]\nstiffness_N_m = 1.0e6\nmass_kg = 3.0\n", LUMPED):
        config = load_config(write(tmp_path, text))
        again = load_config(write(tmp_path, config.to_toml(), "again.toml"))
        assert again.geometry == config.geometry
        assert again.lumped == config.lumped


def test_model_overrides_take_precedence(tmp_path):
    config = load_config(write(tmp_path, FULL + "\n[model]\nstiffness_N_m = 1.0e6\nmass_kg = 3.0\n"))
    assert config.damper().stiffness_N_m == 1.0e6
    assert config.damper().mass_kg == 3.0


def test_lumped_form(tmp_path):
    damper = load_config(write(tmp_path, LUMPED)).damper()
    assert damper.control_unit == "A"
    assert damper.yield_force(0.5) == pytest.approx(900.0 * 0.5**0.8, rel=1e-14)
    assert damper.control_max == 5.0


def test_no_config_gives_nominal_preset():
    assert load_config(None).geometry == NOMINAL_RIG


@pytest.mark.parametrize(
    "text, key, line, words",
    [
        (FULL.replace("gap_m = 1.0e-3\n", ""), "valve.gap_m", None, "missing key"),
        (FULL.replace("gap_m = 1.0e-3", "gap_m = -1.0e-3"), "valve.gap_m", 3, "> 0"),
        (FULL.replace("gap_m = 1.0e-3", "gap_m = 0"), "valve.gap_m", 3, "> 0"),
        (FULL.replace("viscosity_Pa_s = 0.2", "viscosity_Pa_s = -0.2"), "fluid.viscosity_Pa_s", 11, "> 0"),
        (FULL.replace("area_m2 = 1.5e-3", "area_m2 = 0.0"), "piston.area_m2", 7, "> 0"),
        (FULL.replace("yield_exponent = 1.5", "yield_exponent = 9"), "fluid.yield_exponent", 14, "[0.1, 4.0]"),
        (FULL.replace("density_kg_m3 = 1700", 'density_kg_m3 = "heavy"'), "fluid.density_kg_m3", 10, "must be a number"),
        (FULL.replace("density_kg_m3 = 1700", "density_kg_m3 = true"), "fluid.density_kg_m3", 10, "must be a number"),
        (FULL.replace("length_m = 0.1", "length_m = 0.1\nlenght_m = 0.1"), "valve.lenght_m", 3, "unknown key"),
        (FULL + "\n[extras]\nfoo = 1\n", "extras", 20, "unknown section"),
        (FULL.replace("[volumes]\ncolumn_m3 = 6.4e-4\ntotal_m3 = 1.3e-3\n", ""), "volumes", None, "missing section"),
        (FULL + "\n" + LUMPED, "fluid", 9, "lumped config takes only"),
        (LUMPED.replace('"A"', '"mA"'), "lumped.control_unit", 5, "unknown control unit"),
        (LUMPED.replace("mass_kg = 1.0", "mass_kg = -1.0"), "lumped.mass_kg", 7, ">= 0"),
        (FULL.replace("yield_exponent = 1.5", "yield_exponent = 1.5\ndyn_hedstrom_loss = 0.3"), "fluid.dyn_hedstrom_loss", 15, "needs dyn_hedstrom_re"),
        (FULL.replace("yield_exponent = 1.5", "yield_exponent = 1.5\ndyn_hedstrom_loss = 0.3\ndyn_hedstrom_re = 5"), "fluid.dyn_hedstrom_loss", 15, "not increasing"),
        (FULL.replace("yield_exponent = 1.5", "yield_exponent = 1.5\ndyn_hedstrom_loss = 1.2\ndyn_hedstrom_re = 5"), "fluid.dyn_hedstrom_loss", 15, "[0, 1)"),
    ],
)
def test_bad_config_names_file_key_and_line(tmp_path, text, key, line, words):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as caught:
        load_config(path)
    error = caught.value
    assert error.key == key
    assert error.file == str(path)
    assert error.line == line
    assert words in str(error)
    assert str(path) in str(error) and key in str(error)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_config(tmp_path / "absent.toml")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(write(tmp_path, "[valve\nlength_m = 1"))


def test_hedstrom_config_accepted_when_monotone(tmp_path):
    text = FULL.replace("yield_exponent = 1.5", "yield_exponent = 1.5\ndyn_hedstrom_loss = 0.3\ndyn_hedstrom_re = 100")
    damper = load_config(write(tmp_path, text)).damper()
    assert damper.hedstrom_loss == 0.3
    # u_c = pi2_c b mu / (rho A), by hand
    assert damper.hedstrom_transition_speed_m_s == pytest.approx(100 * 0.157 * 0.2 / (1700 * 1.5e-3), rel=1e-14)
    assert math.isinf(NOMINAL_RIG.damper().hedstrom_transition_speed_m_s)
