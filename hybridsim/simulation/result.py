"""What a simulation returns: :class:`SimulationResult` (with its :class:`Event` list) and :class:`Comparison`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hybridsim.kernels import layout
from hybridsim.model.inputs import FieldSchedule
from hybridsim.simulation import status as codes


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

    t = _column(layout.OUT_T, "sample times, s")
    x = _column(layout.OUT_X, "piston displacement, m")
    v = _column(layout.OUT_V, "piston velocity, m/s")
    a = _column(layout.OUT_A, "piston acceleration, m/s^2")
    x1 = _column(layout.OUT_X1, "damper displacement, m")
    x1_velocity = _column(layout.OUT_V1, "damper velocity, m/s")
    force = _column(layout.OUT_FORCE, "piston force, N")
    yield_force = _column(layout.OUT_YIELD_FORCE, "yield force F_y, N")
    work = _column(layout.OUT_WORK, "running integral of F dx, J")
    dissipation = _column(layout.OUT_DISSIPATION, "running damper dissipation, J")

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
        return np.asarray(self.schedule.value_at(self.samples[:, layout.OUT_T]), dtype=float)

    @property
    def mode(self):
        """-1 flow backward, 0 locked, 1 flow forward, per sample."""
        return self.samples[:, layout.OUT_MODE].astype(np.int64)

    def summary(self):
        """The ``simulate --json`` mapping (``docs/design.md``, CLI output)."""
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
        """``t_s,x_m,F_N,E_kV_per_mm,x1_m,mode`` at the sample times (``docs/design.md``, CLI output)."""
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


def wrap(job, method, out, events, status, message, loop_area, dissipated, n_steps, elapsed, peak, newton, warnings):
    """A :class:`SimulationResult` of a prepared job (:mod:`hybridsim.simulation.job`) and a kernel's outputs."""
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
        """The ``compare --json`` mapping (``docs/design.md``, CLI output)."""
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
