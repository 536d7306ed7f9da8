"""The force of the ``motion`` route: a pre-yield hysteresis element driven by the piston motion alone.

``preyield_hysteresis`` (:mod:`hybridsim.effects.preyield_hysteresis`) acts in
parallel with the fluid path and reads nothing of its state, only the prescribed
piston displacement and the control.  So it is computed here, on the sample
times, and added to the piston force before the recorder's channel transforms
(a delayed force channel sees it at its own, delayed, times; the recorder's
moving average smooths it with the rest of the force).  The state is stepped
exactly by :func:`hybridsim.kernels.hysteresis.hysteretic_states` (without creep) or by RK4 on
sub-steps (:func:`hybridsim.kernels.hysteresis.creeping_states`).
"""

from __future__ import annotations

import numpy as np

from hybridsim.kernels.hysteresis import creeping_states
from hybridsim.model.inputs import FieldSchedule, SineMotion


def displacement_at(motion, times_s):
    """The piston displacement (m) at ``times_s``: closed form for a sinusoid, else linear between the samples."""
    times = np.asarray(times_s, dtype=float)
    if isinstance(motion, SineMotion):
        return np.asarray(motion.evaluate(times)[0], dtype=float)
    if times.shape == motion.t_s.shape and np.array_equal(times, motion.t_s):
        return np.asarray(motion.x_m, dtype=float)
    return np.interp(times, motion.t_s, motion.x_m)


def hysteretic_force(damper, motion, field, times_s, hysteresis):
    """Force of the pre-yield hysteresis element at ``times_s`` (N), zero state at the first time.

    Parameters
    ----------
    damper : DamperParameters
        The model (its yield law, valve modifications applied, sizes the element).
    motion : SineMotion or SampledMotion
    field : float or FieldSchedule
        The control; the element's strength follows the command ``F_h = h F_y(u(t))``.
    times_s : ndarray, shape (n,)
        Increasing times, s.
    hysteresis : tuple
        ``(share h, yield displacement d_y in m, unloading ratio rho, creep rate lambda in 1/s)``
        (``Assembly.hysteresis``).

    Returns
    -------
    ndarray, shape (n,)
    """
    share, yield_displacement, unloading_ratio, creep_rate = (float(value) for value in hysteresis)
    times = np.asarray(times_s, dtype=float)
    x = np.ascontiguousarray(displacement_at(motion, times), dtype=np.float64)
    control = field.value_at(times) if isinstance(field, FieldSchedule) else np.full(times.size, float(field))
    states = np.zeros(times.size)
    creeping_states(np.ascontiguousarray(times), x, yield_displacement, unloading_ratio, creep_rate, states)
    return share * np.asarray(damper.yield_force(control), dtype=float) * states
