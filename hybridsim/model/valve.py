"""The seed's valve physics as a Python API: arrays in, arrays out, SI units.

Thin, validating wrappers around the numba kernels of
:mod:`hybridsim.kernels.valve`.

Dimensional form (seed eq. 1): with ``P_N = 12 mu l |Q| / (b h^3)`` and
``P_y = 2 l tau_b / h`` the valve pressure drop is the largest root of
``P^3 - (P_N + 1.5 P_y) P^2 + 0.5 P_y^3 = 0``.

Dimensionless form (seed eqs. 2-3, **corrected**): with ``pi1 = P h / (2 l rho
ubar^2)``, ``pi2 = rho ubar h / mu``, ``pi3 = tau_b rho h^2 / mu^2`` and
``ubar = Q / (b h)``, dividing eq. 1 by ``(2 l rho ubar^2 / h)^3`` gives

    pi1^3 - (1.5 pi3 / pi2^2 + 6 / pi2) pi1^2 + 0.5 (pi3 / pi2^2)^3 = 0,

because ``P_N`` becomes ``6 / pi2`` and ``P_y`` becomes ``pi3 / pi2^2``.  The
seed's printed eq. 3 lost these powers of ``pi2``.
"""

from __future__ import annotations

import functools

import numpy as np

from hybridsim.kernels import valve as kernels
from hybridsim.model.params import DamperParameters, RigGeometry

__all__ = [
    "yield_stress",
    "damper_force",
    "damper_velocity",
    "spring_force",
    "pressure_drop",
    "pressure_drop_dimensionless",
    "dimensionless_groups",
    "friction_coefficient",
    "dynamic_hedstrom",
    "damper_function_is_increasing",
]


def _float_array(value):
    return np.asarray(value, dtype=np.float64)


def _broadcast(*arrays):
    shaped = np.broadcast_arrays(*[_float_array(a) for a in arrays])
    shape = shaped[0].shape
    return shape, [np.ascontiguousarray(a.ravel()) for a in shaped]


def _shaped(out, shape):
    # a 0-d input gives a Python-float-like numpy scalar, not a 0-d array
    return out.reshape(shape) if shape else out[0]


def yield_stress(field_kV_per_mm, alpha_Pa, beta):
    """Bingham yield stress ``tau_b = alpha (|E| / 1 kV/mm)^beta``, Pa."""
    return alpha_Pa * np.abs(np.asarray(field_kV_per_mm, dtype=float)) ** beta


def damper_force(velocity_m_s, control, damper: DamperParameters):
    """Forward damper function chi(u, E): the valve force at damper velocity ``u``, N.

    Parameters
    ----------
    velocity_m_s : array_like
        Damper velocity, m/s.
    control : array_like
        Control input (field in kV/mm, or current/voltage for a lumped MR
        damper), broadcast against ``velocity_m_s``.
    damper : DamperParameters

    Returns
    -------
    ndarray
        ``sign(u) F``; exactly 0 where ``u == 0`` (the set-valued point).
    """
    return _valve_array(kernels.damper_force_array, velocity_m_s, control, damper)


def damper_velocity(force_N, control, damper: DamperParameters):
    """Inverse damper function chi^-1(F, E), m/s: 0 inside the yield band.

    Exact (Buckingham-Reiner) for the ideal Bingham plastic; a bracketed
    Newton solve on the forward function when the dynamic-Hedstrom loss is on.
    """
    return _valve_array(kernels.damper_velocity_array, force_N, control, damper)


def _valve_array(array_kernel, values, control, damper):
    """``array_kernel`` (chi or chi^-1 over arrays) on ``values`` broadcast against the control's yield force."""
    shape, (broadcast_values, fy) = _broadcast(values, damper.yield_force(control))
    out = np.empty_like(broadcast_values)
    array_kernel(broadcast_values, fy, damper.damping_N_s_m, damper.hedstrom_loss,
                 damper.hedstrom_transition_speed_m_s, out)
    return _shaped(out, shape)


def spring_force(extension_m, control, damper: DamperParameters):
    """Bilinear compressibility spring kappa(x - x1) of seed eq. 6, N."""
    shape, (d, fy) = _broadcast(extension_m, damper.yield_force(control))
    out = np.empty_like(d)
    kernels.spring_force_array(d, fy, damper.stiffness_N_m, out)
    return _shaped(out, shape)


def _bingham_root(newtonian, yield_part):
    shape, (n, y) = _broadcast(newtonian, yield_part)
    out = np.empty_like(n)
    kernels.bingham_root_array(n, y, out)
    return _shaped(out, shape)


def pressure_drop(flow_m3_s, field_kV_per_mm, rig: RigGeometry):
    """Valve pressure drop from the dimensional cubic (seed eq. 1), Pa (sign of the flow)."""
    flow = np.asarray(flow_m3_s, dtype=float)
    tau = yield_stress(field_kV_per_mm, rig.yield_coeff_Pa, rig.yield_exponent)
    newtonian = 12.0 * rig.viscosity_Pa_s * rig.length_m * np.abs(flow) / (rig.breadth_m * rig.gap_m**3)
    yield_part = 2.0 * rig.length_m * tau / rig.gap_m
    return np.sign(flow) * np.asarray(_bingham_root(newtonian, yield_part))


def dimensionless_groups(pressure_Pa, flow_m3_s, field_kV_per_mm, rig: RigGeometry):
    """The seed's eq. 2 groups for a valve state.

    Returns
    -------
    pi1, pi2, pi3 : ndarray
        Friction coefficient ``P h / (2 l rho ubar^2)``, Reynolds number
        ``rho ubar h / mu`` and Hedstrom number ``tau_b rho h^2 / mu^2``, with
        ``ubar = |Q| / (b h)``.
    """
    ubar = np.abs(np.asarray(flow_m3_s, dtype=float)) / (rig.breadth_m * rig.gap_m)
    tau = yield_stress(field_kV_per_mm, rig.yield_coeff_Pa, rig.yield_exponent)
    with np.errstate(divide="ignore", invalid="ignore"):
        pi1 = np.abs(pressure_Pa) * rig.gap_m / (2.0 * rig.length_m * rig.density_kg_m3 * ubar**2)
    pi2 = rig.density_kg_m3 * ubar * rig.gap_m / rig.viscosity_Pa_s
    pi3 = tau * rig.density_kg_m3 * rig.gap_m**2 / rig.viscosity_Pa_s**2
    return pi1, pi2, pi3 + 0.0 * pi2


def dynamic_hedstrom(pi3, pi2, loss, transition_reynolds):
    """Dynamic Hedstrom number ``pi3 (1 - d + d / (1 + pi2 / pi2_c))`` (chain breakdown with flow)."""
    pi3 = np.asarray(pi3, dtype=float)
    if loss == 0.0:
        return pi3 + 0.0 * np.asarray(pi2, dtype=float)
    return pi3 * (1.0 - loss + loss / (1.0 + np.asarray(pi2, dtype=float) / transition_reynolds))


def friction_coefficient(pi2, pi3):
    """``pi1`` from the corrected dimensionless cubic, for ``pi2 > 0``, ``pi3 >= 0``.

    Largest root of ``pi1^3 - (1.5 pi3/pi2^2 + 6/pi2) pi1^2 + 0.5 (pi3/pi2^2)^3 = 0``.
    Pass a dynamic Hedstrom number (:func:`dynamic_hedstrom`) for the modified
    Bingham function.
    """
    pi2 = np.asarray(pi2, dtype=float)
    pi3 = np.asarray(pi3, dtype=float)
    if np.any(pi2 <= 0.0):
        raise ValueError("pi2 (Reynolds number) must be > 0; at zero flow pi1 is undefined")
    return _bingham_root(6.0 / pi2, pi3 / pi2**2)


def pressure_drop_dimensionless(flow_m3_s, field_kV_per_mm, rig: RigGeometry, *, dynamic=True):
    """Valve pressure drop through the dimensionless route, Pa (sign of the flow).

    ``pi2, pi3`` from the state, ``pi1`` from the corrected cubic (with the
    dynamic Hedstrom number of the rig when ``dynamic``), then
    ``P = pi1 2 l rho ubar^2 / h``.  Zero flow gives 0.
    """
    flow = np.asarray(flow_m3_s, dtype=float)
    _, pi2, pi3 = dimensionless_groups(0.0, flow, field_kV_per_mm, rig)
    if dynamic:
        pi3 = dynamic_hedstrom(pi3, pi2, rig.dyn_hedstrom_loss, rig.dyn_hedstrom_re)
    moving = pi2 > 0.0
    pressure = np.zeros(np.broadcast(flow, pi3).shape)
    pi2_b, pi3_b = np.broadcast_arrays(pi2, pi3)
    ubar = np.broadcast_to(np.abs(flow) / (rig.breadth_m * rig.gap_m), pressure.shape)
    if np.any(moving):
        pi1 = friction_coefficient(pi2_b[moving], pi3_b[moving])
        pressure[moving] = pi1 * 2.0 * rig.length_m * rig.density_kg_m3 * ubar[moving] ** 2 / rig.gap_m
    return np.sign(flow) * pressure


def damper_function_is_increasing(damper: DamperParameters, control, *, points=2000):
    """Whether chi(u) rises strictly with speed at ``control`` (needed for a unique inverse).

    Checked on a log grid of speeds from 1e-9 to 1e3 m/s; always true for the
    ideal Bingham plastic.  Answers are cached (a fit asks the same question of
    the same parameter set for every recording and again in the batch).
    """
    if damper.hedstrom_loss == 0.0:
        return True
    return _is_increasing(damper, float(control), int(points))


@functools.lru_cache(maxsize=4096)
def _is_increasing(damper, control, points):
    speeds = np.logspace(-9, 3, points)
    forces = damper_force(speeds, control, damper)
    return bool(np.all(np.diff(forces) > 0.0))
