"""Batch runs: a range of parameter sets through technique 1 in one numba call, without the GIL.

Each set runs the serial kernel :func:`~hybridsim.kernels.lock.run_lock_logic`
with its own extension slots, so a set's result is bit-identical to a single run.  Scratch arrays
are allocated once per call and cleared for each set (the lock kernel writes them, never reads
them), never inside the step loop.

The kernel is serial and releases the GIL (``nogil``): the Python layer
(:func:`hybridsim.simulation.batch.simulate_batch`) runs one call per thread on disjoint ranges of
sets.  A ``parallel=True`` kernel with ``prange`` did the same work, but numba's parallel lowering
linked the whole lock kernel into its gufunc and optimised it again: 8-11 CPU s of a cold
start, against 1.7-2.8 s for this serial loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hybridsim.kernels import layout
from hybridsim.kernels.lock import run_lock_logic


@njit(cache=True, nogil=True, error_model="numpy")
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
    # events are located (not recorded); an int64, not the literal 1, so the call has the
    # signature of a single run from Python: one specialisation of the lock kernel, compiled
    # once, not a second one with the constant folded in (which doubled the cold start)
    locate_events = np.int64(1)
    keep_traces = force_out.shape[1] == n_samples
    compare = target_force.shape[0] == n_samples
    out = np.zeros((n_samples, layout.N_OUT))
    events = np.zeros((1, layout.N_EVENT))
    summary = np.zeros(layout.N_SUMMARY)
    for i in range(first_set, end_set):
        out[:] = 0.0
        events[:] = 0.0
        summary[:] = 0.0
        code, _, n_steps, _ = run_lock_logic(
            t_start, dt, motion_code, params, tt, xx, vv, aa,
            stop_t, stop_code, stop_yield_force[i], stop_damping[i], yield_force_initial[i],
            damping[i], stiffness[i], mass[i], hedstrom_loss[i], transition_speed[i],
            x1_initial, max_switches_per_step, locate_events, slots[i],
            out, events, summary,
        )  # fmt: skip
        status[i] = code
        steps[i] = n_steps
        for j in range(layout.N_SUMMARY):
            summaries[i, j] = summary[j]
        if keep_traces:
            for j in range(n_samples):
                force_out[i, j] = out[j, layout.OUT_FORCE]
        if compare:
            total = 0.0
            for j in range(n_samples):
                difference = out[j, layout.OUT_FORCE] - target_force[j]
                total += difference * difference
            squared_error[i] = total
