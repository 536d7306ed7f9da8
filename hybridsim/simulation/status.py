"""Messages for the integer status codes the kernels return, and the names of modes and causes.

Like SciPy's ``MESSAGES`` tables: a kernel returns a code, the Python layer maps
it to a message and decides whether it is an error.  The codes themselves are
defined once, in :mod:`hybridsim.kernels.layout`.
"""

from hybridsim.kernels.layout import (  # noqa: F401  (re-exported: callers name the codes here)
    CAUSE_FIELD_STEP,
    CAUSE_FLOW_REVERSAL,
    CAUSE_START,
    CAUSE_UNLOCK,
    CHATTERING,
    EVENT_LOCATION_FAILED,
    EVENT_LOG_FULL,
    TOO_STIFF,
    FLOW_BACKWARD,
    FLOW_FORWARD,
    LOCKED,
    NONFINITE,
    SOLVE_FAILED,
    SUCCESS,
)

MESSAGES = {
    SUCCESS: "the integration reached the end time",
    CHATTERING: "chattering: the mode switched more times within one step than allowed "
    "(a Zeno-like lock/unlock cycle); the step is too large for the dynamics or the input switches too fast",
    NONFINITE: "the state became non-finite (numerical instability: the step is too large for this scheme)",
    SOLVE_FAILED: "the algebraic loop of a flow step did not converge",
    TOO_STIFF: "the Bouc-Wen state is too stiff for the sub-step limit (a peer model's parameters beyond reason)",
    EVENT_LOCATION_FAILED: "an event (unlock or flow reversal) could not be located inside its step",
    EVENT_LOG_FULL: "more mode changes than the event log holds (the Python layer re-runs with a larger log)",
}

#: Damper modes (also the ``mode`` column of ``simulate --csv``).
MODE_NAMES = {FLOW_BACKWARD: "flow_backward", LOCKED: "locked", FLOW_FORWARD: "flow_forward"}

#: Causes of a mode change, as logged by the kernels.
CAUSE_NAMES = {
    CAUSE_UNLOCK: "unlock",
    CAUSE_FLOW_REVERSAL: "flow_reversal",
    CAUSE_FIELD_STEP: "field_step",
    CAUSE_START: "start",
}
