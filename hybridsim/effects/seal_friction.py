"""seal_friction: Coulomb friction of seals and bellows in parallel with the damper."""

from hybridsim.kernels.extended import EXT_SEAL_FORCE, EXT_SEAL_SPEED
from hybridsim.effects._base import Effect, Parameter


def _apply(values, ext, damper, context):
    ext[EXT_SEAL_FORCE] = values["friction_force_N"]
    ext[EXT_SEAL_SPEED] = values["regularising_speed_m_s"]
    return damper


EFFECT = Effect(
    name="seal_friction",
    physics=(
        "Seals, bellows and guides rub on the moving piston rod: a dry friction force of nearly "
        "constant size that opposes the piston velocity and does not care about the field.  It acts "
        "in parallel with the fluid path, on the piston itself, and is regularised over a small "
        "velocity so that the force passes smoothly through zero at piston reversal."
    ),
    signature="a force jump at every piston reversal, of the same size at 0 kV/mm as at full field",
    parameters=(
        Parameter("friction_force_N", "N", 0.0, 5000.0, 20.0, "Coulomb friction force",
                  scan=(5.0, 20.0, 50.0, 100.0, 200.0, 500.0)),
        Parameter("regularising_speed_m_s", "m/s", 1e-4, 1e-1, 2e-3, "speed over which the friction force builds up", fit=False),
    ),
    apply=_apply,
)
