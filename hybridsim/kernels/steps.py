"""Step bookkeeping shared by the step loops of both techniques (numba): stops, samples, event log."""

from __future__ import annotations

from numba import types

from hybridsim.kernels import layout
from hybridsim.kernels.jit import called_kernel, typed_called_kernel

_INT, _FLOAT = types.int64, types.float64
_TABLE = types.float64[:, ::1]

#: A stop within this fraction of a step of a grid point ends that step (which grows or shrinks by
#: as much) instead of leaving a sliver: a recording's clock, its interval estimated from the time
#: column, drifts from the grid by ~1e-12 s over seconds, and a sliver step h << dt makes the flow
#: update v = (driving - G) / K1 with K1 = k h / 2 lose all precision -- jitter of 1e-4 N that
#: swamps finite-difference Jacobians.  Steps stay exact (they end on the stop); nothing is snapped.
STOP_SNAP = 1e-6
#: A step whose length is within this fraction of dt is a regular (full) step.
REGULAR_TOLERANCE = 1e-9


@typed_called_kernel(_INT, _FLOAT, _FLOAT, _INT, _INT, _INT, _TABLE)
def log_event(n_events, t, x1, mode_from, mode_to, cause, events):
    """Append (t, x1, from, to, cause) as a row of ``events``; rows past its length are counted only."""
    if n_events < events.shape[0]:
        row = events[n_events]
        row[layout.EVENT_T], row[layout.EVENT_X1], row[layout.EVENT_CAUSE] = t, x1, cause
        row[layout.EVENT_FROM], row[layout.EVENT_TO] = mode_from, mode_to
    return n_events + 1


@called_kernel
def stop_cursor(stop_t, dt):
    """Start of the walk along the stop list: (n_stops, next stop, grid index, snap s, regular tolerance s)."""
    return stop_t.shape[0], 0, 0, STOP_SNAP * dt, REGULAR_TOLERANCE * dt


@typed_called_kernel(_FLOAT, _FLOAT, _INT, _FLOAT, _FLOAT)
def next_step_end(t_start, dt, grid_index, target, snap):
    """End of the next step -- the next grid point, or the next stop if it comes first -- and the grid index.

    Grid points are ``t_start + i dt`` (multiplied, not accumulated, so they do not drift); a
    stop within ``snap`` of a grid point is that grid point.
    """
    grid_next = t_start + (grid_index + 1) * dt
    if target <= grid_next + snap:
        if target >= grid_next - snap:
            return target, grid_index + 1
        return target, grid_index
    return grid_next, grid_index + 1


@typed_called_kernel(_TABLE, _INT, *[_FLOAT] * 8, _INT, _FLOAT, _FLOAT)
def record_sample(out, n_samples, t, x, v, a, x1, v1, force, yield_force, mode, work, dissipation):
    """Write one output row (the ``layout.OUT_*`` channels) if ``out`` has room; return the new sample count."""
    if n_samples < out.shape[0]:
        out[n_samples, layout.OUT_T] = t
        out[n_samples, layout.OUT_X] = x
        out[n_samples, layout.OUT_V] = v
        out[n_samples, layout.OUT_A] = a
        out[n_samples, layout.OUT_X1] = x1
        out[n_samples, layout.OUT_V1] = v1
        out[n_samples, layout.OUT_FORCE] = force
        out[n_samples, layout.OUT_YIELD_FORCE] = yield_force
        out[n_samples, layout.OUT_MODE] = mode
        out[n_samples, layout.OUT_WORK] = work
        out[n_samples, layout.OUT_DISSIPATION] = dissipation
    return n_samples + 1


@called_kernel
def record_window(code, summary, work, dissipation):
    """Store work and dissipation (J) in the summary at a loop-area window stop."""
    if code & layout.STOP_WINDOW_START:
        summary[layout.SUM_WORK_START] = work
        summary[layout.SUM_DISSIPATION_START] = dissipation
    if code & layout.STOP_WINDOW_END:
        summary[layout.SUM_WORK_END] = work
        summary[layout.SUM_DISSIPATION_END] = dissipation
