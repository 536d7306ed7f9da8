"""Calibration to rig recordings (seed section 7; docs/design.md, fitting).

:func:`fit_recordings` is the entry: the seed's updating procedure
(:mod:`hybridsim.fitting.updating`) gives the start, then a joint bounded
least-squares fit (SciPy ``trf``, :mod:`hybridsim.fitting.least_squares`) of all
free parameters (:mod:`hybridsim.fitting.parameters`) over the whole set,
simulated with technique 1 at the recordings' own sample times
(:mod:`hybridsim.fitting.objective`), scanned parameters started from their
best scan value (:mod:`hybridsim.fitting.scan`), which also chooses an effect's
form: the local fit then holds what that form does not use and keeps to it
(:func:`hybridsim.fitting.parameters.held_to_form`).  The result computes its own
statistics: standard errors from the Jacobian, AIC/BIC and per-recording NRMSE
``rms(F_meas - F_model) / rms(F_meas)`` (:mod:`hybridsim.fitting.result`).

The start-up window and the hold-out are described in
:mod:`hybridsim.fitting.preparation`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from hybridsim import effects as registry
from hybridsim.effects import EffectContext
from hybridsim.fitting.least_squares import solve
from hybridsim.fitting.objective import WALL_FACTOR, Objective
from hybridsim.fitting.parameters import (LUMPED_KEYS, RELATIVE_FD_STEP, check_free, default_free, held_to_form,
                                          model_parameters)
from hybridsim.fitting.preparation import (
    MAX_STEP_S,
    PreparedRecording,
    default_holdout,
    nonzero_control_levels,
    nrmse,
    prepare_all,
    prepare_recording,
    split_holdout,
)
from hybridsim.fitting.result import FULL_KEYS, FitResult, config_with_damper
from hybridsim.progress import Progress, is_terminal
from hybridsim.fitting.scan import SCAN_RETUNED, scan_start
from hybridsim.fitting.updating import (
    stiffness_from_flow_reversal,
    updating_procedure,
    viscosity_from_zero_field,
    yield_by_error,
)

#: A start this close to a bound (relative to the range) is moved inside it.
BOUND_MARGIN = 1e-12


def _reporter(progress):
    """``say(text)``: a line on stderr when ``progress``, else nothing."""
    if not progress:
        return lambda text: None
    return lambda text: print(f"fit: {text}", file=sys.stderr, flush=True)


def fit_recordings(recordings, config, *, free=None, holdout=None, start=None, updating=True, threads=None,
                   progress=False, quiet=False, max_nfev=60, effects=None, force_offsets=True, stop=None,
                   memo=None):
    """Calibrate the seed model to a recording set.

    Parameters
    ----------
    recordings : list of Recording or PreparedRecording
        Prepared recordings (:func:`hybridsim.fitting.preparation.prepare_all`) are used as they
        are, so a caller that fits one set many times prepares it once.
    config : RigConfig
        The nominal ("manufacturer's") config: the starting point.
    free : sequence of str, optional
        Lumped names to fit (default: damping, yield coefficient, stiffness,
        and the yield exponent when two or more non-zero control levels exist).
    holdout : sequence of str, optional
        Recording names kept out of the fit (default :func:`default_holdout`).
    start : DamperParameters, optional
        Start here instead of running the updating procedure from the config.
    updating : bool
        Run the seed's three updating steps to get the start (default True).
    threads : int, optional
        Threads of the parallel batch.
    progress : bool
        Report progress on stderr: in a terminal a bar of the residual evaluations (its
        total ``max_nfev``, so its time left is an upper bound), else the ``fit:`` lines.
    quiet : bool
        With ``progress``, no bar even in a terminal (the lines instead).
    max_nfev : int
        Most residual evaluations of the least-squares fit.
    effects : dict, optional
        Candidate physics to include, ``{name: {parameter: start value}}``; their
        fittable parameters are freed along with the base parameters (all fitted
        together, so the base cannot hide the effect by re-tuning), but for those the
        form the scan chose does not use, which are held (``fluid_inertia``'s joint
        share and damping ratio where its mass sits at the valve).
    force_offsets : bool
        Fit one load-cell zero offset per recording (default True): a constant
        force error of the transducer, not damper physics.  Each offset is the
        mean residual of its recording, eliminated from the least-squares
        problem by projection (variable projection), so it costs no iterations;
        it counts as a parameter in AIC/BIC and is added to ``forces``.
    stop : callable, optional
        ``stop(residual, jacobian) -> bool``, asked after each least-squares iteration
        (:func:`hybridsim.fitting.least_squares.solve`); true ends the fit there, and the
        result says so (``stopped_early``).  A diagnosis stops a candidate that cannot pass.
    memo : dict, optional
        The objective's evaluations (:class:`hybridsim.fitting.objective.Objective`), shared by
        fits of the same problem: a stopped fit run again in full replays its points for free.

    Returns
    -------
    FitResult
    """
    if not progress:
        return _fit(recordings, config, free, holdout, start, updating, threads, False, max_nfev, effects,
                    force_offsets, stop, memo)
    with Progress(max_nfev, description="fit", unit="evaluations", quiet=quiet, count_lines=False) as bar:
        result = _fit(recordings, config, free, holdout, start, updating, threads, bar if bar.shows_bar else True,
                      max_nfev, effects, force_offsets, stop, memo)
    if not bar.shows_bar and is_terminal(sys.stderr):
        print(file=sys.stderr)  # ends the evaluation line rewritten in place
    return result


def _fit(recordings, config, free, holdout, start, updating, threads, progress, max_nfev, effects, force_offsets, stop,
         memo):
    """:func:`fit_recordings`' work; ``progress`` is false, true (the lines) or a bar."""
    started = time.perf_counter()
    say = progress.note if hasattr(progress, "note") else _reporter(progress)
    prepared = prepare_all(recordings)
    holdout, fit_set = split_holdout(prepared, holdout)
    if free is None:
        free = default_free(nonzero_control_levels(fit_set), field_on=any(p.schedule.max_abs_value > 0.0 for p in fit_set))
    free = check_free(free)
    damper = start if start is not None else config.damper()
    steps = {}
    if updating and start is None:
        damper, steps = updating_procedure(fit_set, damper, force_offsets=force_offsets, say=say)
    context = EffectContext.of(config)
    active = {}
    for name, values in (effects or {}).items():
        effect = registry.get(name)
        effect.check_values(values)  # the caller's starts; the fit's own points are not checked
        active[name] = effect.complete(values)
    # the scan chooses an effect's form (every form's parameters varying); the local fit then keeps to that form
    parameters = model_parameters(damper, free, active, forms_open=True)
    lower, upper = parameters.bounds()
    margin = BOUND_MARGIN * (upper - lower)
    vector = np.clip(parameters.vector(), lower + margin, upper - margin)
    objective = Objective(fit_set, parameters, damper, vector, context=context,
                          control_peak=max(p.schedule.max_abs_value for p in prepared),
                          force_offsets=force_offsets, threads=threads, progress=progress, memo=memo)
    vector = scan_start(objective, vector, (lower, upper), say=say)
    parameters, kept = held_to_form(parameters.with_vector(vector))
    objective = objective.restricted(parameters, kept)
    lower, upper = parameters.bounds()
    vector = np.clip(vector[kept], lower, upper)
    solution = solve(objective, vector, (lower, upper), max_nfev=max_nfev, stop=stop)
    result = FitResult.from_solution(solution, parameters, damper, config=config, prepared=prepared, holdout=holdout,
                                     force_offsets=force_offsets, free=free, steps=steps, threads=threads,
                                     context=context)
    return replace(result, elapsed_s=time.perf_counter() - started)


__all__ = [
    "FULL_KEYS", "LUMPED_KEYS", "MAX_STEP_S", "RELATIVE_FD_STEP", "SCAN_RETUNED", "WALL_FACTOR",
    "FitResult", "PreparedRecording", "config_with_damper", "default_holdout", "fit_recordings", "nrmse",
    "prepare_recording", "stiffness_from_flow_reversal", "viscosity_from_zero_field", "yield_by_error",
]
