"""Python API of the two techniques (and the SciPy reference): validate, run the method's kernel, wrap.

>>> from hybridsim import simulate, SineMotion, FieldSchedule, nominal_config
>>> result = simulate(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0),
...                   method="lock", duration_s=1.0, dt_s=1e-5)
>>> result.loop_area_J  # doctest: +SKIP

``method`` names a runner of :data:`METHODS`: ``"lock"`` (technique 1, lock-logic
hybrid integrator), ``"inverse"`` (technique 2, inverse damper function with
RK4), or ``"reference"`` (SciPy ``solve_ivp`` at tight tolerance with events).
Inputs are validated by :func:`hybridsim.simulation.job.prepare`; results are
:class:`hybridsim.simulation.result.SimulationResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from hybridsim.effects import JOINT_STEP_LIMIT, JOINT_STEP_RATE, assemble, get
from hybridsim.errors import InputError, NumericalError
from hybridsim.kernels import inverse as inverse_kernel
from hybridsim.kernels import layout
from hybridsim.kernels.lock import loop_for, run_hooked_loop, run_seed_loop
from hybridsim.model.inputs import SineMotion
from hybridsim.simulation import status as codes
from hybridsim.simulation.channels import motion_period_s, moving_average
from hybridsim.simulation.hysteresis import displacement_at, hysteretic_force
from hybridsim.simulation.job import (  # noqa: F401  (prepare and skewed_times: the public names callers use here)
    METHOD_NAMES,
    SAMPLE_TOLERANCE,
    check_unique_inverse,
    damper_of,
    prepare,
    schedule_of,
    skewed_times,
)
from hybridsim.simulation.lookup import build_inverse_table
from hybridsim.simulation.reference import run_reference
from hybridsim.simulation.result import Comparison, Event, SimulationResult, wrap  # noqa: F401

_SEED_SLOTS = np.zeros(layout.N_SLOTS)
_DUMMY_TABLE = np.zeros((2, 2))
_WARM = set()  # kernels this process has already loaded


def _event_capacity(job):
    cycles = (job.t_end - job.t_start) / (job.motion.period_s or 0.05)
    switches = job.schedule.times_s.size
    return int(64 + 8 * cycles + 4 * switches)


def _default_table(job):
    damper = job.damper
    control_max = max(float(np.max(np.abs(job.schedule.values))), 0.25)
    if isinstance(job.motion, SineMotion):
        speed = job.motion.amplitude_m * 2 * math.pi * job.motion.frequency_Hz
    else:
        speed = float(np.max(np.abs(job.motion.v_m_s)))
    force_max = 1.25 * (damper.damping_N_s_m * speed + 1.5 * float(damper.yield_force(control_max))) + 1.0
    return build_inverse_table(damper, control_max=control_max, force_max_N=force_max)


def _run_kernel(job, compiled, tail):
    """Call a technique's kernel on a job: (status, events, n_steps, t_reached, out, summary, elapsed_s).

    ``tail`` holds the kernel's arguments between the stop list and the output arrays.
    """
    head = (job.t_start, job.dt, *job.motion.kernel_arguments())
    out = np.empty((job.sample_times.size, layout.N_OUT))
    summary = np.zeros(layout.N_SUMMARY)
    if compiled not in _WARM:
        # one call on a single stop loads (or compiles) the kernel, so elapsed_s below is the kernel's own time
        compiled(*head, job.stop_t[:1] * 0.0 + job.t_start, job.stop_code[:1] * 0, *tail, out,
                 np.zeros((1, layout.N_EVENT)), summary)
        summary[:] = 0.0
        _WARM.add(compiled)
    capacity = _event_capacity(job)
    while True:
        events = np.empty((capacity, layout.N_EVENT))
        started = time.perf_counter()
        status, n_events, n_steps, t_reached = compiled(*head, job.stop_t, job.stop_code, *tail, out, events, summary)
        elapsed = time.perf_counter() - started
        if n_events <= capacity:
            break
        capacity = n_events + 16
        summary[:] = 0.0
    return status, events[:n_events], n_steps, t_reached, out, summary, elapsed


def _result(job, method, kernel_run, *, check, newton, warnings, samples=None):
    """Check a kernel's status and wrap its outputs (``samples`` replaces its ``out``)."""
    status, events, n_steps, t_reached, out, summary, elapsed = kernel_run
    message = codes.MESSAGES[status]
    if status != codes.SUCCESS:
        message = f"{message} (at t = {t_reached:.9g} s, dt = {job.dt:g} s)"
        if check:
            raise NumericalError(message, status=status, time_s=t_reached)
    return wrap(job, method, out if samples is None else samples, events, status, message,
                float(summary[layout.SUM_WORK_END] - summary[layout.SUM_WORK_START]),
                float(summary[layout.SUM_DISSIPATION_END] - summary[layout.SUM_DISSIPATION_START]),
                n_steps, elapsed, float(summary[layout.SUM_PEAK_FORCE]), newton, warnings)


def _lock_run(job, *, max_switches_per_step, locate_events, slots, kernel=None):
    """Technique 1's kernel run: ``kernel`` (a half of the loop), or the half the slots need (``loop_for``)."""
    damper = job.damper
    slots = _SEED_SLOTS if slots is None else slots
    if kernel is None:
        kernel = loop_for(slots)
    tail = (job.stop_yield_force, job.stop_damping, job.yield_force_initial, job.damping_initial, damper.stiffness_N_m,
            damper.mass_kg,
            damper.hedstrom_loss, damper.hedstrom_transition_speed_m_s, job.x1_initial, int(max_switches_per_step),
            1 if locate_events else 0, slots)
    run = _run_kernel(job, kernel, tail)
    n_steps, summary = run[2], run[5]
    newton = float(summary[layout.SUM_NEWTON_ITERATIONS]) / n_steps if n_steps else 0.0
    return run, newton


#: The lock kernel's two halves, by name (:func:`compile_lock_half`).
LOCK_HALVES = {"seed": run_seed_loop, "hooks": run_hooked_loop}


def compile_lock_half(model, motion, field, *, half):
    """Compile (or load from the cache) one half of the lock kernel's step loop; return its status.

    ``half`` is ``"seed"`` (the seed model's loop) or ``"hooks"`` (the hooks'):
    technique 1 calls one or the other
    (:func:`~hybridsim.kernels.lock.run_seed_loop`,
    :func:`~hybridsim.kernels.lock.run_hooked_loop`, as
    :func:`~hybridsim.kernels.lock.loop_for` chooses).  One millisecond of
    ``motion`` is run, at technique 1's default step, with no effect (the
    hooks' half then runs the seed model on its general branches).  For
    :mod:`hybridsim.app.warm`.
    """
    if half not in LOCK_HALVES:
        raise InputError(f"unknown half {half!r} (known: {', '.join(LOCK_HALVES)})", key="half")
    job = prepare(model, motion, field, method="lock", duration_s=1e-3, dt_s=1e-5)
    run, _ = _lock_run(job, max_switches_per_step=8, locate_events=True, slots=None, kernel=LOCK_HALVES[half])
    return run[0]


def _run_lock(job, *, check, max_switches_per_step, locate_events, slots, **_):
    """Technique 1 (with the effects' slots, if any)."""
    run, newton = _lock_run(job, max_switches_per_step=max_switches_per_step, locate_events=locate_events, slots=slots)
    return _result(job, "lock", run, check=check, newton=newton, warnings=job.warnings)


def _inverse_route(job, inverse, table):
    """(inverse code, table) of technique 2's chi^-1 route."""
    if inverse == "table":
        if table is None:
            table = _default_table(job)
        if job.schedule.max_abs_value > table.control_max + 1e-12:
            raise InputError(f"the lookup table covers controls up to {table.control_max}", key="table")
        return inverse_kernel.INVERSE_TABLE, table
    if inverse != "exact":
        raise InputError(f"unknown inverse route {inverse!r} (known: exact, table)", key="inverse")
    return (inverse_kernel.INVERSE_NEWTON if job.damper.hedstrom_loss > 0.0 else inverse_kernel.INVERSE_EXACT), table


def _run_inverse(job, *, check, inverse, table, **_):
    """Technique 2."""
    damper = job.damper
    inverse_code, table = _inverse_route(job, inverse, table)
    table_array = table.velocities_m_s if table is not None else _DUMMY_TABLE
    control_step = table.control_step if table is not None else 1.0
    force_step = table.force_step_N if table is not None else 1.0
    tail = (job.stop_yield_force, job.stop_control, job.yield_force_initial, job.control_initial,
            damper.damping_N_s_m, damper.stiffness_N_m, damper.mass_kg,
            damper.hedstrom_loss, damper.hedstrom_transition_speed_m_s,
            inverse_code, control_step, force_step, table_array, job.x1_initial)
    run = _run_kernel(job, inverse_kernel.run_inverse, tail)
    warnings = job.warnings
    extrapolations = int(run[5][layout.SUM_TABLE_EXTRAPOLATIONS])
    if extrapolations:
        warnings = warnings + (f"the lookup table was extrapolated beyond its last force {extrapolations} times",)
    return _result(job, "inverse", run, check=check, newton=float("nan"), warnings=warnings)


def _run_reference(job, *, reference_rtol, **_):
    """The SciPy yardstick."""
    return run_reference(job, rtol=reference_rtol)


#: method name -> runner(job, **options) -> SimulationResult
METHODS = {"lock": _run_lock, "inverse": _run_inverse, "reference": _run_reference}
assert tuple(METHODS) == METHOD_NAMES


def _assembly(effects, model, method, effect_context):
    """The effects' Assembly on the model's damper (technique 1 only), or None without effects."""
    if not effects:
        return None
    if method != "lock":
        raise InputError("the candidate physics are built into technique 1 only (method 'lock')", key="method")
    for name, values in effects.items():
        try:
            effect = get(name)
        except KeyError as error:
            raise InputError(str(error.args[0]), key="effects") from None
        effect.check_values(values)
    return assemble(effects, damper_of(model), effect_context)


def simulate(model, motion, field=0.0, *, method="lock", duration_s=None, t_start_s=0.0, dt_s=1e-5,
             sample_hz=1000.0, sample_times_s=None, loop_window_s=None, x1_initial_m=0.0,
             inverse="exact", table=None, max_switches_per_step=8, locate_events=True, check=True,
             reference_rtol=1e-11, effects=None, effect_context=None, channel_period_s=None):
    """Simulate the seed's spring-mass-damper model under a prescribed motion.

    Parameters
    ----------
    model : RigConfig or DamperParameters
    motion : SineMotion or SampledMotion
    field : float or FieldSchedule
        Control input: kV/mm for ER, or the lumped config's unit.
    method : {"lock", "inverse", "reference"}
        Technique 1, technique 2, or the SciPy yardstick.
    duration_s, t_start_s : float
        Simulated interval, s (``duration_s`` defaults to a recording's length).
    dt_s : float
        Fixed step, s (ignored by ``"reference"``).
    sample_hz : float
        Output rate, Hz; or give ``sample_times_s`` explicitly.
    loop_window_s : (float, float), optional
        Interval of the loop area; default the last complete motion cycle.
    x1_initial_m : float
        Initial damper displacement, m (the piston starts from ``motion`` at ``t_start_s``).
    inverse : {"exact", "table"}
        chi^-1 route of technique 2.
    table : InverseTable, optional
        Lookup table for ``inverse="table"`` (built from the forward function if omitted).
    max_switches_per_step : int
        Mode changes one step may contain before chattering is reported.
    locate_events : bool
        Technique 1 only: False switches modes at step ends instead of locating
        events inside the step (first-order event times; for studies only).
    check : bool
        Raise :class:`NumericalError` on a non-zero status (else return it in ``status``).
    reference_rtol : float
        Relative tolerance of the SciPy reference.
    effects : dict, optional
        Candidate physics to switch on, ``{name: {parameter: value}}`` (see
        :mod:`hybridsim.effects`); technique 1 only.  Missing parameters take
        their start values.
    effect_context : EffectContext, optional
        Rig constants some effects need (area, column volume); nominal rig by default.
    channel_period_s : float, optional
        The period a recorder filter's window is counted in, s (default: the
        motion's own, :func:`hybridsim.simulation.channels.motion_period_s`).
        A fit passes its recording's period, so that a simulation of the fitted
        model filters as the fit did, also on a stretch too short to have a period.

    Returns
    -------
    SimulationResult
    """
    if channel_period_s is not None:
        channel_period_s = _positive_period(channel_period_s)
    assembly = _assembly(effects, model, method, effect_context)
    slots = None
    if assembly is not None:
        model, slots = assembly.damper, assembly.slots
    options = dict(duration_s=duration_s, t_start_s=t_start_s, dt_s=dt_s, sample_hz=sample_hz,
                   sample_times_s=sample_times_s, loop_window_s=loop_window_s, x1_initial_m=x1_initial_m)
    run_options = dict(check=check, max_switches_per_step=max_switches_per_step, locate_events=locate_events,
                       slots=slots, inverse=inverse, table=table, reference_rtol=reference_rtol)
    if assembly is not None and assembly.channel_delay_s != 0.0:
        result = _simulate_skewed(model, motion, field, assembly.channel_delay_s, options, run_options)
    else:
        job = prepare(model, motion, field, method=method, **options)
        result = METHODS[method](job, **run_options)
    if assembly is not None and assembly.hysteresis:
        result = _with_hysteresis(result, motion, assembly)
    if assembly is not None and assembly.channel_filter_periods > 0.0:
        period = motion_period_s(motion) if channel_period_s is None else channel_period_s
        result = _recorded_channels(result, assembly.channel_filter_periods * period)
    if assembly is not None:
        result = _with_joint_step_warning(result, assembly, dt_s)
    return result


def _with_hysteresis(result, motion, assembly):
    """``result`` with the motion route's pre-yield hysteresis force added to its force channel.

    The element is damper physics, so its work ``integral F_h dx`` joins the running work (trapezoids
    between the samples) and the loop area (trapezoids on the step grid over the loop window);
    ``peak_force_N`` becomes the largest ``|F|`` over the samples, since the kernel's step-resolution
    peak did not see the element.
    """
    samples = result.samples.copy()
    t = samples[:, layout.OUT_T]
    times = np.clip(t - assembly.channel_delay_s, t[0], t[-1])
    samples[:, layout.OUT_FORCE] += hysteretic_force(assembly.damper, motion, result.schedule, times,
                                                     assembly.hysteresis)
    # the work at the true times (a skewed channel delays the record, not the damper)
    element = hysteretic_force(assembly.damper, motion, result.schedule, t, assembly.hysteresis)
    pieces = 0.5 * (element[1:] + element[:-1]) * np.diff(samples[:, layout.OUT_X])
    samples[:, layout.OUT_WORK] += np.concatenate([[0.0], np.cumsum(pieces)])
    start, end = result.loop_window_s
    grid = np.union1d(np.arange(t[0], end, result.dt_s), [start, end])
    force = hysteretic_force(assembly.damper, motion, result.schedule, grid, assembly.hysteresis)
    inside = (grid >= start) & (grid <= end)
    loop = float(np.sum(0.5 * (force[inside][1:] + force[inside][:-1]) * np.diff(displacement_at(motion, grid[inside]))))
    return replace(result, samples=samples, loop_area_J=result.loop_area_J + loop,
                   peak_force_N=float(np.max(np.abs(samples[:, layout.OUT_FORCE]))))


def _with_joint_step_warning(result, assembly, dt_s):
    """``result`` with a warning where the step is too coarse for a fluid mass behind a joint to ring on.

    Past :data:`JOINT_STEP_LIMIT` rad per step the kernel damps the ringing it cannot follow (stable,
    the quasi-static force kept); the ringing itself is then not in the result, and the user is told.
    """
    rate = assembly.joint_ring_rate_rad_s
    if not rate * float(dt_s) > JOINT_STEP_LIMIT:
        return result
    warning = (f"the fluid mass behind the joint rings at {rate / (2.0 * math.pi):.4g} Hz, {rate * float(dt_s):.3g} rad "
               f"per step of {float(dt_s):.4g} s: its ringing is damped, not followed (a step of at most "
               f"{JOINT_STEP_LIMIT / rate:.3g} s follows it, {JOINT_STEP_RATE / rate:.3g} s to about 0.1 % of the peak force)")
    return replace(result, warnings=tuple(result.warnings) + (warning,))


def _positive_period(period_s):
    period = float(period_s)
    if not (math.isfinite(period) and period > 0.0):
        raise InputError(f"must be a finite period > 0 s, got {period_s!r}", key="channel_period_s")
    return period


def _recorded_channels(result, window_s):
    """``result`` with its recorded channels (displacement and force) through the recorder's moving average."""
    samples = result.samples.copy()
    for channel in (layout.OUT_X, layout.OUT_FORCE):
        samples[:, channel] = moving_average(samples[:, layout.OUT_T], samples[:, channel], window_s)
    return replace(result, samples=samples)


def _simulate_skewed(model, motion, field, delay, options, run_options):
    """The force channel delayed by ``delay`` s: the model sampled at ``t - delay`` too (channel_skew)."""
    requested = prepare(model, motion, field, method="lock", **{**options, "loop_window_s": None, "x1_initial_m": 0.0})
    n = requested.sample_times.size
    # one run at the requested times and at their shifted copies, merged where the kernel would merge them
    both = np.concatenate([requested.sample_times, requested.sample_times - delay])
    times, index = skewed_times(both, 0.0, requested.t_start, requested.t_end, SAMPLE_TOLERANCE * requested.dt)
    job = prepare(model, motion, field, method="lock", **{**options, "sample_times_s": times})
    run, newton = _lock_run(job, max_switches_per_step=run_options["max_switches_per_step"],
                            locate_events=run_options["locate_events"], slots=run_options["slots"])
    out = run[4]
    samples = out[index[:n]].copy()
    samples[:, layout.OUT_FORCE] = out[index[n:], layout.OUT_FORCE]  # only the force channel is delayed
    job.sample_times = requested.sample_times
    return _result(job, "lock", run, check=run_options["check"], newton=newton, warnings=job.warnings, samples=samples)


def compare(model, motion, field=0.0, *, with_reference=True, **options):
    """Run technique 1, technique 2 and (optionally) the reference on the same inputs."""
    options.pop("method", None)
    lock = simulate(model, motion, field, method="lock", **options)
    inverse = simulate(model, motion, field, method="inverse", **options)
    reference = simulate(model, motion, field, method="reference", **options) if with_reference else None
    return Comparison(lock=lock, inverse=inverse, reference=reference)
