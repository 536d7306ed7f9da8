"""Python API of the two techniques (and the SciPy reference): validate, convert, run, wrap.

>>> from hybridsim import simulate, SineMotion, FieldSchedule, nominal_config
>>> result = simulate(nominal_config(), SineMotion(8e-3, 2.0), FieldSchedule.constant(2.0),
...                   method="lock", duration_s=1.0, dt_s=1e-5)
>>> result.loop_area_J  # doctest: +SKIP

``method``: ``"lock"`` (technique 1, lock-logic hybrid integrator),
``"inverse"`` (technique 2, inverse damper function with RK4), or
``"reference"`` (SciPy ``solve_ivp`` at tight tolerance with events).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from hybridsim.kernels import inverse as inverse_kernel
from hybridsim.kernels import lock as lock_kernel
from hybridsim.simulation import status as codes
from hybridsim.model.config import RigConfig
from hybridsim.errors import InputError, NumericalError
from hybridsim.kernels.extended import run_extended
from hybridsim.kernels.motion import merge_stops
from hybridsim.model.inputs import FieldSchedule, SampledMotion, SineMotion
from hybridsim.simulation.lookup import InverseTable, build_inverse_table
from hybridsim.model.params import DamperParameters

METHODS = ("lock", "inverse", "reference")

#: RK4's stability boundary on the negative real axis is |h lambda| = 2.785; the
#: fastest rate of technique 2's ODE is k / c (far from yield).  We refuse beyond 2.5.
RK4_STABILITY_LIMIT = 2.5
#: Fewest steps per motion period a fixed-step method may take.
MIN_STEPS_PER_PERIOD = 50


class Event(NamedTuple):
    """One mode change: time (s), from-mode, to-mode (-1, 0, 1), its cause, and ``x1`` (m) there."""

    t_s: float
    from_mode: int
    to_mode: int
    cause: str
    x1_m: float = float("nan")

    def to_json(self):
        return {
            "t_s": self.t_s,
            "from": codes.MODE_NAMES[self.from_mode],
            "to": codes.MODE_NAMES[self.to_mode],
            "cause": self.cause,
        }


def _column(index, doc):
    def get(self):
        return self.samples[:, index]

    return property(get, doc=doc)


@dataclass(frozen=True)
class SimulationResult:
    """Outputs of one simulation, sampled at the requested times only.

    The sampled channels are views of one block, ``samples[n, N_OUT]``:

    Attributes
    ----------
    t, x, v, a : ndarray, shape (n,)
        Sample times (s), piston displacement (m), velocity (m/s), acceleration (m/s^2).
    x1, x1_velocity : ndarray
        Damper displacement (m) and velocity (m/s).
    force : ndarray
        Piston force ``kappa(x - x1) + m x''``, N.
    field, yield_force : ndarray
        Control input (kV/mm, or A/V for lumped MR dampers) and ``F_y`` (N).
    schedule : FieldSchedule
        The control input as given (``field`` is its value at the sample times).
    mode : ndarray of int
        -1 flow backward, 0 locked, 1 flow forward.
    work, dissipation : ndarray
        Running ``integral F dx`` and ``integral chi(x1') x1' dt`` from the start, J.
    events : list of Event
        Built on access from ``event_log`` (the kernel's ``[n, 5]`` array, or a list).
    status : int
        0 on success; see :mod:`hybridsim.simulation.status`.
    message : str
    loop_area_J, dissipated_J : float
        ``closed integral F dx`` and the damper's dissipation over ``loop_window_s``,
        accumulated inside the kernel at step resolution.
    loop_window_s : tuple of float
    dt_s : float
    steps : int
        Steps taken (fixed steps plus pieces cut by stops).
    elapsed_s : float
        Wall time inside the compiled kernel (compilation excluded).
    newton_per_step : float
        Mean Newton iterations per step (technique 1).
    peak_force_N : float
        Largest ``|F|`` over all steps.
    warnings : tuple of str
    """

    method: str
    samples: np.ndarray
    schedule: FieldSchedule
    event_log: object
    status: int
    message: str
    loop_area_J: float
    dissipated_J: float
    loop_window_s: tuple
    dt_s: float
    steps: int
    elapsed_s: float
    newton_per_step: float = float("nan")
    peak_force_N: float = float("nan")
    warnings: tuple = field(default_factory=tuple)

    t = _column(lock_kernel.OUT_T, "sample times, s")
    x = _column(lock_kernel.OUT_X, "piston displacement, m")
    v = _column(lock_kernel.OUT_V, "piston velocity, m/s")
    a = _column(lock_kernel.OUT_A, "piston acceleration, m/s^2")
    x1 = _column(lock_kernel.OUT_X1, "damper displacement, m")
    x1_velocity = _column(lock_kernel.OUT_V1, "damper velocity, m/s")
    force = _column(lock_kernel.OUT_FORCE, "piston force, N")
    yield_force = _column(lock_kernel.OUT_YIELD_FORCE, "yield force F_y, N")
    work = _column(lock_kernel.OUT_WORK, "running integral of F dx, J")
    dissipation = _column(lock_kernel.OUT_DISSIPATION, "running damper dissipation, J")

    @property
    def events(self):
        """Mode changes as a list of :class:`Event` (built from the kernel's log on access)."""
        log = self.event_log
        if isinstance(log, list):
            return log
        names = codes.CAUSE_NAMES
        return [Event(row[0], int(row[2]), int(row[3]), names[int(row[4])], row[1]) for row in log.tolist()]

    @property
    def field(self):
        """Control input at the sample times (kV/mm, or the lumped config's unit), from ``schedule``."""
        if self.schedule.values.size == 1:
            return np.full(self.samples.shape[0], self.schedule.values[0])
        return np.asarray(self.schedule.value_at(self.samples[:, lock_kernel.OUT_T]), dtype=float)

    @property
    def mode(self):
        """-1 flow backward, 0 locked, 1 flow forward, per sample."""
        return self.samples[:, lock_kernel.OUT_MODE].astype(np.int64)

    def summary(self):
        """The ``simulate --json`` mapping (DESIGN.md section 9)."""
        return {
            "method": self.method,
            "dt_s": self.dt_s,
            "steps": int(self.steps),
            "loop_area_J": self.loop_area_J,
            "peak_force_N": self.peak_force_N,
            "events": [event.to_json() for event in self.events],
            "elapsed_s": self.elapsed_s,
            "dissipated_J": self.dissipated_J,
            "loop_window_s": list(self.loop_window_s),
            "status": codes.MESSAGES.get(self.status, self.message) if self.status else "success",
            "newton_iterations_per_step": self.newton_per_step,
            "warnings": list(self.warnings),
        }

    def write_csv(self, path):
        """``t_s,x_m,F_N,E_kV_per_mm,x1_m,mode`` at the sample times (DESIGN.md section 9)."""
        table = np.column_stack([self.t, self.x, self.force, self.field, self.x1, self.mode])
        with open(path, "w", encoding="utf-8") as handle:
            handle.write("# hybridsim simulation\n")
            handle.write(f"# method: {self.method}\n# dt_s: {self.dt_s!r}\n")
            handle.write("t_s,x_m,F_N,E_kV_per_mm,x1_m,mode\n")
            for row in table:
                handle.write(f"{row[0]:.9g},{row[1]:.9e},{row[2]:.9e},{row[3]:.9g},{row[4]:.9e},{int(row[5])}\n")

    def plot(self, path=None, *, title=None):
        """Force/velocity, force/displacement and force/time (mode shaded); PNG if ``path``."""
        from hybridsim.plots import plot_simulation

        return plot_simulation(self, path=path, title=title)


def _damper_of(model):
    if isinstance(model, RigConfig):
        return model.damper()
    if isinstance(model, DamperParameters):
        return model
    raise TypeError(f"expected a RigConfig or DamperParameters, got {type(model).__name__}")


def _schedule_of(field_input):
    if isinstance(field_input, FieldSchedule):
        return field_input
    if isinstance(field_input, (int, float)):
        return FieldSchedule.constant(float(field_input))
    raise TypeError(f"field must be a number or a FieldSchedule, got {type(field_input).__name__}")


@dataclass(slots=True)
class _Job:
    """A validated simulation job in kernel units (internal)."""

    damper: DamperParameters
    motion: object
    schedule: FieldSchedule
    t_start: float
    t_end: float
    dt: float
    sample_times: np.ndarray
    window: tuple
    stop_t: np.ndarray
    stop_code: np.ndarray
    stop_yield_force: np.ndarray
    stop_control: np.ndarray
    yield_force_initial: float
    control_initial: float
    x1_initial: float
    warnings: tuple


def _check_unique_inverse(damper, control_peak):
    """Refuse a dynamic-Hedstrom valve whose force falls with speed somewhere up to ``control_peak``.

    The seed model is massless between the spring and the valve: ``v1 = chi^-1(F)`` needs chi
    strictly increasing.  A falling stretch gives two or three speeds for one force, and a solver
    would pick one by accident of its starting guess.
    """
    from hybridsim.model.valve import damper_function_is_increasing

    if damper.hedstrom_loss > 0.0 and not damper_function_is_increasing(damper, control_peak):
        raise InputError(
            f"the dynamic-Hedstrom loss {damper.hedstrom_loss:g} at transition speed "
            f"{damper.hedstrom_transition_speed_m_s:g} m/s makes the damper force fall with velocity at control "
            f"{control_peak:g} (c = {damper.damping_N_s_m:.4g} N s/m): the inverse damper function is not unique; "
            "lower the loss or raise the transition speed",
            key="hedstrom_loss",
        )


def prepare(model, motion, field_input, *, duration_s=None, t_start_s=0.0, dt_s=1e-5, sample_hz=1000.0,
            sample_times_s=None, loop_window_s=None, x1_initial_m=0.0, method="lock"):
    """Validate the inputs and build the stop list shared by all methods (internal)."""
    damper = _damper_of(model)
    schedule = _schedule_of(field_input)
    if not isinstance(motion, (SineMotion, SampledMotion)):
        raise TypeError(f"motion must be SineMotion or SampledMotion, got {type(motion).__name__}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r} (known: {', '.join(METHODS)})", key="method")
    t_start = float(t_start_s)
    if duration_s is None:
        if isinstance(motion, SampledMotion):
            duration_s = float(motion.t_s[-1] - t_start)
        else:
            raise InputError("duration_s is required for a sinusoidal motion", key="duration_s")
    duration = float(duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration must be > 0, got {duration}", key="duration_s")
    dt = float(dt_s)
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError(f"the step must be > 0, got {dt}", key="dt")
    t_end = t_start + duration
    if dt > duration:
        raise InputError(f"the step {dt} s is longer than the duration {duration} s", key="dt")
    if isinstance(motion, SampledMotion):
        if t_start < motion.t_s[0] - 1e-12 or t_end > motion.t_s[-1] + 1e-9:
            raise InputError(
                f"the recorded motion covers {motion.t_s[0]}..{motion.t_s[-1]} s, not {t_start}..{t_end} s", key="duration_s"
            )
    warnings = []
    period = motion.period_s
    if period is not None and dt > period / MIN_STEPS_PER_PERIOD:
        raise InputError(
            f"step too large: dt = {dt:g} s takes fewer than {MIN_STEPS_PER_PERIOD} steps per motion period "
            f"({period:g} s); use dt <= {period / MIN_STEPS_PER_PERIOD:g} s",
            key="dt",
        )
    stiffness_ratio = damper.stiffness_N_m * dt / damper.damping_N_s_m
    if method == "inverse" and stiffness_ratio > RK4_STABILITY_LIMIT:
        raise InputError(
            f"step too large for stability: technique 2 (explicit RK4) needs k dt / c <= {RK4_STABILITY_LIMIT} "
            f"(here {stiffness_ratio:.3g}); use dt <= {RK4_STABILITY_LIMIT * damper.damping_N_s_m / damper.stiffness_N_m:.3g} s "
            "or the implicit technique 1 (method 'lock')",
            key="dt",
        )
    if method == "lock" and stiffness_ratio > 2.0:
        warnings.append(
            f"k dt / c = {stiffness_ratio:.3g} > 2: the trapezoidal update stays stable but no longer damps the "
            "fluid-column relaxation monotonically; expect numerical ringing after events"
        )
    schedule.check(t_start, key="field")
    values = schedule.values
    if schedule.max_abs_value > damper.control_max:
        bad = values[np.argmax(np.abs(values))]
        unit = damper.control_unit.replace("_per_", "/")
        raise InputError(
            f"control {bad:g} {unit} is beyond the fluid's rated range (|u| <= {damper.control_max:g} {unit}); "
            "the yield law is not valid there (ER fluids break down electrically near 10 kV/mm)",
            key="field",
        )
    _check_unique_inverse(damper, schedule.max_abs_value)
    switch_times, switch_values = schedule.switches_within(t_start, t_end)
    if switch_times.size and schedule.min_interval_s < 4.0 * dt:
        gaps = np.diff(np.concatenate([[t_start], switch_times]))
        if gaps.min() < 4.0 * dt and gaps.min() > 0:
            raise InputError(
                f"field switches {gaps.min():g} s apart are shorter than 4 steps of {dt:g} s", key="dt"
            )

    if sample_times_s is None:
        if not (math.isfinite(sample_hz) and sample_hz > 0):
            raise InputError(f"sample rate must be > 0, got {sample_hz}", key="sample_hz")
        n = int(math.floor(duration * sample_hz + 1e-9)) + 1
        sample_times = t_start + np.arange(n, dtype=np.float64) / float(sample_hz)
    else:
        sample_times = np.ascontiguousarray(sample_times_s, dtype=np.float64)
        if sample_times.ndim != 1 or sample_times.size == 0 or (sample_times.size > 1 and np.any(np.diff(sample_times) <= 1e-9 * dt)):
            raise InputError(f"sample times must be a strictly increasing 1-D array, spaced more than {1e-9 * dt:.3g} s",
                             key="sample_times_s")
        if float(sample_times[0]) < t_start - 1e-12 or float(sample_times[-1]) > t_end + 1e-12:
            raise InputError("sample times must lie within the simulated interval", key="sample_times_s")

    if loop_window_s is None:
        if period is not None and duration >= period * (1 - 1e-12):
            window = (t_end - period, t_end)
        else:
            window = (t_start, t_end)
    else:
        window = (float(loop_window_s[0]), float(loop_window_s[1]))
        if not (t_start <= window[0] < window[1] <= t_end + 1e-12):
            raise InputError(f"loop window {window} must lie within {t_start}..{t_end} s", key="loop_window_s")

    # stops: samples, field switches, window ends, end time -- merged where they coincide
    stop_t, stop_code, stop_control, stop_yield_force = merge_stops(
        sample_times, switch_times, switch_values, window[0], window[1], t_end, 1e-9 * dt,
        damper.yield_force_coeff_N, damper.yield_exponent,
        lock_kernel.STOP_SAMPLE, lock_kernel.STOP_FIELD, lock_kernel.STOP_WINDOW_START, lock_kernel.STOP_WINDOW_END,
    )
    control_initial = float(schedule.value_at(t_start))
    return _Job(damper, motion, schedule, t_start, t_end, dt, sample_times, window, stop_t, stop_code, stop_yield_force,
                stop_control, damper.yield_force_coeff_N * abs(control_initial) ** damper.yield_exponent, control_initial,
                float(x1_initial_m), tuple(warnings))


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


def _kernel_and_arguments(job, method, *, max_switches_per_step, inverse, table, locate_events, ext):
    """The compiled kernel for ``method`` and its arguments before ``(stop_t, stop_code, out, events, summary)``.

    Returns (kernel, leading arguments, trailing scalar arguments or None).
    """
    damper = job.damper
    head = (job.t_start, job.dt, *job.motion.kernel_arguments())
    if method == "lock":
        tail = (job.stop_yield_force, job.yield_force_initial, damper.damping_N_s_m, damper.stiffness_N_m, damper.mass_kg,
                damper.hedstrom_loss, damper.hedstrom_transition_speed_m_s, job.x1_initial, int(max_switches_per_step),
                1 if locate_events else 0)
        if ext is not None:
            return run_extended, head, tail + (ext,)
        return lock_kernel.run_lock_logic, head, tail
    inverse_code = inverse_kernel.INVERSE_EXACT
    if inverse == "table":
        inverse_code = inverse_kernel.INVERSE_TABLE
        if table is None:
            table = _default_table(job)
        if job.schedule.max_abs_value > table.control_max + 1e-12:
            raise InputError(f"the lookup table covers controls up to {table.control_max}", key="table")
    elif inverse == "exact":
        if damper.hedstrom_loss > 0.0:
            inverse_code = inverse_kernel.INVERSE_NEWTON
    else:
        raise InputError(f"unknown inverse route {inverse!r} (known: exact, table)", key="inverse")
    table_array = table.velocities_m_s if table is not None else _DUMMY_TABLE
    control_step = table.control_step if table is not None else 1.0
    force_step = table.force_step_N if table is not None else 1.0
    tail = (job.stop_yield_force, job.stop_control, job.yield_force_initial, job.control_initial,
            damper.damping_N_s_m, damper.stiffness_N_m, damper.mass_kg,
            damper.hedstrom_loss, damper.hedstrom_transition_speed_m_s,
            inverse_code, control_step, force_step, table_array, job.x1_initial)
    return inverse_kernel.run_inverse, head, tail


_WARM = set()  # kernels this process has already loaded


def _run_kernel(job, method, *, max_switches_per_step, inverse, table, locate_events=True, ext=None):
    compiled, head, tail = _kernel_and_arguments(job, method, max_switches_per_step=max_switches_per_step, inverse=inverse,
                                                 table=table, locate_events=locate_events, ext=ext)
    out = np.empty((job.sample_times.size, lock_kernel.N_OUT))
    summary = np.zeros(lock_kernel.N_SUMMARY)
    if compiled not in _WARM:
        # one call on a single stop loads (or compiles) the kernel, so elapsed_s below is the kernel's own time
        compiled(*head, job.stop_t[:1] * 0.0 + job.t_start, job.stop_code[:1] * 0, *tail, out,
                 np.zeros((1, lock_kernel.N_EVENT)), summary)
        summary[:] = 0.0
        _WARM.add(compiled)
    capacity = _event_capacity(job)
    while True:
        events = np.empty((capacity, lock_kernel.N_EVENT))
        started = time.perf_counter()
        status, n_events, n_steps, t_reached = compiled(*head, job.stop_t, job.stop_code, *tail, out, events, summary)
        elapsed = time.perf_counter() - started
        if n_events <= capacity:
            break
        capacity = n_events + 16
        summary[:] = 0.0
    return status, events[:n_events], n_steps, t_reached, out, summary, elapsed


_DUMMY_TABLE = np.zeros((2, 2))


def simulate(model, motion, field=0.0, *, method="lock", duration_s=None, t_start_s=0.0, dt_s=1e-5,
             sample_hz=1000.0, sample_times_s=None, loop_window_s=None, x1_initial_m=0.0,
             inverse="exact", table=None, max_switches_per_step=8, locate_events=True, check=True,
             reference_rtol=1e-11, effects=None, effect_context=None):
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

    Returns
    -------
    SimulationResult
    """
    ext = None
    delay = 0.0
    if effects:
        if method != "lock":
            raise InputError("the candidate physics are built into technique 1 only (method 'lock')", key="method")
        from hybridsim.effects import extension_array

        for name in effects:
            from hybridsim.effects import get

            try:
                get(name)
            except KeyError as error:
                raise InputError(str(error.args[0]), key="effects") from None
        ext, model, delay = extension_array(effects, _damper_of(model), effect_context)
    if delay != 0.0:
        return _simulate_skewed(model, motion, field, delay, duration_s=duration_s, t_start_s=t_start_s, dt_s=dt_s,
                                sample_hz=sample_hz, sample_times_s=sample_times_s, loop_window_s=loop_window_s,
                                x1_initial_m=x1_initial_m, max_switches_per_step=max_switches_per_step,
                                locate_events=locate_events, check=check, ext=ext)
    job = prepare(model, motion, field, duration_s=duration_s, t_start_s=t_start_s, dt_s=dt_s, sample_hz=sample_hz,
                  sample_times_s=sample_times_s, loop_window_s=loop_window_s, x1_initial_m=x1_initial_m, method=method)
    if method == "reference":
        from hybridsim.simulation.reference import run_reference

        return run_reference(job, rtol=reference_rtol)
    status, events, n_steps, t_reached, out, summary, elapsed = _run_kernel(
        job, method, max_switches_per_step=max_switches_per_step, inverse=inverse, table=table,
        locate_events=locate_events, ext=ext,
    )
    message = codes.MESSAGES[status]
    warnings = job.warnings
    if method == "lock":
        iterations = float(summary[lock_kernel.SUM_NEWTON_ITERATIONS])
        newton = iterations / n_steps if n_steps else 0.0
    else:
        newton = float("nan")
        extrapolations = int(summary[inverse_kernel.SUM_TABLE_EXTRAPOLATIONS])
        if extrapolations:
            warnings = warnings + (f"the lookup table was extrapolated beyond its last force {extrapolations} times",)
    if status != codes.SUCCESS:
        message = f"{message} (at t = {t_reached:.9g} s, dt = {job.dt:g} s)"
        if check:
            raise NumericalError(message, status=status, time_s=t_reached)
    work_start, work_end, dissipation_start, dissipation_end, peak = summary[_SUMMARY_READ].tolist()
    return _wrap(job, method, out, events, status, message, work_end - work_start, dissipation_end - dissipation_start,
                 n_steps, elapsed, peak, newton, warnings)


_SUMMARY_READ = np.array([lock_kernel.SUM_WORK_START, lock_kernel.SUM_WORK_END, lock_kernel.SUM_DISSIPATION_START,
                          lock_kernel.SUM_DISSIPATION_END, lock_kernel.SUM_PEAK_FORCE])


def skewed_times(sample_times, delay, t_start, t_end):
    """Model times ``t - delay`` for a delayed force channel, held inside the simulated interval.

    Returns (unique model times, index of each sample's model time).
    """
    shifted = np.clip(np.asarray(sample_times, dtype=float) - delay, t_start, t_end)
    return np.unique(shifted, return_inverse=True)


def _simulate_skewed(model, motion, field, delay, *, sample_times_s, sample_hz, duration_s, t_start_s, dt_s,
                     loop_window_s, x1_initial_m, max_switches_per_step, locate_events, check, ext):
    """The force channel delayed by ``delay``: the model sampled at ``t - delay`` (channel_skew)."""
    requested = prepare(model, motion, field, duration_s=duration_s, t_start_s=t_start_s, sample_hz=sample_hz,
                        sample_times_s=sample_times_s, dt_s=dt_s, method="lock")
    # run at the requested times and at their shifted copies; only the force channel is delayed
    shifted = np.clip(requested.sample_times - delay, requested.t_start, requested.t_end)
    tolerance = 1e-9 * dt_s  # the kernel merges stops closer than this: snap such pairs together first
    times = np.union1d(requested.sample_times, shifted)
    times = times[np.concatenate([[True], np.diff(times) > tolerance])]
    job = prepare(model, motion, field, duration_s=duration_s, t_start_s=t_start_s, sample_times_s=times, dt_s=dt_s,
                  loop_window_s=loop_window_s, x1_initial_m=x1_initial_m, method="lock")
    status, events, n_steps, t_reached, out, summary, elapsed = _run_kernel(
        job, "lock", max_switches_per_step=max_switches_per_step, inverse="exact", table=None,
        locate_events=locate_events, ext=ext,
    )
    message = codes.MESSAGES[status]
    if status != codes.SUCCESS and check:
        raise NumericalError(f"{message} (at t = {t_reached:.9g} s, dt = {job.dt:g} s)", status=status, time_s=t_reached)
    samples = out[np.searchsorted(times, requested.sample_times - tolerance)].copy()
    samples[:, lock_kernel.OUT_FORCE] = out[np.searchsorted(times, shifted - tolerance), lock_kernel.OUT_FORCE]
    job.sample_times = requested.sample_times
    return _wrap(job, "lock", samples, events, status, message,
                 float(summary[lock_kernel.SUM_WORK_END] - summary[lock_kernel.SUM_WORK_START]),
                 float(summary[lock_kernel.SUM_DISSIPATION_END] - summary[lock_kernel.SUM_DISSIPATION_START]),
                 n_steps, elapsed, float(summary[lock_kernel.SUM_PEAK_FORCE]), float("nan"), list(job.warnings))


def _wrap(job, method, out, events, status, message, loop_area, dissipated, n_steps, elapsed, peak, newton, warnings):
    return SimulationResult(method, out, job.schedule, events, int(status), message, loop_area, dissipated,
                            job.window, job.dt, int(n_steps), float(elapsed), newton, peak, tuple(warnings))


@dataclass(frozen=True)
class Comparison:
    """Lock vs inverse (and the reference) on the same inputs."""

    lock: SimulationResult
    inverse: SimulationResult
    reference: SimulationResult | None

    @property
    def loop_area_rel_diff(self):
        return abs(self.lock.loop_area_J - self.inverse.loop_area_J) / abs(self.inverse.loop_area_J)

    @property
    def force_max_abs_diff_N(self):
        return float(np.max(np.abs(self.lock.force - self.inverse.force)))

    @property
    def force_rms_diff_N(self):
        return float(np.sqrt(np.mean((self.lock.force - self.inverse.force) ** 2)))

    def summary(self):
        """The ``compare --json`` mapping (DESIGN.md section 9)."""
        return {
            "lock": self.lock.summary(),
            "inverse": self.inverse.summary(),
            "reference": None if self.reference is None else self.reference.summary(),
            "loop_area_rel_diff": self.loop_area_rel_diff,
            "force_max_abs_diff_N": self.force_max_abs_diff_N,
            "force_rms_diff_N": self.force_rms_diff_N,
        }

    def plot(self, path=None):
        from hybridsim.plots import plot_comparison

        return plot_comparison(self, path=path)


def compare(model, motion, field=0.0, *, with_reference=True, **options):
    """Run technique 1, technique 2 and (optionally) the reference on the same inputs."""
    options.pop("method", None)
    lock = simulate(model, motion, field, method="lock", **options)
    inverse = simulate(model, motion, field, method="inverse", **options)
    reference = simulate(model, motion, field, method="reference", **options) if with_reference else None
    return Comparison(lock=lock, inverse=inverse, reference=reference)
