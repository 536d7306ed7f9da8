"""gas_spring: the accumulator's gas, compressed by the piston rod -- a position-dependent parallel spring."""

from hybridsim.effects._base import Effect, Parameter

#: Polytropic index of the accumulator gas: nearly adiabatic over strokes of a fraction of a second.
POLYTROPIC_INDEX = 1.4


EFFECT = Effect(
    name="gas_spring",
    physics=(
        "A damper with an accumulator or a bladder (the seed's, charged to 0.7 bar gauge, or a "
        "monotube MR damper's nitrogen charge) keeps its gas pressed by the volume the piston rod "
        "pushes in: the gas pressure acts on the rod area as a spring in parallel with the fluid "
        "path, stiffening as the rod goes in.  A polytropic gas column of length L = V0 / A_rod "
        "gives F_g = F_0 + (k_g L / n) ((1 - x / L)^-n - 1) on the piston position x from "
        "mid-stroke: the charge force F_0 at mid-stroke, the stiffness k_g there, the linear "
        "spring k_g x as L grows.  The charge force alone is a constant offset, which the load "
        "cell's zero absorbs; what it adds that an offset cannot is the slope, so the size is k_g."
    ),
    signature="force proportional to the piston position (in phase with x, at every field): loops tilted, "
              "plateaus sloping with x, most at large strokes",
    parameters=(
        Parameter("stiffness_N_m", "N/m", 0.0, 2e5, 1000.0, "gas spring stiffness at mid-stroke k_g",
                  scan=(200.0, 500.0, 1000.0, 2000.0, 5000.0, 1e4, 2e4, 5e4)),
        # the curvature: fixed (weakly seen on strokes well below L); the linear limit as L -> inf
        Parameter("gas_length_m", "m", 0.02, 100.0, 0.2, "gas column length V0 / A_rod", fit=False),
        # a constant force: the fitted load-cell offsets absorb it, so a fit never frees it
        Parameter("charge_force_N", "N", -1e4, 1e4, 0.0, "charge force at mid-stroke F_0 (p0 A_rod)", fit=False),
    ),
    route="kernel",
    slots={
        "parallel.gas_stiffness_N_m": "stiffness_N_m",
        "parallel.gas_length_m": "gas_length_m",
        "parallel.gas_polytropic_index": POLYTROPIC_INDEX,
        "parallel.preload_N": "charge_force_N",
    },
    generator={"stiffness_N_m": 3000.0},
)
