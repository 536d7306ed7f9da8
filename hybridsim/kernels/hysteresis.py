"""The pre-yield hysteresis element of ``preyield_hysteresis`` (numba): a Bouc-Wen state stepped exactly.

The element is rate-independent and driven by the piston displacement alone, so
it is stepped on the displacement samples, not inside the lock-logic loop: over a
piece where ``x`` moves linearly by ``dx`` the normalised Bouc-Wen law (exponent
2) has a closed-form solution, and no step size or stiffness limit applies (the
fixed-step RK4 of a Bouc-Wen state goes unstable at ``h lambda ~ 4``, issue 14).

With ``w = sign(dx) zeta`` (the state measured along the motion) and the distance
``L = |dx| / d_y`` in yield displacements:

* loading (``w >= 0``): ``dw/dL = 1 - w^2``, so ``w -> tanh(atanh(w) + L)``, which
  is ``(w + tanh L) / (1 + w tanh L)``;
* unloading (``w < 0``): ``dw/dL = 1 + q w^2`` with ``q = rho - 1``, ``rho`` the
  stiffness just after a reversal from saturation over the virgin stiffness; for
  ``q > 0`` the tangent's addition formula, for ``q < 0`` the hyperbolic
  tangent's, and a straight line for ``q = 0``, until ``w`` reaches zero, loading
  from there.

In Bouc-Wen's terms: ``A = 1``, ``n = 2``, ``gamma + beta = 1`` (saturation at
``|zeta| = 1``), ``gamma - beta = q``.  Never raises: a non-positive yield
displacement leaves the state at zero.
"""

from __future__ import annotations

import math

from hybridsim.kernels.jit import inline_kernel, kernel


@inline_kernel
def _unload(m, distance, q):
    """``m = -w > 0`` after unloading over ``distance`` yield displacements, and the distance left over (>= 0)."""
    if q > 0.0:
        root = math.sqrt(q)
        to_zero = math.atan(root * m) / root
        if distance >= to_zero:
            return 0.0, distance - to_zero
        step = math.tan(root * distance)
        return (root * m - step) / (root * (1.0 + root * m * step)), 0.0
    if q < 0.0:
        root = math.sqrt(-q)
        to_zero = math.atanh(min(root * m, 1.0 - 1e-15)) / root
        if distance >= to_zero:
            return 0.0, distance - to_zero
        step = math.tanh(root * distance)
        return (root * m - step) / (root * (1.0 - root * m * step)), 0.0
    if distance >= m:
        return 0.0, distance - m
    return m - distance, 0.0


@inline_kernel
def advance_state(zeta, dx, yield_displacement, unloading_ratio):
    """The normalised state ``zeta`` (|zeta| <= 1) after the displacement moves linearly by ``dx`` (m)."""
    if dx == 0.0 or yield_displacement <= 0.0:
        return zeta
    direction = 1.0 if dx > 0.0 else -1.0
    w = direction * zeta
    distance = abs(dx) / yield_displacement
    if w < 0.0:
        m, distance = _unload(-w, distance, unloading_ratio - 1.0)
        if distance <= 0.0:
            return -direction * m
        w = 0.0
    step = math.tanh(distance)
    return direction * (w + step) / (1.0 + w * step)


@kernel
def hysteretic_states(x, yield_displacement, unloading_ratio, out):
    """The state at each displacement sample ``x`` (m), from ``zeta = 0`` at the first: written to ``out``.

    The displacement is taken as linear between samples.  Returns 0 (a status, for the kernels' rule).
    """
    zeta = 0.0
    if x.size > 0:
        out[0] = 0.0
    for i in range(1, x.size):
        zeta = advance_state(zeta, x[i] - x[i - 1], yield_displacement, unloading_ratio)
        out[i] = zeta
    return 0
