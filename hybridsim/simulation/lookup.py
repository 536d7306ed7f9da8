"""The seed's lookup table for the inverse damper function (seed section 6, technique 2).

"First, a set of solutions to the damper function is created, for a given
field strength.  These data are then used to interpolate a set of velocity
values at equally spaced forces, and the routine is repeated for a set of
equally spaced field strengths."  The table is built from the **forward**
function only; :func:`table_error` measures its interpolation error against
the exact inverse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridsim.model import valve as physics
from hybridsim.kernels.inverse import table_velocity
from hybridsim.model.params import DamperParameters


@dataclass(frozen=True)
class InverseTable:
    """Velocities at equally spaced forces and controls.

    Attributes
    ----------
    control_step : float
        Spacing of the control (field) axis, control units; row ``j`` is at
        ``j * control_step``.
    force_step_N : float
        Spacing of the force axis, N; column ``i`` is at ``i * force_step_N``.
    velocities_m_s : ndarray, shape (n_control, n_force)
        chi^-1 at the grid points (odd in force: only ``F >= 0`` stored).
    """

    control_step: float
    force_step_N: float
    velocities_m_s: np.ndarray

    @property
    def control_max(self):
        return self.control_step * (self.velocities_m_s.shape[0] - 1)

    @property
    def force_max_N(self):
        return self.force_step_N * (self.velocities_m_s.shape[1] - 1)

    def __call__(self, force_N, control):
        """Interpolated chi^-1 at scalar ``force_N``, ``control`` (m/s)."""
        return table_velocity(float(force_N), float(control), self.control_step, self.force_step_N, self.velocities_m_s)[0]


def build_inverse_table(damper: DamperParameters, *, control_max, force_max_N, control_step=0.25, n_force=2001, n_velocity=4000):
    """Build the lookup table from the forward damper function.

    Parameters
    ----------
    damper : DamperParameters
    control_max : float
        Largest control the table covers (rounded up to a whole step).
    force_max_N : float
        Largest force of the table; beyond it the kernel extrapolates linearly.
    control_step : float
        Spacing of the control axis (0.25 kV/mm by default, so 2 and 4 kV/mm
        are grid rows and only the force direction is interpolated there).
    n_force : int
        Number of equally spaced forces from 0 to ``force_max_N``.
    n_velocity : int
        Velocity points at which the forward function is solved per control
        (geometrically spaced from 1e-10 m/s, so the curve is dense at yield).
    """
    n_control = int(np.ceil(control_max / control_step - 1e-9)) + 1
    n_control = max(n_control, 2)
    forces = np.linspace(0.0, force_max_N, n_force)
    table = np.zeros((n_control, n_force))
    for j in range(n_control):
        control = j * control_step
        # velocity range from the forward function alone: double until chi covers force_max
        u_max = 1e-3
        while physics.damper_force(u_max, control, damper) < force_max_N * 1.01:
            u_max *= 2.0
        speeds = np.concatenate([[0.0], np.geomspace(1e-10, u_max, n_velocity)])
        curve = physics.damper_force(speeds, control, damper)
        curve[0] = damper.yield_force(control)  # chi(0+) = F_y
        row = np.interp(forces, curve, speeds)
        row[forces <= curve[0]] = 0.0
        table[j] = row
    return InverseTable(control_step=float(control_step), force_step_N=float(forces[1]), velocities_m_s=np.ascontiguousarray(table))


def table_error(table: InverseTable, damper: DamperParameters, *, controls=None, samples=4001):
    """Interpolation error of the table against the exact inverse.

    Parameters
    ----------
    controls : sequence of float, optional
        Controls to check (default: every grid row and the midpoints between).
    samples : int
        Forces per control, evenly spread over ``[0, force_max]`` off the grid.

    Returns
    -------
    dict
        ``max_abs_m_s`` (largest velocity error), ``max_rel_to_peak`` (that
        over the largest velocity in the table), ``rms_m_s``, and the same
        restricted to the grid rows (``grid_rows_max_abs_m_s``).
    """
    if controls is None:
        grid = np.arange(table.velocities_m_s.shape[0]) * table.control_step
        controls = np.concatenate([grid, 0.5 * (grid[1:] + grid[:-1])])
    forces = (np.arange(samples) + 0.5) / samples * table.force_max_N
    errors, grid_errors = [], []
    for control in controls:
        exact = physics.damper_velocity(forces, control, damper)
        approx = np.array([table(f, control) for f in forces])
        err = np.abs(approx - exact)
        errors.append(err)
        if abs(control / table.control_step - round(control / table.control_step)) < 1e-9:
            grid_errors.append(err)
    errors = np.concatenate(errors)
    peak = float(np.max(np.abs(table.velocities_m_s)))
    return {
        "max_abs_m_s": float(errors.max()),
        "max_rel_to_peak": float(errors.max() / peak),
        "rms_m_s": float(np.sqrt(np.mean(errors**2))),
        "grid_rows_max_abs_m_s": float(np.concatenate(grid_errors).max()) if grid_errors else float("nan"),
    }
