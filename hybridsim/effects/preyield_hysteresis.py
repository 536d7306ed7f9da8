"""preyield_hysteresis: a smooth hysteretic (Bouc-Wen type) pre-yield element whose strength follows the field."""

from hybridsim.effects._base import Effect, Parameter


EFFECT = Effect(
    name="preyield_hysteresis",
    physics=(
        "Below yield the field-aligned particle chains of an MR or ER fluid are an elastic-plastic "
        "solid, and they do not all yield at one force: chains in the wider and narrower parts of the "
        "gap, at the wall and in the core, give way one after another, so the force rises into yield "
        "smoothly, over a yield displacement d_y of the piston, instead of at the rigid lock's corner.  "
        "Reversed from the yielded state, the chains take load again stiffer than on first loading "
        "(the unloading ratio rho, the tangent just after a reversal from saturation over the virgin "
        "one).  A share h of the yield force is carried this way, in parallel with the seed's fluid "
        "path: F_h = h F_y(u) zeta, with the Bouc-Wen state (exponent 2, A = 1) d_y zeta' = "
        "x' (1 - zeta^2) while loading and d_y zeta' = x' (1 + (rho - 1) zeta^2) while unloading.  Its "
        "strength follows the control through the yield law, so its pre-yield stiffness h F_y / d_y "
        "rises with the field at a fixed yield displacement, as in Spencer's model.  The slider sits in "
        "series with a pre-yield dashpot c_h (Spencer's c1), so a force held with the piston still "
        "relaxes at the rate lambda = k_h / c_h, k_h = h F_y / d_y the virgin stiffness: the slider "
        "moves at x' - lambda d_y zeta, and lambda is field-independent when c_h grows with the field "
        "as the stiffness does.  Chosen beside "
        "preyield_flow (a Maxwell creep of the rigid lock) because the loops of the measured MR set "
        "keep their pre-yield shape in displacement from 0.25 to 5 Hz: without creep it is "
        "rate-independent and stepped exactly on the displacement (closed form); with creep, RK4 on "
        "sub-steps sized from the rates."
    ),
    signature="a rounded rise into yield over a fixed stroke after every reversal, steeper just after the reversal, "
              "growing with the field; most at small strokes, where it fills a large part of the stroke",
    parameters=(
        Parameter("yield_share", "1", 0.0, 2.0, 0.1, "share h of the yield force carried by the hysteretic element",
                  scan=(0.05, 0.1, 0.2, 0.4, 0.8)),
        Parameter("yield_displacement_m", "m", 1e-6, 5e-3, 5e-4, "yield displacement d_y of the element",
                  scan=(2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3)),
        Parameter("unloading_ratio", "1", 0.1, 20.0, 8.0,
                  "stiffness just after a reversal from saturation over the virgin stiffness rho",
                  scan=(0.5, 1.0, 2.0, 4.0, 8.0)),
        # fixed at no creep: freed on the measured MR set it ran to its bounds (lambda 2000/s, rho 20,
        # d_y 0.024 mm: a field-dependent dashpot, not a creeping slider), the hold-out rose from
        # 0.093 to 0.104, and the RK4 sub-steps cost 9x the CPU (docs/notes.md, round 20)
        Parameter("creep_rate_per_s", "1/s", 0.0, 2000.0, 0.0,
                  "creep rate lambda = k_h / c_h of the element through its pre-yield dashpot (0: no creep)",
                  fit=False),
    ),
    # the starts: where the score test against a recalibrated seed model sees the element best (on the
    # measured MR set 0.06-0.07 at d_y 0.5-1 mm, 0.01 at 0.2 mm, where the lock's own corner absorbs it)
    route="motion",
    motion_force={"share": "yield_share", "displacement": "yield_displacement_m", "unloading": "unloading_ratio",
                  "creep": "creep_rate_per_s"},
    generator={"yield_share": 0.3, "yield_displacement_m": 3e-4, "unloading_ratio": 3.0},
)
