"""The score test of the ranking: an effect with other forms ranks by its best one.

Anchor: a residual that *is* a form's secant direction (recordings simulated with that form, no
noise, the ranked model the base without it) is explained by that direction alone, so its score
is 1 up to the discretisation between the data's step and the fit's; the derivative at size 0 of
the effect's first form (the mass at the valve) is another shape and scores less than a proxy.
"""

import dataclasses
import types

import pytest

from hybridsim import effects, nominal_config
from hybridsim.diagnosis.rank import rank
from hybridsim.fitting.calibration import prepare_recording
from hybridsim.synthetic.generator import synthetic_recording

DAMPER = nominal_config().damper()
JOINT = {"fluid_mass_kg": 2.0, "joint_compliance_share": 0.4}


@pytest.fixture(scope="module")
def joint_set():
    """Three tests of the base damper with the fluid mass behind a joint at the ranked form's own point."""
    assert effects.get("fluid_inertia").ranked_forms == (JOINT,)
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


def test_a_mass_behind_a_joint_ranks_by_its_joint_form(joint_set):
    scores = _ranked(joint_set)
    assert scores["fluid_inertia"] == pytest.approx(1.0, abs=1e-3)
    assert max(score for name, score in scores.items() if name != "fluid_inertia") < 0.99


def test_without_its_joint_form_the_mass_scores_its_valve_shape_only(joint_set, monkeypatch):
    valve_only = dataclasses.replace(effects.get("fluid_inertia"), ranked_forms=())
    monkeypatch.setitem(effects.REGISTRY, "fluid_inertia", valve_only)
    scores = _ranked(joint_set)
    # the valve's mass is frozen by the lock, the joint's rings through it: a different shape, which
    # ranks below a channel skew's (0.898 against 0.945 when written)
    assert scores["fluid_inertia"] < scores["channel_skew"] < 0.99
