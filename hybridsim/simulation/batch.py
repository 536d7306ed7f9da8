"""Batch simulation and parameter sweeps (robust-control studies, fit Jacobians).

:func:`simulate_batch` runs many parameter sets of technique 1, parallel over
cores (``threads``): one serial numba call per thread on a range of the sets, with the GIL
released.  :func:`sweep` splits a list of
parameter sets into chunks for any :class:`concurrent.futures.Executor`, or a
``dask.distributed`` client (its workers run the chunks); chunk results are
bit-identical to the in-process batch because every set runs the same serial
kernel on the same inputs.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

from hybridsim.effects import assemble
from hybridsim.errors import InputError, NumericalError
from hybridsim.kernels import layout
from hybridsim.kernels.batch import run_lock_batch
from hybridsim.model.config import RigConfig
from hybridsim.model.params import DamperParameters
from hybridsim.simulation import status as codes
from hybridsim.simulation.channels import motion_period_s, moving_average
from hybridsim.simulation.hysteresis import hysteretic_force
from hybridsim.simulation.threads import run_in_ranges
from hybridsim.simulation.job import (SAMPLE_TOLERANCE, check_unique_inverse, control_damping, prepare, schedule_of,
                                      skewed_times)


@dataclass(frozen=True)
class BatchResult:
    """Per-set summaries of a batch (arrays of shape ``(n_sets,)`` unless noted).

    Attributes
    ----------
    loop_area_J, dissipated_J, peak_force_N : ndarray
    status : ndarray of int
        Kernel status per set (0 success; see :mod:`hybridsim.simulation.status`).
    steps : ndarray of int
    nrmse : ndarray or None
        ``rms(F_model - F_target) / rms(F_target)`` when a target force was given.
    force : ndarray, shape (n_sets, n_samples), or None
        Force traces at ``t`` when asked for.
    t : ndarray
        Sample times, s.
    elapsed_s : float
        Wall time of the numba call(s).
    """

    loop_area_J: np.ndarray
    dissipated_J: np.ndarray
    peak_force_N: np.ndarray
    status: np.ndarray
    steps: np.ndarray
    nrmse: np.ndarray | None
    force: np.ndarray | None
    t: np.ndarray
    elapsed_s: float

    def messages(self):
        """Status message per set."""
        return [codes.MESSAGES[int(s)] for s in self.status]


def simulate_batch(dampers, motion, field=0.0, *, duration_s=None, t_start_s=0.0, dt_s=1e-5, sample_hz=1000.0,
                   sample_times_s=None, loop_window_s=None, x1_initial_m=0.0, traces=False, target_force_N=None,
                   threads=None, max_switches_per_step=8, extensions=None):
    """Technique 1 for many parameter sets, parallel over threads.

    Parameters
    ----------
    dampers : sequence of DamperParameters
        One per set; all share the motion, field schedule and sample times.
    traces : bool
        Return the force at the sample times for every set (what a fit's
        Jacobian columns need).
    target_force_N : ndarray, optional
        A measured force at the sample times: the batch returns each set's NRMSE against it.
    threads : int, optional
        Threads, each running a contiguous range of the sets (default: numba's thread count,
        ``NUMBA_NUM_THREADS``, all cores unless set).
    extensions : ndarray, shape (n_sets, layout.N_SLOTS), optional
        Extension slots per set (``Assembly.slots`` of :func:`hybridsim.effects.assemble`); zeros by default.

    Other parameters are those of :func:`hybridsim.simulate`.
    """

    dampers = list(dampers)
    if not dampers:
        raise InputError("a batch needs at least one parameter set", key="sets")
    jobs = [prepare(d, motion, field, duration_s=duration_s, t_start_s=t_start_s, dt_s=dt_s, sample_hz=sample_hz,
                    sample_times_s=sample_times_s, loop_window_s=loop_window_s, x1_initial_m=x1_initial_m, method="lock")
            if i == 0 else None for i, d in enumerate(dampers)]
    job = jobs[0]
    # the stop list depends only on times; each set's yield forces come from its own yield law
    for damper in dampers[1:]:
        _check_damper_like(job, damper)
    n_sets = len(dampers)
    n_samples = job.sample_times.size
    stop_yield_force = np.ascontiguousarray(np.vstack([np.asarray(d.yield_force(job.stop_control), dtype=float) for d in dampers]))
    yield_initial = np.array([float(d.yield_force(job.control_initial)) for d in dampers])
    dampings = [control_damping(d, job.stop_control, job.control_initial) for d in dampers]
    stop_damping = np.ascontiguousarray(np.vstack([stops for stops, _ in dampings]))
    damping_initial = np.array([initial for _, initial in dampings])
    column = lambda name: np.array([float(getattr(d, name)) for d in dampers])  # noqa: E731
    motion_code, params, tt, xx, vv, aa = job.motion.kernel_arguments()
    force_out = np.zeros((n_sets, n_samples if traces else 0))
    if target_force_N is not None:
        target = np.ascontiguousarray(target_force_N, dtype=np.float64)
        if target.shape != (n_samples,):
            raise InputError(f"target force must have one value per sample ({n_samples}), got {target.shape}", key="target_force_N")
    else:
        target = np.zeros(0)
    squared = np.zeros(n_sets)
    summaries = np.zeros((n_sets, layout.N_SUMMARY))
    status = np.zeros(n_sets, dtype=np.int64)
    steps = np.zeros(n_sets, dtype=np.int64)
    if extensions is None:
        extensions = np.zeros((n_sets, layout.N_SLOTS))
    extensions = np.ascontiguousarray(extensions, dtype=np.float64)
    if extensions.shape != (n_sets, layout.N_SLOTS):
        raise InputError(f"extensions must have shape ({n_sets}, {layout.N_SLOTS}), got {extensions.shape}", key="extensions")
    arguments = (job.t_start, job.dt, motion_code, params, tt, xx, vv, aa, job.stop_t, job.stop_code,
                 stop_yield_force, stop_damping, yield_initial, damping_initial, column("stiffness_N_m"),
                 column("mass_kg"), column("hedstrom_loss"), column("hedstrom_transition_speed_m_s"),
                 job.x1_initial, int(max_switches_per_step), n_samples, extensions,
                 force_out, target, squared, summaries, status, steps)
    started = time.perf_counter()
    run_in_ranges(run_lock_batch, n_sets, arguments, threads=threads)
    elapsed = time.perf_counter() - started
    nrmse = None
    if target.size:
        nrmse = np.sqrt(squared / n_samples) / np.sqrt(np.mean(target**2))
    return BatchResult(
        loop_area_J=summaries[:, layout.SUM_WORK_END] - summaries[:, layout.SUM_WORK_START],
        dissipated_J=summaries[:, layout.SUM_DISSIPATION_END] - summaries[:, layout.SUM_DISSIPATION_START],
        peak_force_N=summaries[:, layout.SUM_PEAK_FORCE].copy(),
        status=status,
        steps=steps,
        nrmse=nrmse,
        force=force_out if traces else None,
        t=job.sample_times,
        elapsed_s=elapsed,
    )


def forces_at_sample_times(models, motion, schedule, *, sample_times_s, dt_s, x1_initial_m=0.0, threads=None,
                           context=None, period_s=None):
    """Force traces of many models at a recording's sample times (technique 1, parallel batch).

    Parameters
    ----------
    models : sequence
        :class:`DamperParameters`, or ``(damper, effects)`` pairs with
        ``effects = {name: {parameter: value}}`` (:mod:`hybridsim.effects`).
    motion : SampledMotion or SineMotion
    schedule : FieldSchedule
    sample_times_s : ndarray, shape (n,)
        Where the forces are wanted, s; the simulation runs from the first to the last.
    dt_s : float
        Fixed step, s (a model with a fluid mass behind a compliant joint cuts it into sub-steps:
        :meth:`hybridsim.effects.Assembly.fit_step_s`).
    x1_initial_m : float
        Damper displacement at the first sample, m.
    context : EffectContext, optional
    period_s : float, optional
        The motion's period, s, for a recorder filter whose window is in periods
        (default :func:`hybridsim.simulation.channels.motion_period_s` of ``motion``).

    Returns
    -------
    ndarray, shape (len(models), n)
        Force, N, as the recorder writes it (a model's channel delay and filter applied).
        Models with the same channel delay share one parallel call.

    Raises
    ------
    NumericalError
        A model's kernel returned a non-zero status (its message names it).
    """
    sample_times = np.asarray(sample_times_s, dtype=float)
    assemblies = []
    for model in models:
        damper, active = (model, None) if isinstance(model, DamperParameters) else model
        assemblies.append(assemble(active or {}, damper, context))
    forces = np.empty((len(assemblies), sample_times.size))
    t0, t1 = sample_times[0], sample_times[-1]
    # a fluid mass behind a compliant joint rings faster than a recording's step may follow: its model steps finer
    steps = [a.fit_step_s(dt_s) for a in assemblies]
    for delay, step in sorted({(a.channel_delay_s, s) for a, s in zip(assemblies, steps)}):
        rows = [i for i, a in enumerate(assemblies) if a.channel_delay_s == delay and steps[i] == step]
        times, index = skewed_times(sample_times, delay, t0, t1, SAMPLE_TOLERANCE * dt_s) if delay else (sample_times, None)
        result = simulate_batch(
            [assemblies[i].damper for i in rows], motion, schedule, duration_s=t1 - t0, t_start_s=t0, dt_s=step,
            sample_times_s=times, x1_initial_m=x1_initial_m, traces=True, threads=threads,
            extensions=np.vstack([assemblies[i].slots for i in rows]),
        )
        if np.any(result.status != 0):
            bad = int(np.flatnonzero(result.status != 0)[0])
            raise NumericalError(result.messages()[bad], status=int(result.status[bad]), time_s=float("nan"))
        forces[rows] = result.force if index is None else result.force[:, index]
    for i, assembly in enumerate(assemblies):
        if assembly.hysteresis:
            # the force channel's own times: a delayed channel sees the element at t - delay as well
            times = np.clip(sample_times - assembly.channel_delay_s, t0, t1)
            forces[i] += hysteretic_force(assembly.damper, motion, schedule, times, assembly.hysteresis)
        if assembly.channel_filter_periods > 0.0:
            period = motion_period_s(motion) if period_s is None else period_s
            forces[i] = moving_average(sample_times, forces[i], assembly.channel_filter_periods * period)
    return forces


def _check_damper_like(job, damper):
    """The per-set checks of :func:`prepare` that depend on the parameters."""
    if not isinstance(damper, DamperParameters):
        raise TypeError(f"batch sets must be DamperParameters, got {type(damper).__name__}")
    if np.any(np.abs(job.schedule.values) > damper.control_max):
        raise InputError("a set's rated control range excludes the field schedule", key="control_max")
    for name in ("damping_N_s_m", "stiffness_N_m"):
        value = getattr(damper, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be > 0 in every set, got {value}", key=name)
    check_unique_inverse(damper, job.schedule.max_abs_value)


# --- sweeps ---------------------------------------------------------------------------------------


def apply_overrides(config: RigConfig, overrides):
    """A config with dotted keys (``fluid.viscosity_Pa_s``, ``lumped.stiffness_N_m``) replaced.

    Raises
    ------
    InputError
        For a key the config's form does not have.
    """
    from hybridsim.model.config import config_schema

    schema = config_schema(config.form)
    changes = {}
    for dotted, value in overrides.items():
        section, _, key = dotted.partition(".")
        if section not in schema or key not in schema[section] or key == "control_unit":
            raise InputError(f"not a numeric key of a {config.form} config", key=dotted)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"must be a finite number, got {value!r}", key=dotted)
        changes[key] = float(value)
    if config.form == "full":
        return replace(config, geometry=config.geometry.replace(**changes))
    return replace(config, lumped=config.lumped.replace(**changes))


def parameter_grid(ranges):
    """Cartesian product of ``{key: [values]}`` as a list of ``{key: value}`` dicts."""
    keys = list(ranges)
    return [dict(zip(keys, values)) for values in itertools.product(*(ranges[k] for k in keys))]


def _run_chunk(dampers, motion, field, options):
    result = simulate_batch(dampers, motion, field, **options)
    return result.loop_area_J, result.dissipated_J, result.peak_force_N, result.status, result.steps, result.force, result.elapsed_s


def sweep(config, motion, field, sets, *, executor=None, chunk_size=None, progress=False, **options):
    """Run parameter sets (dicts of dotted config keys) and return a :class:`BatchResult`.

    Parameters
    ----------
    config : RigConfig
        The base config; each set overrides some of its keys.
    sets : sequence of dict
        e.g. ``[{"fluid.viscosity_Pa_s": 0.1}, {"fluid.viscosity_Pa_s": 0.2}]``.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the chunks run; ``None`` runs one in-process batch.
    chunk_size : int, optional
        Sets per chunk (default: split into about 4 chunks per executor worker).
    progress : bool
        Print ``sweep: k/n sets`` to stderr as chunks finish.
    options
        Passed to :func:`simulate_batch` (``duration_s``, ``dt_s``, ``traces`` ...).
    """
    control_peak = schedule_of(field).max_abs_value
    dampers = []
    for index, overrides in enumerate(sets):
        damper = apply_overrides(config, overrides).damper()
        try:  # here, not in a worker, so the error can name the set
            check_unique_inverse(damper, control_peak)
        except InputError as error:
            key = next((k for k in overrides if k.split(".")[-1] in ("dyn_hedstrom_loss", "dyn_hedstrom_re")), error.key)
            raise InputError(f"set {index} {dict(overrides)}: {error.reason}", key=key) from None
        dampers.append(damper)
    if executor is None:
        return simulate_batch(dampers, motion, field, **options)
    if hasattr(executor, "get_executor"):  # a dask.distributed Client
        executor = executor.get_executor()
    if chunk_size is None:
        chunk_size = max(1, math.ceil(len(dampers) / 8))
    chunks = [dampers[i:i + chunk_size] for i in range(0, len(dampers), chunk_size)]
    futures = [executor.submit(_run_chunk, chunk, motion, field, options) for chunk in chunks]
    results = []
    done = 0
    for future, chunk in zip(futures, chunks):
        results.append(future.result())
        done += len(chunk)
        if progress:
            print(f"\rsweep: {done}/{len(dampers)} sets", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    loop, dissipated, peak, status, steps, force, elapsed = zip(*results)
    t = prepare(dampers[0], motion, field, **{k: v for k, v in options.items()
                                             if k in ("duration_s", "t_start_s", "dt_s", "sample_hz", "sample_times_s",
                                                      "loop_window_s", "x1_initial_m")}).sample_times
    return BatchResult(
        loop_area_J=np.concatenate(loop),
        dissipated_J=np.concatenate(dissipated),
        peak_force_N=np.concatenate(peak),
        status=np.concatenate(status),
        steps=np.concatenate(steps),
        nrmse=None,
        force=np.vstack(force) if force[0] is not None else None,
        t=t,
        elapsed_s=float(sum(elapsed)),
    )
