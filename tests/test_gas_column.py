"""The gas-laden spring's kernels against the column's physics written out here, and the step loops' build.

The reference is the physics, not the kernels: one column of liquid (stiffness ``k``) with a gas
fraction ``phi`` of its volume ``V_c`` at charge pressure ``p0`` on area ``A``, compressed
polytropically (index ``n``), has the extension ``d_col(f) = f (1 - phi) / k + phi V_c / (n A)
ln(1 + f / (A p0))`` under the force ``f``; the spring of seed eq. 6 carries ``|F| = 2 f`` within
the corner (both columns) and ``f + F_y / 2`` beyond (one column).  Its inverse is found here by
SciPy's ``brentq`` at ``xtol`` 1e-15 N, its derivatives by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from scipy.optimize import brentq

from hybridsim.kernels import hooks, inverse, layout, lock, peers, steps

STIFFNESS = 3.5e6  # N/m, one column
YIELD_FORCE = 800.0  # N
GAS = {"phi": 2e-4, "column": 6.4e-4, "area": 1.5e-3, "pressure": 1.713e5, "index": 1.4}


def _slots(**gas):
    values = {**GAS, **gas}
    slots = np.zeros(layout.N_SLOTS)
    slots[layout.SPRING_GAS_FRACTION] = values["phi"]
    slots[layout.SPRING_COLUMN] = values["column"]
    slots[layout.SPRING_AREA] = values["area"]
    slots[layout.SPRING_GAS_PRESSURE] = values["pressure"]
    slots[layout.SPRING_POLYTROPIC] = values["index"]
    return slots


def _column_extension(f, **gas):
    g = {**GAS, **gas}
    return f * (1.0 - g["phi"]) / STIFFNESS + g["phi"] * g["column"] / (g["index"] * g["area"]) * math.log1p(
        f / (g["area"] * g["pressure"]))


def _spring_force(extension, **gas):
    """kappa(d): the column force from brentq, then the bilinear structure."""
    magnitude = abs(extension)
    if magnitude == 0.0:
        return 0.0
    f = brentq(lambda force: _column_extension(force, **gas) - magnitude, 0.0, magnitude * STIFFNESS * 10.0,
               xtol=1e-15, rtol=1e-15, maxiter=500)
    return math.copysign(2.0 * f if f <= 0.5 * YIELD_FORCE else f + 0.5 * YIELD_FORCE, extension)


@njit(cache=False)
def _near(extension, yield_force, stiffness, slots, near):
    return hooks.gas_spring_force_near(extension, yield_force, hooks.gas_column(stiffness, slots), near)


@njit(cache=False)
def _tangent(gas_on, extension, force, yield_force, stiffness, slots):
    return hooks.spring_tangent_of(gas_on, extension, force, yield_force, stiffness, hooks.gas_column(stiffness, slots))


@njit(cache=False)
def _state(magnitude, yield_force, stiffness, slots):
    return hooks.spring_state_of(magnitude, yield_force, hooks.gas_column(stiffness, slots))


@pytest.mark.parametrize("gas", [{}, {"phi": 5e-3}, {"phi": 1e-6, "pressure": 1e6}])
def test_the_gas_spring_inverse_from_any_start_is_the_columns_inverse(gas):
    # Newton from the lower bound (no guess), from far above and below the root, from the wrong
    # sign, from the root itself and from no finite force at all: each lands on brentq's root to rounding
    slots = _slots(**gas)
    corner = _column_extension(0.5 * YIELD_FORCE, **gas)
    for extension in (1e-9, 0.3 * corner, corner, -0.9 * corner, 3.0 * corner, -20.0 * corner):
        expected = _spring_force(extension, **gas)
        for near in (0.0, 10.0 * expected, 0.01 * expected, -expected, expected, expected + 3.0, math.inf, -math.inf,
                     math.nan, 1e300):
            got = _near(extension, YIELD_FORCE, STIFFNESS, slots, near)
            assert abs(got - expected) <= 4e-15 * abs(expected) + 1e-300, (extension, near, got, expected)
        assert hooks.gas_spring_force(extension, YIELD_FORCE, STIFFNESS, slots) == _near(
            extension, YIELD_FORCE, STIFFNESS, slots, 0.0)


def test_the_gas_springs_state_is_its_extension_and_the_hand_derivatives():
    # |d|(F), d|d|/dF and -d^2|d|/dF^2 on both sides of the corner: d_col' = (1 - phi) / k + g / (A p0 + f),
    # d_col'' = -g / (A p0 + f)^2, g = phi V_c / (n A); within the corner f = F / 2 (the chain rule's halves)
    slots = _slots()
    g = GAS["phi"] * GAS["column"] / (GAS["index"] * GAS["area"])
    pressure_force = GAS["area"] * GAS["pressure"]
    for magnitude in (1.0, 0.5 * YIELD_FORCE, YIELD_FORCE, 1.7 * YIELD_FORCE, 30.0 * YIELD_FORCE):
        f, chain = (0.5 * magnitude, 0.5) if magnitude <= YIELD_FORCE else (magnitude - 0.5 * YIELD_FORCE, 1.0)
        extension, compliance, fall = _state(magnitude, YIELD_FORCE, STIFFNESS, slots)
        assert extension == pytest.approx(_column_extension(f), rel=1e-15)
        assert compliance == pytest.approx(chain * ((1.0 - GAS["phi"]) / STIFFNESS + g / (pressure_force + f)), rel=1e-15)
        assert fall == pytest.approx(chain**2 * g / (pressure_force + f) ** 2, rel=1e-15)
        assert extension == hooks.spring_extension(magnitude, YIELD_FORCE, STIFFNESS, slots)
        assert compliance == hooks.spring_compliance(magnitude, YIELD_FORCE, STIFFNESS, slots)
        assert _tangent(True, extension, magnitude, YIELD_FORCE, STIFFNESS, slots) == pytest.approx(1.0 / compliance,
                                                                                                    rel=1e-15)


def test_without_gas_the_column_helpers_are_the_bilinear_spring():
    slots = np.zeros(layout.N_SLOTS)
    corner = 0.5 * YIELD_FORCE / STIFFNESS
    for extension in (0.5 * corner, corner, 1.5 * corner, -4.0 * corner):
        spring = 2.0 * STIFFNESS * extension if abs(extension) <= corner else (
            STIFFNESS * extension + math.copysign(0.5 * YIELD_FORCE, extension))
        assert hooks.spring(extension, YIELD_FORCE, STIFFNESS, slots) == pytest.approx(spring, rel=1e-15)
        tangent = 2.0 * STIFFNESS if abs(extension) <= corner else STIFFNESS
        assert _tangent(False, extension, spring, YIELD_FORCE, STIFFNESS, slots) == tangent


def _binds_an_array_in_a_branchy_helper_source():
    # an inlined helper that binds its array argument and branches: the pattern of the step loops' hooks
    @njit(inline="always")
    def helper(x, values):
        total = values[0] * x
        if values[1] > 0.0:
            total += math.sqrt(values[1] + x * x)
            if values[2] > 0.0:
                total += math.exp(-values[2] * x)
        return total

    def loop(n, values, out):
        total = 0.0
        for i in range(n):
            total += helper(1e-3 * i, values)
            if total > 1e300:
                out[0] = total
        return total

    return loop


def test_the_step_loops_are_built_without_reference_counts():
    # numba's `_nrt` switch is internal: check it still removes the per-call counts on this pattern,
    # and that the step loops carry it (their IR is not available from the cache)
    loop = _binds_an_array_in_a_branchy_helper_source()
    values, out = np.array([1.0, 2.0, 3.0]), np.zeros(1)
    counted = njit(cache=False, error_model="numpy")(loop)
    uncounted = njit(cache=False, error_model="numpy", _nrt=False)(loop)
    assert counted(1000, values, out) == uncounted(1000, values, out)
    assert "NRT_incref" in counted.inspect_llvm(counted.signatures[0])
    ir = uncounted.inspect_llvm(uncounted.signatures[0])
    assert "NRT_incref" not in ir and "NRT_decref" not in ir
    for dispatcher in (lock._seed_step_loop, lock._hooked_step_loop, peers.run_peer):
        assert dispatcher.targetoptions["_nrt"] is False, dispatcher


def _stage(x, values):
    # large enough that LLVM's own inliner leaves the plain calls to it in place (checked below)
    total = 0.0
    for k in range(values.shape[0]):
        w = values[k] * x + 1.0
        for j in range(3):
            total += math.sqrt(w * w + j) + math.exp(-w) * math.sin(w + j) + math.log1p(w * w + j)
            if total > 1e6:
                total = math.cos(total) + math.atan2(w, total) + math.tanh(x * w)
            elif total < -1e6:
                total = math.sin(total) - math.atan2(total, w) + math.tanh(w - x)
            else:
                total -= math.expm1(-abs(w)) * math.cosh(0.1 * w) / (1.0 + w * w)
        if values[0] > 2.0:
            for j in range(values.shape[0]):
                total += math.gamma(1.0 + abs(values[j])) * math.erf(w) + math.lgamma(2.0 + w * w)
    return total


def _four_stages_source(stage):
    def step(n, values):
        total = 0.0
        for i in range(n):
            x = 1e-3 * i
            total += stage(x, values) + 2.0 * stage(x + 0.5, values) + 2.0 * stage(x + 0.25, values) + stage(x + 1.0, values)
        return total

    return step


def _calls_to(dispatcher, callee):
    ir = dispatcher.inspect_llvm(dispatcher.signatures[0])
    # `callee` as it appears in the mangled name (length-prefixed, then the ABI tag)
    return sum(1 for line in ir.splitlines() if " call " in line and callee in line)


def test_a_helper_typed_once_is_inlined_by_llvm_at_every_site():
    # technique 2's `_rates` relies on numba's `forceinline` (LLVM's alwaysinline): check the switch
    # still inlines a helper LLVM would otherwise call, and that the kernels carry it
    forced = njit(cache=False, error_model="numpy", _nrt=False, forceinline=True)(_stage)
    plain = njit(cache=False, error_model="numpy")(_stage)
    values = np.linspace(0.1, 1.0, 8)
    with_forced = njit(cache=False, error_model="numpy")(_four_stages_source(forced))
    with_plain = njit(cache=False, error_model="numpy")(_four_stages_source(plain))
    assert with_forced(50, values) == pytest.approx(with_plain(50, values), rel=1e-14)
    assert _calls_to(with_plain, "6_stageB") == 4
    assert _calls_to(with_forced, "6_stageB") == 0
    # and in technique 2 itself: compiled afresh (its cached code has no IR to read), no call to a stage
    from hybridsim import SineMotion, nominal_config, simulate

    simulate(nominal_config(), SineMotion(8e-3, 2.0), 2.0, duration_s=0.01, dt_s=1e-5, method="inverse")
    fresh = njit(cache=False, error_model="numpy")(inverse.run_inverse.py_func)
    fresh.compile(inverse.run_inverse.signatures[0])
    # the stage's symbol as the pattern names it (so the count below can find it)
    assert inverse._rates.overloads and all("6_ratesB" in compiled.fndesc.mangled_name
                                            for compiled in inverse._rates.overloads.values())
    assert _calls_to(fresh, "6_ratesB") == 0
    # numba's callee inherits `nrt` from the caller it is first compiled in: the called helpers set
    # it themselves, so one compiled first from Python brings no counts into a loop compiled later
    for helper in (steps.log_event, steps.record_sample, hooks.spring_of, hooks.parallel_force, lock.predicted):
        assert helper.targetoptions["_nrt"] is False, helper
