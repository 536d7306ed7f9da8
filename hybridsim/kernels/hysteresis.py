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

**Creep** (:func:`creeping_states`): with the element in series with a pre-yield
dashpot (Spencer's ``c1``), the slider sees ``x - y`` with ``y' = lambda d_y zeta``,
so ``zeta' = r g(zeta, sign(r zeta))`` with ``r = x'/d_y - lambda zeta``: the Bouc-Wen
law of the slider's net rate.  No closed form; classical RK4 on sub-steps sized from
the rates (:data:`SUBSTEP_SIZE`), the right-hand side continuous (``r g`` vanishes
where the branch changes).  ``lambda = 0`` is the exact stepping above, to the last bit.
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


#: A sub-step of :func:`creeping_states` moves the state by at most about this much (the rate
#: bound ``(|dx|/d_y + lambda dt) max(1, rho)`` over the sample interval, split into pieces of this size).
SUBSTEP_SIZE = 0.2
#: Most sub-steps of one sample interval (a rate beyond it is stepped coarser, never refused).
MAX_SUBSTEPS = 10000


@inline_kernel
def creep_rate_of_state(zeta, rate_x, creep_rate, unloading_ratio):
    """d zeta / dt (1/s) at state ``zeta`` with the displacement rate ``rate_x = x' / d_y`` (1/s)."""
    net = rate_x - creep_rate * zeta
    if net * zeta >= 0.0:
        return net * (1.0 - zeta * zeta)
    return net * (1.0 + (unloading_ratio - 1.0) * zeta * zeta)


@kernel
def creeping_states(t, x, yield_displacement, unloading_ratio, creep_rate, out):
    """The state at each sample with the element creeping at rate ``creep_rate`` (1/s): written to ``out``.

    ``t`` (s) and ``x`` (m) the samples, the displacement linear between them, ``zeta = 0`` at the
    first.  ``creep_rate <= 0`` is :func:`hysteretic_states`.  Returns 0.
    """
    if creep_rate <= 0.0 or yield_displacement <= 0.0:
        return hysteretic_states(x, yield_displacement, unloading_ratio, out)
    zeta = 0.0
    if x.size > 0:
        out[0] = 0.0
    stiffest = max(1.0, unloading_ratio)
    for i in range(1, x.size):
        dt = t[i] - t[i - 1]
        rate_x = (x[i] - x[i - 1]) / (dt * yield_displacement) if dt > 0.0 else 0.0
        bound = (abs(rate_x) + creep_rate) * dt * stiffest
        pieces = min(max(1, int(math.ceil(bound / SUBSTEP_SIZE))), MAX_SUBSTEPS)
        h = dt / pieces
        for _ in range(pieces):
            k1 = creep_rate_of_state(zeta, rate_x, creep_rate, unloading_ratio)
            k2 = creep_rate_of_state(zeta + 0.5 * h * k1, rate_x, creep_rate, unloading_ratio)
            k3 = creep_rate_of_state(zeta + 0.5 * h * k2, rate_x, creep_rate, unloading_ratio)
            k4 = creep_rate_of_state(zeta + h * k3, rate_x, creep_rate, unloading_ratio)
            zeta += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        out[i] = zeta
    return 0
