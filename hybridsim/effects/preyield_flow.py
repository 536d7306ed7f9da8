"""preyield_flow: a finite pre-yield viscosity -- the locked damper creeps instead of holding rigid."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="preyield_flow",
    physics=(
        "Below yield an MR or ER fluid is not a rigid solid: its particle chains deform and slip, "
        "so the fluid flows slowly with a pre-yield viscosity far above the post-yield one (the "
        "biviscous model of Stanway et al. and Wereley et al.).  Locked, the damper creeps, "
        "c_pre x1' = kappa(x - x1), with c_pre = c / r; beyond yield the Bingham flow carries on "
        "from the creep speed at yield, x1' = s F_y / c_pre + chi^-1(kappa), so the velocity is "
        "continuous through yield.  The lock's force rises on a Maxwell element (2 k with c_pre) "
        "instead of a straight 2 k line: a rounded rise to yield, and elastic-viscous pre-yield "
        "loops at small strokes.  Chosen over a Bouc-Wen hysteretic yield because it keeps the "
        "seed's Bingham plastic and yield force and adds one parameter with a physical meaning "
        "(the ratio r of post- to pre-yield viscosity, 0 the seed's rigid lock), and its state is "
        "stepped exactly by the trapezoidal rule, with no stiff shape law to sub-step."
    ),
    signature="pre-yield force below the model, rounded into yield, and a force relaxing while locked; "
              "most at high field and at small strokes",
    parameters=(
        Parameter("viscosity_ratio", "1", 0.0, 0.5, 0.01, "post- to pre-yield viscosity ratio r = c / c_pre",
                  scan=(1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2)),
    ),
    route="kernel",
    slots={"preyield.viscosity_ratio": "viscosity_ratio"},
    generator={"viscosity_ratio": 0.03},
)
