"""Batch runs: a range of parameter sets through technique 1, one call of the lock kernel per set.

Each set runs the half of the lock kernel's loop its extension slots need (the trampoline
:func:`~hybridsim.kernels.lock.loop_for` chooses, a kernel compiled with ``nogil``), as a single
run does, so a set's result is bit-identical to a single run.
Scratch arrays are allocated once per range and cleared for each set (the lock kernel writes
them, never reads them), never inside the step loop.

The loop over sets is Python: the Python layer
(:func:`hybridsim.simulation.batch.simulate_batch`) runs one range per thread, and each set's
call releases the GIL for its whole step loop.  A numba loop over the sets (as this was) links
the whole lock kernel into its own module and optimises it once more on a cold start (2.1-3.2 CPU
s, before that 8-11 s as a ``parallel=True`` kernel), to save a call's dispatch per set
(microseconds, against milliseconds for a set's steps).
"""

from __future__ import annotations

import numpy as np

from hybridsim.kernels import layout
from hybridsim.kernels.jit import kernel
from hybridsim.kernels.lock import loop_for


@kernel
def squared_error_of(out, target_force):
    """Sum over samples of ``(F - target)^2``, N^2, in sample order (``out[n_samples, layout.N_OUT]``)."""
    total = 0.0
    for j in range(target_force.shape[0]):
        difference = out[j, layout.OUT_FORCE] - target_force[j]
        total += difference * difference
    return total


def run_lock_batch(
    first_set, end_set, t_start, dt, motion_code, params, tt, xx, vv, aa,
    stop_t, stop_code, stop_yield_force, stop_damping, yield_force_initial,
    damping, stiffness, mass, hedstrom_loss, transition_speed,
    x1_initial, max_switches_per_step, n_samples, slots,
    force_out, target_force, squared_error, summaries, status, steps,
):  # fmt: skip
    """Run the parameter sets ``first_set <= i < end_set`` (of ``n_sets = damping.shape[0]``).

    Per-set arrays: ``stop_yield_force[n_sets, n_stops]``, ``stop_damping[n_sets, n_stops]``,
    ``yield_force_initial``, ``damping`` (at the start), ``stiffness``, ``mass``, ``hedstrom_loss``, ``transition_speed``
    (each ``[n_sets]``) and the extension slots ``slots[n_sets, layout.N_SLOTS]`` (zeros: the
    seed model).  Outputs, written in rows ``first_set:end_set`` only (so calls on disjoint ranges
    may run at once): ``force_out[n_sets, n_samples]`` when its second dimension is
    ``n_samples`` (else no traces), ``squared_error[n_sets]`` (sum over samples of
    ``(F - target)^2``, when ``target_force`` has ``n_samples`` entries),
    ``summaries[n_sets, N_SUMMARY]``, ``status``, ``steps``.
    """
    # events are located (not recorded): a Python int, so the call has the signature of a single
    # run from Python and the lock kernel is compiled once
    locate_events = 1
    keep_traces = force_out.shape[1] == n_samples
    compare = target_force.shape[0] == n_samples
    out = np.zeros((n_samples, layout.N_OUT))
    events = np.zeros((1, layout.N_EVENT))
    summary = np.zeros(layout.N_SUMMARY)
    for i in range(first_set, end_set):
        out[:] = 0.0
        events[:] = 0.0
        summary[:] = 0.0
        code, _, n_steps, _ = loop_for(slots[i])(
            t_start, dt, motion_code, params, tt, xx, vv, aa,
            stop_t, stop_code, stop_yield_force[i], stop_damping[i], yield_force_initial[i],
            damping[i], stiffness[i], mass[i], hedstrom_loss[i], transition_speed[i],
            x1_initial, max_switches_per_step, locate_events, slots[i],
            out, events, summary,
        )  # fmt: skip
        status[i] = code
        steps[i] = n_steps
        summaries[i] = summary
        if keep_traces:
            force_out[i] = out[:, layout.OUT_FORCE]
        if compare:
            squared_error[i] = squared_error_of(out, target_force)
