"""Integer status codes the kernels return, and their messages (kernels never raise).

Like SciPy's ``MESSAGES`` tables: a kernel returns a code, the Python layer maps
it to a message and decides whether it is an error.
"""

SUCCESS = 0
CHATTERING = 1
NONFINITE = 2
SOLVE_FAILED = 3
EVENT_LOCATION_FAILED = 4
EVENT_LOG_FULL = 5

MESSAGES = {
    SUCCESS: "the integration reached the end time",
    CHATTERING: "chattering: the mode switched more times within one step than allowed "
    "(a Zeno-like lock/unlock cycle); the step is too large for the dynamics or the input switches too fast",
    NONFINITE: "the state became non-finite (numerical instability: the step is too large for this scheme)",
    SOLVE_FAILED: "the algebraic loop of a flow step did not converge",
    EVENT_LOCATION_FAILED: "an event (unlock or flow reversal) could not be located inside its step",
    EVENT_LOG_FULL: "more mode changes than the event log holds (the Python layer re-runs with a larger log)",
}

#: Damper modes (also the ``mode`` column of ``simulate --csv``).
FLOW_BACKWARD = -1
LOCKED = 0
FLOW_FORWARD = 1
MODE_NAMES = {FLOW_BACKWARD: "flow_backward", LOCKED: "locked", FLOW_FORWARD: "flow_forward"}

#: Causes of a mode change, as logged by the kernels.
CAUSE_UNLOCK = 0
CAUSE_FLOW_REVERSAL = 1
CAUSE_FIELD_STEP = 2
CAUSE_START = 3
CAUSE_NAMES = {
    CAUSE_UNLOCK: "unlock",
    CAUSE_FLOW_REVERSAL: "flow_reversal",
    CAUSE_FIELD_STEP: "field_step",
    CAUSE_START: "start",
}
