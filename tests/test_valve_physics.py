"""Valve physics: closed-form anchors, the corrected dimensionless cubic, kernel-vs-twin."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridsim.kernels import valve as kernels
from hybridsim.model import valve as physics
from hybridsim.model.params import NOMINAL_RIG
from twins import damper_force_twin, damper_velocity_twin, spring_force_twin

DAMPER = NOMINAL_RIG.damper()
C = DAMPER.damping_N_s_m
K = DAMPER.stiffness_N_m
FIELDS = np.linspace(0.0, 8.0, 17)
# 12 decades of velocity.  Below ~1e-6 m/s at 8 kV/mm the inverse's condition
# number 2 F / (F - F_y) times eps exceeds 1e-12: a property of the problem.
VELOCITIES = np.logspace(-6, 6, 241)


def test_preset_gives_seed_yield_force_and_stiffness():
    # docs/design.md section 4: F_y(2 kV/mm) = 800 N (seed section 7), k = 3.5e6 N/m, m = 2.2 kg, c = 3439 N s/m
    assert DAMPER.yield_force(2.0) == pytest.approx(800.0, rel=5e-3)
    assert K == pytest.approx(3.5e6, rel=5e-3)
    assert DAMPER.mass_kg == pytest.approx(2.2, rel=5e-3)
    assert C == pytest.approx(3439.0, rel=5e-4)
    # hand derivation: k = B A^2 / V_c, m = rho V_total, c = 12 mu l A^2 / (b h^3)
    assert K == pytest.approx(1.0e9 * 1.5e-3**2 / 6.4e-4, rel=1e-14)
    assert DAMPER.mass_kg == pytest.approx(1700 * 1.3e-3, rel=1e-14)
    assert C == pytest.approx(12 * 0.2 * 0.1 * 1.5e-3**2 / (0.157 * 1e-3**3), rel=1e-14)


@pytest.mark.parametrize("field", FIELDS)
def test_round_trip_inverse_of_forward(field):
    forces = physics.damper_force(VELOCITIES, field, DAMPER)
    back = physics.damper_velocity(forces, field, DAMPER)
    np.testing.assert_allclose(back, VELOCITIES, rtol=1e-12, atol=0)
    back_negative = physics.damper_velocity(-forces, field, DAMPER)
    np.testing.assert_allclose(back_negative, -VELOCITIES, rtol=1e-12, atol=0)


@pytest.mark.parametrize("field", FIELDS)
def test_round_trip_forward_of_inverse(field):
    fy = DAMPER.yield_force(field)
    forces = fy + np.logspace(-6, 8, 200) * max(fy, 1.0)
    velocity = physics.damper_velocity(forces, field, DAMPER)
    np.testing.assert_allclose(physics.damper_force(velocity, field, DAMPER), forces, rtol=1e-12, atol=0)


def test_zero_field_is_exactly_newtonian():
    forces = physics.damper_force(VELOCITIES, 0.0, DAMPER)
    assert np.array_equal(forces, C * VELOCITIES)
    assert np.array_equal(physics.damper_velocity(C * VELOCITIES, 0.0, DAMPER), C * VELOCITIES / C)


@pytest.mark.parametrize("field", [0.5, 2.0, 8.0])
def test_vanishing_velocity_gives_yield_force(field):
    fy = DAMPER.yield_force(field)
    for u in (1e-300, 1e-200, 1e-30):
        assert physics.damper_force(u, field, DAMPER) == pytest.approx(fy, rel=1e-12)
        assert physics.damper_force(-u, field, DAMPER) == pytest.approx(-fy, rel=1e-12)
    assert physics.damper_force(0.0, field, DAMPER) == 0.0
    # inside the yield band the inverse is exactly zero
    assert physics.damper_velocity(0.999999 * fy, field, DAMPER) == 0.0


@pytest.mark.parametrize("field", FIELDS)
def test_damper_function_strictly_increasing(field):
    u = np.concatenate([-VELOCITIES[::-1], VELOCITIES])
    assert np.all(np.diff(physics.damper_force(u, field, DAMPER)) > 0.0)


def test_inverse_has_zero_gradient_at_yield():
    # seed Fig. 10(b): du/dF -> 0 at |F| = F_y; Buckingham-Reiner gives du/dF ~ 3 e / (c F_y) for F = F_y + e
    fy = DAMPER.yield_force(2.0)
    for excess in (1e-2, 1e-4):
        slope = (physics.damper_velocity(fy + 2 * excess, 2.0, DAMPER) - physics.damper_velocity(fy + excess, 2.0, DAMPER)) / excess
        assert slope == pytest.approx(3 * 1.5 * excess / (C * fy), rel=1e-2)


def test_large_velocity_asymptote():
    # Bingham slit at high flow: F -> c|u| + 1.5 F_y (from the cubic, dividing by F^2)
    fy = DAMPER.yield_force(3.0)
    u = 1e4
    assert physics.damper_force(u, 3.0, DAMPER) == pytest.approx(C * u + 1.5 * fy, rel=1e-9)


def test_kernel_matches_bisection_twin_forward():
    rng = np.random.default_rng(20261213)
    for _ in range(400):
        u = float(np.exp(rng.uniform(np.log(1e-6), np.log(1e3)))) * rng.choice([-1.0, 1.0])
        fy = float(rng.uniform(0.0, 5000.0))
        c = float(np.exp(rng.uniform(np.log(10.0), np.log(1e5))))
        twin = damper_force_twin(u, fy, c)
        kernel = kernels.damper_force(u, fy, c, 0.0, math.inf)
        # the twin bisects the cubic in dimensional form: its root carries an error of
        # about eps F_y / (3 y) near yield, y = |F| / F_y - 1
        y = abs(kernel) / fy - 1.0 if fy > 0 else 1.0
        assert kernel == pytest.approx(twin, rel=1e-13 + 1e-15 / max(y, 1e-300))


def test_kernel_matches_twin_inverse_and_spring():
    rng = np.random.default_rng(7)
    for _ in range(400):
        fy = float(rng.uniform(0.0, 5000.0))
        c = float(np.exp(rng.uniform(np.log(10.0), np.log(1e5))))
        force = float(rng.uniform(-3.0, 3.0) * (fy + 100.0))
        twin = damper_velocity_twin(force, fy, c)
        kernel = kernels.damper_velocity_exact(force, fy, c)
        # the printed (1 - 3s + 4s^3) form cancels near yield: scale the tolerance by its conditioning
        s = fy / (2 * abs(force)) if force != 0 else 0.0
        assert kernel == pytest.approx(twin, rel=1e-12 / max((1 - 2 * s) ** 2, 1e-300), abs=1e-300)
        k = float(np.exp(rng.uniform(np.log(1e4), np.log(1e8))))
        d = float(rng.uniform(-3.0, 3.0) * fy / (2 * k) + rng.uniform(-1e-6, 1e-6))
        assert kernels.spring_force(d, fy, k) == pytest.approx(spring_force_twin(d, fy, k), rel=1e-14, abs=1e-9)


def test_spring_continuity_and_slopes():
    fy = DAMPER.yield_force(2.0)
    corner = fy / (2 * K)
    for sign in (-1.0, 1.0):
        inside = physics.spring_force(sign * corner * (1 - 1e-12), 2.0, DAMPER)
        outside = physics.spring_force(sign * corner * (1 + 1e-12), 2.0, DAMPER)
        assert float(inside) == pytest.approx(sign * fy, rel=1e-10)
        assert float(outside) == pytest.approx(sign * fy, rel=1e-10)
    h = 1e-9
    for d, slope in [(0.0, 2 * K), (0.5 * corner, 2 * K), (-0.5 * corner, 2 * K), (3 * corner, K), (-3 * corner, K)]:
        numeric = (physics.spring_force(d + h, 2.0, DAMPER) - physics.spring_force(d - h, 2.0, DAMPER)) / (2 * h)
        assert float(numeric) == pytest.approx(slope, rel=1e-6)
    d = np.linspace(-5 * corner, 5 * corner, 20001)
    jumps = np.abs(np.diff(physics.spring_force(d, 2.0, DAMPER)))
    assert jumps.max() <= 2 * K * (d[1] - d[0]) * (1 + 1e-9)


# --- dimensionless form -------------------------------------------------------------------------


def _state_for_groups(pi2, pi3, rig=NOMINAL_RIG):
    """A valve state (flow, field) with Reynolds number pi2 and Hedstrom number pi3."""
    ubar = pi2 * rig.viscosity_Pa_s / (rig.density_kg_m3 * rig.gap_m)
    tau = pi3 * rig.viscosity_Pa_s**2 / (rig.density_kg_m3 * rig.gap_m**2)
    field = (tau / rig.yield_coeff_Pa) ** (1.0 / rig.yield_exponent)
    return ubar * rig.breadth_m * rig.gap_m, field, ubar, tau


def test_dimensionless_cubic_matches_equation_1_over_wide_range():
    rig = NOMINAL_RIG
    pi2 = np.logspace(-3, 4, 57)
    pi3 = np.concatenate([[0.0], np.logspace(-4, 8, 49)])
    p2, p3 = np.meshgrid(pi2, pi3)
    flow, field, ubar, tau = _state_for_groups(p2.ravel(), p3.ravel())
    dimensional = physics.pressure_drop(flow, field, rig)
    pi1 = physics.friction_coefficient(p2.ravel(), p3.ravel())
    dimensionless = pi1 * 2 * rig.length_m * rig.density_kg_m3 * ubar**2 / rig.gap_m
    np.testing.assert_allclose(dimensionless, dimensional, rtol=1e-12)
    np.testing.assert_allclose(physics.pressure_drop_dimensionless(flow, field, rig), dimensional, rtol=1e-12)
    # and each satisfies the seed's eq. 1 exactly as printed:
    # 4 (l tau/(h dP))^3 - 3 (l tau/(h dP)) + 1 - 12 mu l Q / (b h^3 dP) = 0
    ratio = rig.length_m * tau / (rig.gap_m * dimensional)
    newton = 12 * rig.viscosity_Pa_s * rig.length_m * flow / (rig.breadth_m * rig.gap_m**3 * dimensional)
    residual = 4 * ratio**3 - 3 * ratio + 1 - newton
    assert np.max(np.abs(residual)) < 1e-11


def test_printed_equation_3_is_garbled():
    # The seed's printed eq. 3, pi1^3 - (3/2 + 6 pi3/pi2)(pi3/pi2) pi1^2 + 0.5 (pi3/pi2)^3 = 0,
    # does not reproduce eq. 1; the corrected form does (previous test).
    pi2, pi3 = 50.0, 2e4
    flow, field, ubar, _ = _state_for_groups(pi2, pi3)
    truth = float(physics.pressure_drop(flow, field, NOMINAL_RIG))
    r = pi3 / pi2
    roots = np.roots([1.0, -(1.5 + 6 * r) * r, 0.0, 0.5 * r**3])
    printed_pi1 = max(z.real for z in roots if abs(z.imag) < 1e-9 * abs(z))
    printed = printed_pi1 * 2 * NOMINAL_RIG.length_m * NOMINAL_RIG.density_kg_m3 * ubar**2 / NOMINAL_RIG.gap_m
    assert abs(printed / truth - 1) > 0.1


def test_dimensionless_zero_field_is_laminar_slit():
    # pi3 = 0: pi1 = 6 / pi2 (plane Poiseuille), i.e. dP = 12 mu l Q / (b h^3)
    pi2 = np.logspace(-3, 4, 30)
    np.testing.assert_allclose(physics.friction_coefficient(pi2, 0.0), 6.0 / pi2, rtol=1e-15)


def test_dynamic_hedstrom_defaults_to_ideal_and_reduces_yield():
    rig = NOMINAL_RIG
    assert physics.dynamic_hedstrom(1e5, 10.0, 0.0, 100.0) == 1e5
    assert physics.dynamic_hedstrom(1e5, 0.0, 0.4, 100.0) == pytest.approx(1e5)
    assert physics.dynamic_hedstrom(1e5, 1e9, 0.4, 100.0) == pytest.approx(0.6e5, rel=1e-6)
    lossy = rig.replace(dyn_hedstrom_loss=0.3, dyn_hedstrom_re=100.0)
    flow = np.logspace(-7, -2, 40)
    ideal = physics.pressure_drop_dimensionless(flow, 2.0, rig)
    corrected = physics.pressure_drop_dimensionless(flow, 2.0, lossy)
    assert np.all(corrected < ideal)
    # dimensional (force) route with the same correction agrees with the dimensionless route
    damper = lossy.damper()
    force = physics.damper_force(flow / rig.area_m2, 2.0, damper)
    np.testing.assert_allclose(force, corrected * rig.area_m2, rtol=1e-12)


def test_dynamic_hedstrom_inverse_by_newton_round_trips():
    damper = NOMINAL_RIG.replace(dyn_hedstrom_loss=0.3, dyn_hedstrom_re=100.0).damper()
    assert physics.damper_function_is_increasing(damper, 8.0)
    for field in (0.0, 1.0, 4.0, 8.0):
        u = np.logspace(-5, 2, 60)
        force = physics.damper_force(u, field, damper)
        np.testing.assert_allclose(physics.damper_velocity(force, field, damper), u, rtol=1e-10)


@settings(max_examples=300, deadline=None)
@given(
    c=st.floats(1.0, 1e6),
    fy=st.floats(0.0, 1e5),
    log_u=st.floats(-6.0, 4.0),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_property_round_trip_and_monotone(c, fy, log_u, sign):
    u = sign * 10.0**log_u
    f = kernels.damper_force(u, fy, c, 0.0, math.inf)
    assert abs(f) >= fy
    assert math.copysign(1.0, f) == sign
    # conditioning of the inverse near yield: relative error ~ 2 eps |F| / (|F| - F_y)
    cond = 2 * abs(f) / (abs(f) - fy) if abs(f) > fy else math.inf
    assert kernels.damper_velocity_exact(f, fy, c) == pytest.approx(u, rel=max(1e-12, 8 * cond * 2.2e-16))
    assert kernels.damper_force(kernels.damper_velocity_exact(f, fy, c), fy, c, 0.0, math.inf) == pytest.approx(f, rel=1e-12)
    bigger = kernels.damper_force(u * 1.001, fy, c, 0.0, math.inf)
    assert sign * (bigger - f) > 0.0
