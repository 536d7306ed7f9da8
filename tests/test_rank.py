"""The score test of the ranking: an effect with other forms ranks by its best one.

Anchor: recordings of the base damper with a fluid mass behind a joint, no noise, ranked against the
base itself, so the residual is the joint's force alone.  The joint's secant at the ranked form's
typical point (2 kg, a share of 0.4) explains nearly all of it though the data's joint is elsewhere
(1 kg, 0.2, a damping ratio of 0.2); the derivative at size 0 of the mass at the valve, frozen by the
lock where the joint rings, is another shape and explains clearly less.
"""

import dataclasses
import types

import pytest

from hybridsim import effects, nominal_config
from hybridsim.diagnosis.rank import rank
from hybridsim.fitting.calibration import prepare_recording
from hybridsim.synthetic.generator import synthetic_recording

DAMPER = nominal_config().damper()
#: The data's joint: not the ranked form's point.
JOINT = {"fluid_mass_kg": 1.0, "joint_compliance_share": 0.2, "joint_damping_ratio": 0.2}


@pytest.fixture(scope="module")
def joint_set():
    """Three tests of the base damper with the fluid mass behind a joint."""
    recordings = [synthetic_recording(DAMPER, frequency_Hz=frequency, amplitude_m=8e-3, field=field,
                                      duration_s=2.0 / frequency, sample_hz=2000.0, force_noise=0.0,
                                      effects={"fluid_inertia": JOINT}, name=f"{frequency:g}Hz_{field:g}.csv")
                  for frequency, field in ((1.0, 2.0), (2.0, 4.0), (3.0, 0.0))]
    return [prepare_recording(r) for r in recordings]


def _ranked(prepared):
    # the ranked model is the base itself: the residual is the joint's force alone
    current = types.SimpleNamespace(free=["damping_N_s_m", "stiffness_N_m", "yield_force_coeff_N"],
                                    force_offsets_N={}, holdout=[], damper=DAMPER)
    return dict(rank(current, prepared))


def test_a_mass_behind_a_joint_ranks_by_its_joint_form(joint_set, monkeypatch):
    scores = _ranked(joint_set)
    assert max(scores, key=scores.get) == "fluid_inertia"
    assert scores["fluid_inertia"] > 0.99
    valve_only = dataclasses.replace(effects.get("fluid_inertia"), ranked_forms=())
    monkeypatch.setitem(effects.REGISTRY, "fluid_inertia", valve_only)
    without_forms = _ranked(joint_set)
    assert without_forms["fluid_inertia"] < scores["fluid_inertia"] - 0.05
    # the other candidates are scored as before: only the effect with a form moved
    assert {n: s for n, s in without_forms.items() if n != "fluid_inertia"} == \
        pytest.approx({n: s for n, s in scores.items() if n != "fluid_inertia"}, rel=1e-12)


def test_an_effects_ranked_forms_name_its_parameters():
    with pytest.raises(KeyError, match="no parameter"):
        effects.register(dataclasses.replace(effects.get("fluid_inertia"), name="renamed_inertia",
                                             slots={}, ranked_forms=({"fluid_mass": 2.0},)))
    with pytest.raises(ValueError, match="to scan or hold with it"):
        parameters = list(effects.get("fluid_inertia").parameters)
        parameters[1] = dataclasses.replace(parameters[1], form_parameters=("joint_damping",))
        effects.register(dataclasses.replace(effects.get("fluid_inertia"), name="renamed_inertia", slots={},
                                             parameters=tuple(parameters)))
    assert "renamed_inertia" not in effects.REGISTRY
