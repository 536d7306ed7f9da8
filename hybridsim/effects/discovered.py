"""discovered: the open vocabulary's term -- a force found by sparse regression, built into the kernel.

Not a catalogue candidate: it has no fixed form.  Its parameters are the
coefficients of a library of interpretable state features
(:data:`hybridsim.kernels.layout.DISCOVERED_TERMS`), a force in parallel with the
fluid path evaluated inside the lock-logic kernel from the kernel's own state (the
lock mode, the time since the last piston reversal, the control recovered from the
yield command, the force rate), so a term gated by the lock mode follows the
simulated stick-slip, not the recorded one.  The effect is *sparse*: a fit frees
only the coefficients given a non-zero value, the terms
:mod:`hybridsim.diagnosis.discovery` selected; the rest stay zero.  The diagnosis
brings it in after the catalogue selection (``docs/design.md``, diagnosis, open
vocabulary), never as an ordinary candidate.
"""

from hybridsim.effects._base import Effect, Parameter
from hybridsim.kernels.layout import DISCOVERED_TERMS

#: Unit of each term's coefficient (the force is N; ``u`` in the control's unit, A or kV/mm).
UNITS = {
    "x_N_per_m": "N/m", "v_N_s_per_m": "N s/m", "sign_v_N": "N", "abs_v_N_s_per_m": "N s/m", "u_N": "N per control unit",
    "u_lag_N": "N per control unit", "u_v_N_s_per_m": "N s/m per control unit", "u_sign_v_N": "N per control unit",
    "x_abs_x_N_per_m2": "N/m^2", "x2_sign_v_N_per_m2": "N/m^2", "x4_sign_v_N_per_m4": "N/m^4", "force_rate_s": "s",
    "locked_N": "N", "locked_sign_v_N": "N", "window_sign_v_N": "N", "since_reversal_N_per_s": "N/s",
    "time_N_per_s": "N/s",
}
#: Largest |coefficient| a fit may reach, in the coefficient's unit (bounds only keep the optimiser finite).
COEFFICIENT_BOUND = 1e15
#: The lagged control's time constant, s (the library's ``u_lag`` feature).
CONTROL_LAG_S = 0.01
#: The default reversal window, s (discovery chooses it from a few).
REVERSAL_WINDOW_S = 0.005

EFFECT = Effect(
    name="discovered",
    physics=(
        "A force the catalogue does not name, found in the residual by a sparse regression over "
        "interpretable state features (displacement, velocity and its sign, the control and its lagged "
        "value, their products, the force rate, the lock mode, the time since the last piston reversal, "
        "time) and built into the lock-logic kernel as a force in parallel with the fluid path, refitted "
        "jointly with the base model and any accepted effect.  The report reads each term out in words."
    ),
    signature="whatever structured residual the catalogue left: the selected terms say where",
    parameters=tuple(Parameter(term, UNITS[term], -COEFFICIENT_BOUND, COEFFICIENT_BOUND, 0.0,
                               f"coefficient of the discovered feature {term}") for term in DISCOVERED_TERMS)
    + (Parameter("control_lag_s", "s", 1e-4, 1.0, CONTROL_LAG_S, "time constant of the lagged control", fit=False),
       Parameter("reversal_window_s", "s", 1e-4, 1.0, REVERSAL_WINDOW_S, "window after each piston reversal",
                 fit=False)),
    route="kernel",
    slots={**{f"discovered.{term}": term for term in DISCOVERED_TERMS},
           "discovered.yield_coeff_N": "damper.yield_force_coeff_N", "discovered.yield_exponent": "damper.yield_exponent",
           "discovered.control_lag_s": "control_lag_s", "discovered.reversal_window_s": "reversal_window_s"},
    catalogue=False,
    sparse=True,
)
