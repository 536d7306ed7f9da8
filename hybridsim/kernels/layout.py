"""The one home of the kernels' array layouts, status codes, modes and causes.

Everything a kernel writes into an array, or returns as an integer, is named
here; the Python layer reads the arrays through these names
(``from hybridsim.kernels import layout``, then ``layout.OUT_FORCE``).  Messages
for the status codes live in :mod:`hybridsim.simulation.status`.

The extension array ``slots`` (float64[N_SLOTS]) of the lock-logic kernel is a
fixed sequence of *hook blocks* (see ``docs/design.md``, "Kernel hooks"): one
block per hook of the step loop, each a tuple of named fields.  The offsets
below are computed from :data:`SLOT_BLOCKS`, so a new field is one name in one
tuple; effects never write an index by hand -- the effect registry resolves
their ``"hook.field"`` names through :data:`SLOT`.
"""

from __future__ import annotations

# ---- output channels (columns of ``out[n_samples, N_OUT]``)
OUT_T = 0
OUT_X = 1
OUT_V = 2
OUT_A = 3
OUT_X1 = 4
OUT_V1 = 5
OUT_FORCE = 6
OUT_YIELD_FORCE = 7
OUT_MODE = 8
OUT_WORK = 9
OUT_DISSIPATION = 10
N_OUT = 11

# ---- stop codes (bit mask of ``stop_code``)
STOP_SAMPLE = 1
STOP_FIELD = 2
STOP_WINDOW_START = 4
STOP_WINDOW_END = 8

# ---- summary slots (``summary[N_SUMMARY]``): one meaning per slot
SUM_WORK_START = 0
SUM_WORK_END = 1
SUM_DISSIPATION_START = 2
SUM_DISSIPATION_END = 3
#: Iterations of the flow-step solves (technique 1: Newton/Halley on the cubic, or the general
#: path's Newton with its bracketed fallback where gas or a fluid mass is on), summed over the run.
SUM_NEWTON_ITERATIONS = 4
SUM_FLOW_SOLVES = 5
SUM_PEAK_FORCE = 6
#: Final fluid temperature rise of the thermal-drift hook, K (0 without it).
SUM_TEMPERATURE_RISE = 7
#: Lookup-table extrapolations of technique 2 (beyond the table's last force).
SUM_TABLE_EXTRAPOLATIONS = 8
N_SUMMARY = 9

# ---- event log columns (``events[capacity, N_EVENT]``)
EVENT_T = 0
EVENT_X1 = 1
EVENT_FROM = 2
EVENT_TO = 3
EVENT_CAUSE = 4
N_EVENT = 5

# ---- statuses (messages in hybridsim.simulation.status)
SUCCESS = 0
CHATTERING = 1
NONFINITE = 2
SOLVE_FAILED = 3
EVENT_LOCATION_FAILED = 4
EVENT_LOG_FULL = 5
#: The peer models' Bouc-Wen state needs more sub-steps in one sample interval than allowed.
TOO_STIFF = 6

# ---- damper modes
FLOW_BACKWARD = -1
LOCKED = 0
FLOW_FORWARD = 1

# ---- causes of a mode change
CAUSE_UNLOCK = 0
CAUSE_FLOW_REVERSAL = 1
CAUSE_FIELD_STEP = 2
CAUSE_START = 3

# ---- the extension array: hook blocks and their fields
#: Coefficients of the discovered force's features, in the order :func:`hybridsim.kernels.hooks.discovered_force`
#: sums them (the feature and its unit in each name: ``F = sum coefficient * feature``; ``u`` the control,
#: ``u_lag`` its first-order lag, ``t_r`` the time since the last piston reversal, ``w`` the reversal window).
DISCOVERED_TERMS = (
    "x_N_per_m", "v_N_s_per_m", "sign_v_N", "abs_v_N_s_per_m", "u_N", "u_lag_N", "u_v_N_s_per_m", "u_sign_v_N",
    "x_abs_x_N_per_m2", "x2_sign_v_N_per_m2", "x4_sign_v_N_per_m4", "force_rate_s", "locked_N", "locked_sign_v_N",
    "window_sign_v_N", "since_reversal_N_per_s", "time_N_per_s",
)
#: Constants of the discovered force: the yield law that turns the yield command back into the control
#: (``u = (F_y / coeff) ** (1 / exponent)``), the control lag (s) and the reversal window (s).
DISCOVERED_CONSTANTS = ("yield_coeff_N", "yield_exponent", "control_lag_s", "reversal_window_s")
#: (hook, fields) in slot order.  ``parallel``: piston forces in parallel with the fluid path,
#: ``F = preload + viscous v + (F_c + F_b exp(-|v| / v_s)) v / sqrt(v^2 + v_r^2)`` (Coulomb friction
#: with a Stribeck breakaway excess) plus a polytropic gas spring on the piston position; ``slow``:
#: slow states stepped at step start (lagged yield force, fluid
#: temperature); ``spring``: the gas-laden fluid column; ``inertia``: the fluid mass between spring
#: and valve (its own flow-step solve), or, where the joint's compliance share is above
#: :data:`JOINT_RIGID_SHARE`, behind that share of the column's compliance on the piston's side, driving
#: the column spring (the valve then massless; the joint's loss as a damping ratio); ``preyield``: a finite pre-yield viscosity (the locked
#: damper creeps, the biviscous Bingham beyond yield).
SLOT_BLOCKS = (
    ("parallel", ("coulomb_force_N", "coulomb_speed_m_s", "viscous_N_s_m", "preload_N",
                  "gas_stiffness_N_m", "gas_length_m", "gas_polytropic_index",
                  "breakaway_force_N", "stribeck_speed_m_s")),
    ("slow", ("field_lag_s", "thermal_coeff_per_K", "heat_capacity_J_per_K", "cooling_W_per_K",
              "field_slew_time_s_per_kN")),
    ("spring", ("gas_fraction", "gas_pressure_Pa", "area_m2", "column_m3", "polytropic_index")),
    ("inertia", ("fluid_mass_kg", "joint_compliance_share", "joint_damping_ratio")),
    ("preyield", ("viscosity_ratio",)),
    ("discovered", DISCOVERED_TERMS + DISCOVERED_CONSTANTS),
)
#: Fields that several effects may feed: their contributions add.  Every other field has one owner.
ADDITIVE_SLOTS = ("parallel.viscous_N_s_m", "parallel.preload_N")


def _allocate(blocks):
    index = {}
    for hook, fields in blocks:
        for field in fields:
            index[f"{hook}.{field}"] = len(index)
    return index


#: ``"hook.field"`` -> index into ``slots``.
SLOT = _allocate(SLOT_BLOCKS)
N_SLOTS = len(SLOT)

PARALLEL_COULOMB_FORCE = SLOT["parallel.coulomb_force_N"]
PARALLEL_COULOMB_SPEED = SLOT["parallel.coulomb_speed_m_s"]
PARALLEL_BREAKAWAY_FORCE = SLOT["parallel.breakaway_force_N"]
PARALLEL_STRIBECK_SPEED = SLOT["parallel.stribeck_speed_m_s"]
PARALLEL_VISCOUS = SLOT["parallel.viscous_N_s_m"]
PARALLEL_PRELOAD = SLOT["parallel.preload_N"]
PARALLEL_GAS_STIFFNESS = SLOT["parallel.gas_stiffness_N_m"]
PARALLEL_GAS_LENGTH = SLOT["parallel.gas_length_m"]
PARALLEL_GAS_POLYTROPIC = SLOT["parallel.gas_polytropic_index"]
SLOW_FIELD_LAG = SLOT["slow.field_lag_s"]
SLOW_THERMAL_COEFF = SLOT["slow.thermal_coeff_per_K"]
SLOW_HEAT_CAPACITY = SLOT["slow.heat_capacity_J_per_K"]
SLOW_COOLING = SLOT["slow.cooling_W_per_K"]
SLOW_FIELD_SLEW_TIME = SLOT["slow.field_slew_time_s_per_kN"]
SPRING_GAS_FRACTION = SLOT["spring.gas_fraction"]
SPRING_GAS_PRESSURE = SLOT["spring.gas_pressure_Pa"]
SPRING_AREA = SLOT["spring.area_m2"]
SPRING_COLUMN = SLOT["spring.column_m3"]
SPRING_POLYTROPIC = SLOT["spring.polytropic_index"]
INERTIA_FLUID_MASS = SLOT["inertia.fluid_mass_kg"]
INERTIA_JOINT_SHARE = SLOT["inertia.joint_compliance_share"]
INERTIA_JOINT_DAMPING_RATIO = SLOT["inertia.joint_damping_ratio"]
#: A fluid joint's compliance share at or below this is none: the fluid mass sits at the valve (a fit's
#: start just inside the share's lower bound of 0 is that form).
JOINT_RIGID_SHARE = 1e-9
PREYIELD_VISCOSITY_RATIO = SLOT["preyield.viscosity_ratio"]
DISCOVERED_FIRST = SLOT["discovered." + DISCOVERED_TERMS[0]]
N_DISCOVERED = len(DISCOVERED_TERMS)
DISCOVERED_YIELD_COEFF = SLOT["discovered.yield_coeff_N"]
DISCOVERED_YIELD_EXPONENT = SLOT["discovered.yield_exponent"]
DISCOVERED_CONTROL_LAG = SLOT["discovered.control_lag_s"]
DISCOVERED_WINDOW = SLOT["discovered.reversal_window_s"]
