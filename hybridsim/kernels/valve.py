"""Numba scalar kernels of the valve: Bingham root, damper function, inverse, spring.

Plain floats in, plain floats out; no objects, nothing allocated. The Python
layer (:mod:`hybridsim.model.valve`) validates inputs and converts units; these
functions assume SI and valid arguments.

The forward damper function solves the slit Bingham-plastic cubic (seed eq. 1)

    F^3 - (c|u| + 1.5 F_y) F^2 + 0.5 F_y^3 = 0

for its largest root.  Writing ``F = F_y (1 + y)`` and ``q = c|u| / F_y`` the
cubic becomes ``g(y) = y^2 (y + 1.5) / (1 + y)^2 = q``; ``g`` is increasing and
convex on ``y >= 0`` (``g' = 1 - (1 + y)^-3``, ``g'' = 3 (1 + y)^-4``), so Newton
converges monotonically once it is above the root, and ``y`` keeps full relative
precision however small the velocity is (no ``F - F_y`` cancellation).
"""

from __future__ import annotations

import math

from hybridsim.kernels.jit import kernel

#: Newton iterations allowed in :func:`bingham_excess`; a few suffice.
BINGHAM_MAX_ITERATIONS = 60


@kernel
def bingham_excess(q):
    """Root ``y >= 0`` of ``y^2 (y + 1.5) / (1 + y)^2 = q`` for ``q >= 0``.

    ``1 + y`` is the pressure drop in units of the yield pressure drop; ``q``
    the Newtonian pressure drop in the same unit.
    """
    if not q > 0.0:
        return 0.0
    # y >= sqrt(q / 1.5) and y >= q are both lower bounds of the root; the
    # large-q expansion y = q + 0.5 - 0.5 / (q + 1.5)^2 is accurate there.
    if q < 0.5:
        y = math.sqrt(q / 1.5)
    else:
        w = q + 1.5
        y = q + 0.5 - 0.5 / (w * w)
    for _ in range(BINGHAM_MAX_ITERATIONS):
        w = 1.0 + y
        g = y * y * (y + 1.5) / (w * w) - q
        slope = y * (y * y + 3.0 * y + 3.0) / (w * w * w)
        if slope <= 0.0:
            break
        step = g / slope
        y_next = y - step
        if y_next <= 0.0:
            y_next = 0.5 * y
        if abs(step) <= 4e-16 * y_next:
            return y_next
        y = y_next
    return y


@kernel
def effective_yield_force(speed, yield_force, hedstrom_loss, transition_speed):
    """Yield force after the dynamic-Hedstrom chain-breakdown correction, N.

    ``F_y (1 - d + d / (1 + |u| / u_c))``: the ideal Bingham plastic when
    ``d = 0``.  ``u_c`` (m/s of piston speed) corresponds to the transition
    Reynolds number ``pi2_c``.
    """
    if hedstrom_loss <= 0.0:
        return yield_force
    return yield_force * (1.0 - hedstrom_loss + hedstrom_loss / (1.0 + speed / transition_speed))


@kernel
def damper_force(velocity, yield_force, damping, hedstrom_loss, transition_speed):
    """Forward damper function chi(u), N.

    Parameters
    ----------
    velocity : float
        Damper velocity ``u``, m/s.
    yield_force : float
        Static yield force ``F_y >= 0``, N.
    damping : float
        Newtonian damping ``c = 12 mu l A^2 / (b h^3) > 0``, N s/m.
    hedstrom_loss, transition_speed : float
        Dynamic-Hedstrom loss fraction ``d`` in [0, 1) and transition speed
        ``u_c`` (m/s); ``d = 0`` is the ideal Bingham plastic.

    Returns
    -------
    float
        ``sign(u) F`` with ``F`` the largest root of the cubic; 0 at ``u = 0``
        (where the set-valued law allows anything in ``[-F_y, F_y]``).
    """
    speed = abs(velocity)
    if speed == 0.0:
        return 0.0
    fy = effective_yield_force(speed, yield_force, hedstrom_loss, transition_speed)
    if fy <= 0.0:
        return damping * velocity
    q = damping * speed / fy
    if q > 1e100:
        # F = F_y w with w = q + 1.5 - 0.5 / w^2: the last term is below rounding
        return math.copysign(damping * speed + 1.5 * fy, velocity)
    y = bingham_excess(q)
    return math.copysign(fy * (1.0 + y), velocity)


@kernel
def damper_velocity_exact(force, yield_force, damping):
    """Inverse damper function chi^-1(F) of the ideal Bingham plastic, m/s.

    Buckingham-Reiner for a slit: ``u = sign(F) (|F| - F_y)^2 (|F| + F_y / 2)
    / (c F^2)`` for ``|F| > F_y``, else 0.  Same as
    ``(|F| / c) (1 - 3 s + 4 s^3)`` with ``s = F_y / (2 |F|)``, written to keep
    precision near the yield force.
    """
    if yield_force <= 0.0:
        return force / damping  # Newtonian; the general formula would round differently
    magnitude = abs(force)
    if magnitude <= yield_force:
        return 0.0
    excess = magnitude - yield_force
    return math.copysign(
        excess * excess * (magnitude + 0.5 * yield_force) / (damping * magnitude * magnitude), force
    )


@kernel
def damper_force_slope(speed, yield_force, damping, hedstrom_loss, transition_speed):
    """Slope d chi / du at ``u = speed > 0``, N s/m (infinite as ``u -> 0+`` with field).

    ``F = F_e w(q)``, ``q = c u / F_e``, ``dw/dq = w^3 / (w^3 - 1)`` from
    differentiating ``q = w - 1.5 + 0.5 / w^2``.
    """
    fy = effective_yield_force(speed, yield_force, hedstrom_loss, transition_speed)
    if fy <= 0.0:
        return damping
    w = 1.0 + bingham_excess(damping * speed / fy)
    w3 = w * w * w
    dw_dq = w3 / (w3 - 1.0) if w3 > 1.0 else math.inf
    if hedstrom_loss <= 0.0:
        return damping * dw_dq
    ratio = 1.0 + speed / transition_speed
    dfy = -yield_force * hedstrom_loss / (transition_speed * ratio * ratio)
    return dfy * w + damping * (1.0 - speed * dfy / fy) * dw_dq


@kernel
def damper_speed_newton(magnitude, yield_force, damping, hedstrom_loss, transition_speed, guess):
    """Speed ``u > 0`` with ``chi(u) = magnitude > F_y``: bracketed Newton on the forward function.

    The one Newton on the damper function (the inverse with the dynamic-Hedstrom
    correction, and the velocity where the algebraic state restarts).  The bracket
    is ``(0, magnitude / c)`` since ``chi(u) >= c u``; Newton falls back to
    bisection whenever it leaves the bracket, starting from ``guess`` (m/s) when
    that lies inside.  Requires chi to be increasing (the Python layer checks that).
    """
    low = 0.0
    high = magnitude / damping
    u = guess
    if not (low < u < high):
        u = 0.5 * high
    for _ in range(200):
        residual = damper_force(u, yield_force, damping, hedstrom_loss, transition_speed) - magnitude
        if residual > 0.0:
            high = u
        else:
            low = u
        slope = damper_force_slope(u, yield_force, damping, hedstrom_loss, transition_speed)
        u_next = u - residual / slope if slope > 0.0 else 0.5 * (low + high)
        if not (low < u_next < high):
            u_next = 0.5 * (low + high)
        if abs(u_next - u) <= 2e-16 * u_next or high - low <= 2e-16 * high:
            return u_next
        u = u_next
    return u


@kernel
def damper_velocity_newton(force, yield_force, damping, hedstrom_loss, transition_speed):
    """Inverse damper function with the dynamic-Hedstrom correction, m/s.

    No closed form exists once ``d > 0``: :func:`damper_speed_newton` from the
    Buckingham-Reiner speed of the ideal valve.
    """
    magnitude = abs(force)
    if magnitude <= yield_force:
        return 0.0
    if hedstrom_loss <= 0.0:
        return damper_velocity_exact(force, yield_force, damping)
    guess = damper_velocity_exact(magnitude, yield_force, damping)
    return math.copysign(damper_speed_newton(magnitude, yield_force, damping, hedstrom_loss, transition_speed, guess), force)


@kernel
def spring_force(extension, yield_force, stiffness):
    """Bilinear compressibility spring kappa(d) of seed eq. 6, N.

    ``2 k d`` while ``|d| <= F_y / (2 k)`` (both fluid columns compressed),
    ``k d + sign(d) F_y / 2`` beyond (one column).  ``k`` is the stiffness of
    one fluid column, N/m; continuous at the corner, where it equals ``F_y``.
    """
    if 2.0 * stiffness * abs(extension) <= yield_force:  # |d| <= F_y / (2 k), without the division
        return 2.0 * stiffness * extension
    return stiffness * extension + math.copysign(0.5 * yield_force, extension)


@kernel
def damper_force_array(velocity, yield_force, damping, hedstrom_loss, transition_speed, out):
    """:func:`damper_force` over float64 arrays ``velocity`` and ``yield_force`` into ``out``."""
    for i in range(velocity.shape[0]):
        out[i] = damper_force(velocity[i], yield_force[i], damping, hedstrom_loss, transition_speed)


@kernel
def damper_velocity_array(force, yield_force, damping, hedstrom_loss, transition_speed, out):
    """Inverse damper function over float64 arrays into ``out`` (exact when ``d = 0``)."""
    for i in range(force.shape[0]):
        if hedstrom_loss > 0.0:
            out[i] = damper_velocity_newton(force[i], yield_force[i], damping, hedstrom_loss, transition_speed)
        else:
            out[i] = damper_velocity_exact(force[i], yield_force[i], damping)


@kernel
def spring_force_array(extension, yield_force, stiffness, out):
    """:func:`spring_force` over float64 arrays into ``out``."""
    for i in range(extension.shape[0]):
        out[i] = spring_force(extension[i], yield_force[i], stiffness)


@kernel
def bingham_root_array(newtonian, yield_part, out):
    """Largest root ``P`` of ``P^3 - (N + 1.5 Y) P^2 + 0.5 Y^3 = 0`` elementwise.

    ``N >= 0`` and ``Y >= 0`` are the Newtonian and yield terms in any one unit
    (Pa for eq. 1; friction-coefficient units for the dimensionless form).
    """
    for i in range(newtonian.shape[0]):
        n = newtonian[i]
        y = yield_part[i]
        if y <= 0.0:
            out[i] = n
        else:
            out[i] = y * (1.0 + bingham_excess(n / y))
