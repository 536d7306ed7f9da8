"""fluid_inertia: the fluid in the valve has mass -- an extra degree of freedom and true stick-slip."""

from hybridsim.effects._base import Effect, Parameter
from hybridsim.kernels import layout


EFFECT = Effect(
    name="fluid_inertia",
    physics=(
        "The seed lumps all the fluid's mass at the piston head, so the spring drives the valve "
        "directly and the damper locks the instant its flow stops.  The fluid in and near the valve "
        "has mass of its own (referred to the piston by (A / (b h))^2, kilograms for a slit valve): "
        "between the compressibility spring and the valve it adds a degree of freedom, so the spring "
        "and that mass ring when the valve sticks or slips -- true stick-slip, the seed's own suspect "
        "for the overshoots of its Fig. 20.  The fluid's mass may instead sit on the piston's side of the "
        "column, behind a share of the column's compliance (the fluid in the ports and the piston's "
        "annulus, joined to the piston by the compressibility of the fluid between): "
        "m_f y'' = k_j (x - y) + c_j (x' - y') - kappa(y - x1).  The joint holds the share s of the locked "
        "damper's compliance 1 / 2k and the columns the rest, so the static locked stiffness stays 2k: "
        "k_j = 2k / s, each column k / (1 - s), and c_j = 2 zeta sqrt((k_j + 2 k_c) m_f).  That mass "
        "drives the column spring, the valve is massless "
        "and the rod carries the joint's force.  It rings while the valve holds as well (against the "
        "joint and the locked columns, 2 k_c), lightly damped, where a mass at the valve is frozen by the "
        "lock.  A share of 0 is the mass at the valve."
    ),
    signature="ringing of the force after field steps and unlocks (a few hundred Hz), at every field; "
              "with the mass behind a joint, ringing that carries on through the locked phase",
    parameters=(
        # the lower bound stays positive: as m_f -> 0 the inertial step becomes singular (the seed model is m_f = 0).
        # The scan compares the two places of the mass in one sweep (a mass behind a joint shows only where the
        # joint is compliant, and a compliance only where a mass rings on it): scanned as (mass, share) pairs
        Parameter("fluid_mass_kg", "kg", 1e-3, 20.0, 0.05,
                  "fluid mass between spring and valve, or behind the joint, referred to the piston",
                  scan=tuple((mass, 0.0) for mass in (0.05, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0))
                  + tuple((mass, share) for share in (0.2, 0.4, 0.6) for mass in (0.5, 1.0, 2.0, 4.0)),
                  scan_partners=("joint_compliance_share",)),
        Parameter("joint_compliance_share", "1", 0.0, 0.95, 0.0,
                  "share s of the locked damper's compliance in the joint before the fluid mass, k_j = 2k / s, "
                  "each column k / (1 - s) (0: the mass at the valve)", typical_size=0.4,
                  # the kernel's own test of the form, so a fit holds exactly what the kernel ignores
                  form_switch=layout.JOINT_RIGID_SHARE, form_parameters=("joint_damping_ratio",)),
        Parameter("joint_damping_ratio", "1", 0.0, 1.0, 0.1, "damping ratio of the joint's ringing against the locked columns",
                  typical_size=0.1),
    ),
    route="kernel",
    slots={"inertia.fluid_mass_kg": "fluid_mass_kg", "inertia.joint_compliance_share": "joint_compliance_share",
           "inertia.joint_damping_ratio": "joint_damping_ratio"},
    generator={"fluid_mass_kg": 2.0},
    # a mass behind a joint rings through the locked phase, where the valve's mass is frozen: a shape of its own
    ranked_forms=({"fluid_mass_kg": 2.0, "joint_compliance_share": 0.4},),
)
