"""Fit a peer model to a recording set, with the seed model's split, weights and offsets.

The objective is the calibration's: each fit recording's residual (after its start-up window)
weighted by ``1 / (rms(F) sqrt(n))``, so every recording counts alike, and one load-cell zero
offset per recording eliminated by projection (the mean residual), held-out recordings
included.  The free parameters are positive and fitted in log space (trust-region
reflective), those linear in the control as their values at the lowest and the highest control
(:class:`_ControlLine`); a few starts derived from the data (a Coulomb + viscous regression per control
level and a choice of pre-yield displacement) run briefly and the best one is finished.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hybridsim.errors import InputError, NumericalError
from hybridsim.fitting.preparation import split_holdout
from hybridsim.kernels import peers as kernel
from hybridsim.peers.models import BETA_RATIO_BOUNDS, FILTER, PEERS
from hybridsim.simulation.status import MESSAGES
from hybridsim.simulation.threads import run_in_ranges

#: Pre-yield displacements (z saturation, m) the starts try: ``gamma = beta = 1 / (2 z_max^2)`` (A = 1).
START_PREYIELD_M = (2e-4, 6e-4, 2e-3)
#: Spencer's low-speed damping c1 as a multiple of c0 at the starts.
START_C1_RATIO = (5.0, 30.0)
#: Evaluations a start may take before the best one is finished.
START_NFEV = 12
#: Bounds of each log parameter around its start: a factor of 1e4 either way.
LOG_SPAN = math.log(1e4)
#: Control spans (fraction of the largest |control|) below which the recordings hold one control level.
LEVEL_SPAN = 0.05
#: Relative step of the forward-difference Jacobian (SciPy's ``diff_step``).
DIFF_STEP = 1e-6


@dataclass(frozen=True)
class PeerFit:
    """A fitted peer model (the fields a report and ``diagnosis.json`` show).

    Attributes
    ----------
    name : str
    params, stderr : dict
        Fitted values and standard errors by parameter name (units in the names).
    nrmse : dict
        Per recording, offsets included.
    nrmse_fit, nrmse_holdout : float
        Pooled over the fit and the held-out recordings (NaN when nothing is held out).
    aic, bic : float
        From the fit recordings' weighted residual (as the calibration's), offsets counted as parameters.
    nfev : int
    holdout : list of str
    force_offsets_N : dict
    forces : dict
        Model force per recording at its samples, offset included, N.
    """

    name: str
    params: dict
    stderr: dict
    nrmse: dict
    nrmse_fit: float
    nrmse_holdout: float
    aic: float
    bic: float
    nfev: int
    holdout: list
    force_offsets_N: dict = field(default_factory=dict)
    forces: dict = field(default_factory=dict, repr=False)

    def to_json(self):
        """The ``peers.<name>`` entry of ``diagnosis.json``."""
        return {"params": self.params, "stderr": self.stderr, "nrmse_fit": self.nrmse_fit,
                "nrmse_holdout": self.nrmse_holdout, "nrmse": self.nrmse, "aic": self.aic, "bic": self.bic,
                "nfev": self.nfev, "holdout": self.holdout, "force_offsets_N": self.force_offsets_N}


@dataclass(frozen=True)
class _Samples:
    """One recording as the peer kernel reads it."""

    name: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    command: np.ndarray
    force: np.ndarray
    mask: np.ndarray


def _samples(prepared):
    recording = prepared.recording
    motion = prepared.motion
    as_array = lambda values: np.ascontiguousarray(values, dtype=np.float64)  # noqa: E731
    return _Samples(prepared.name, as_array(recording.t_s), as_array(motion.x_m), as_array(motion.v_m_s),
                    as_array(recording.control), as_array(recording.force_N), np.asarray(prepared.mask))


def peer_forces(name, parameters, prepared):
    """Model force (no offset) of peer ``name`` at each sample of a prepared recording, N.

    ``parameters``: ``{parameter name: value}``; missing ones take the model's fixed values.
    """
    model = PEERS[name]
    vector = _vector(model, parameters)
    return _run(model, vector, _samples(prepared))


def _vector(model, parameters):
    vector = np.zeros(kernel.N_PEER_PARAMETERS)
    for slot, value in model.fixed.items():
        vector[slot] = value
    by_name = {p.name: p for p in model.free + (FILTER,)}
    for key, value in parameters.items():
        if key not in by_name:
            raise KeyError(f"{model.name} has no parameter {key!r}")
        vector[by_name[key].slot] = value
    # beta is fitted as a multiple of gamma
    vector[kernel.P_BETA] *= vector[kernel.P_GAMMA]
    return vector


class _Batch:
    """Recordings' samples concatenated for :func:`hybridsim.kernels.peers.run_peer_batch`."""

    def __init__(self, samples):
        self.samples = list(samples)
        self.starts = np.cumsum([0] + [s.t.size for s in self.samples]).astype(np.int64)
        joined = lambda name: np.ascontiguousarray(np.concatenate([getattr(s, name) for s in self.samples]))  # noqa: E731
        self.t, self.x, self.v, self.command = (joined(name) for name in ("t", "x", "v", "command"))

    def forces(self, model, vectors):
        """Forces (n_vectors, n_total) and statuses (n_vectors, n_recordings) of parameter vectors (rows)."""
        vectors = np.ascontiguousarray(vectors, dtype=np.float64)
        force = np.empty((vectors.shape[0], self.t.size))
        status = np.empty((vectors.shape[0], len(self.samples)), dtype=np.int64)
        # recordings differ in length: shorter ranges, handed out as threads free up
        run_in_ranges(kernel.run_peer_batch, vectors.shape[0] * len(self.samples),
                      (model.code, self.t, self.x, self.v, self.command, self.starts, vectors, force, status),
                      ranges_per_thread=4)
        return force, status

    def part(self, force_row, index):
        """Recording ``index``'s slice of one row of :meth:`forces`."""
        return force_row[self.starts[index]:self.starts[index + 1]]


def forward_difference_steps(x0, lower, upper, rel_step):
    """Steps of a forward-difference Jacobian inside the bounds, as SciPy's ``least_squares`` takes them.

    ``h = rel_step sign(x) |x|`` (sign 1 at 0; ``sqrt(eps) max(1, |x|)`` where that step
    vanishes), reversed where it would leave the bounds and the other side has room, else the
    distance to the farther bound (``scipy.optimize._numdiff``'s two-point scheme; the peer fits'
    Jacobians are bit-identical to SciPy's own, ``tests/test_peers.py``).
    """
    sign = (x0 >= 0).astype(float) * 2 - 1
    step = rel_step * sign * np.abs(x0)
    vanished = ((x0 + step) - x0) == 0
    step = np.where(vanished, np.finfo(np.float64).eps ** 0.5 * sign * np.maximum(1.0, np.abs(x0)), step)
    if np.all((lower == -np.inf) & (upper == np.inf)):
        return step
    lower_room, upper_room = x0 - lower, upper - x0
    outside = ((x0 + step) < lower) | ((x0 + step) > upper)
    fits = np.abs(step) <= np.maximum(lower_room, upper_room)
    adjusted = step.copy()
    adjusted[outside & fits] *= -1
    forward = (upper_room >= lower_room) & ~fits
    adjusted[forward] = upper_room[forward]
    backward = (upper_room < lower_room) & ~fits
    adjusted[backward] = -lower_room[backward]
    return adjusted


def forward_difference_jacobian(residuals, point, centre_value, lower, upper, rel_step):
    """SciPy's two-point Jacobian (its steps, :func:`forward_difference_steps`) with every column's
    residual from one call of ``residuals(points)`` (a list of parameter vectors -> a list of residuals).

    Returns the Jacobian, shape ``(centre_value.size, point.size)``, laid out as SciPy lays out its own.
    """
    steps = forward_difference_steps(point, lower, upper, rel_step)
    shifted = []
    for i in range(point.size):
        moved = np.copy(point)
        moved[i] = point[i] + steps[i]
        shifted.append(moved)
    transposed = np.empty((point.size, centre_value.size))
    for i, value in enumerate(residuals(shifted)):
        transposed[i] = (value - centre_value) / ((point[i] + steps[i]) - point[i])
    return transposed.T


def _run(model, vector, samples):
    force = np.empty(samples.t.size)
    status, _ = kernel.run_peer(model.code, samples.t, samples.x, samples.v, samples.command, vector, force)
    if status != kernel.PEER_SUCCESS:
        raise NumericalError(f"{model.name}: {MESSAGES.get(status, status)}", status=int(status),
                             recording=samples.name, step=f"fit of the peer {model.name}")
    return force


def _switches_within(prepared, samples):
    """Whether the control switches within a recording: its schedule's real switches (a noisy
    constant column is no switch), or any change of the column where no schedule is at hand."""
    schedule = getattr(prepared, "schedule", None)
    if schedule is not None and hasattr(schedule, "guarded_switch_times"):
        return schedule.guarded_switch_times(samples.t[0], samples.t[-1]).size > 0
    return bool(np.ptp(samples.command) > 0)


def _coulomb_viscous(samples):
    """Least-squares ``F = f_c sign(v) + c v + offset`` on one recording: (f_c, c)."""
    keep = samples.mask & (np.abs(samples.v) > 0.2 * np.max(np.abs(samples.v)))
    basis = np.column_stack([np.sign(samples.v[keep]), samples.v[keep], np.ones(np.count_nonzero(keep))])
    coefficients, *_ = np.linalg.lstsq(basis, samples.force[keep], rcond=None)
    return float(coefficients[0]), float(coefficients[1])


def _linear_in_control(levels, values, floor):
    """Intercept and slope of ``values`` against the control levels, each at least ``floor``."""
    levels = np.asarray(levels, dtype=float)
    values = np.asarray(values, dtype=float)
    if np.ptp(levels) > 0:
        slope, intercept = np.polyfit(levels, values, 1)
    else:
        slope, intercept = 0.0, float(np.mean(values))
    return max(float(intercept), floor), max(float(slope), floor)


def _starts(model, fit_samples):
    """Start vectors (name -> value) derived from the data."""
    levels, coulomb, viscous = [], [], []
    for s in fit_samples:
        f_c, c = _coulomb_viscous(s)
        levels.append(float(np.median(np.abs(s.command))))
        coulomb.append(abs(f_c))
        viscous.append(abs(c))
    scale_force = max(float(np.mean(coulomb)), 1e-3)
    scale_damping = max(float(np.mean(viscous)), 1e-3)
    coulomb_a, coulomb_b = _linear_in_control(levels, coulomb, 1e-3 * scale_force)
    viscous_a, viscous_b = _linear_in_control(levels, viscous, 1e-3 * scale_damping)
    amplitude = max(float(np.max(np.abs(s.x - np.mean(s.x)))) for s in fit_samples)
    starts = []
    for preyield in START_PREYIELD_M:
        base = {"alpha_a_N_m": coulomb_a / preyield, "alpha_b_N_m_per_unit": coulomb_b / preyield,
                "c0_a_N_s_m": viscous_a, "c0_b_N_s_m_per_unit": viscous_b,
                "k0_N_m": 0.02 * scale_force / amplitude,
                "gamma_per_m2": 0.5 / preyield**2, "beta_over_gamma": 1.0}
        if model.name == "bouc_wen":
            starts.append(base)
            continue
        for ratio in START_C1_RATIO:
            # at speed, F ~ c1 / (c0 + c1) (alpha z + c0 v): scale alpha and c0 up by that factor
            factor = (1.0 + ratio) / ratio
            starts.append({**base, "alpha_a_N_m": base["alpha_a_N_m"] * factor,
                           "alpha_b_N_m_per_unit": base["alpha_b_N_m_per_unit"] * factor,
                           "c0_a_N_s_m": viscous_a * factor, "c0_b_N_s_m_per_unit": viscous_b * factor,
                           "c1_a_N_s_m": ratio * viscous_a, "c1_b_N_s_m_per_unit": ratio * viscous_b,
                           "k1_N_m": base["k0_N_m"], "k0_N_m": 0.1 * base["k0_N_m"]})
    return starts


@dataclass(frozen=True)
class _ControlLine:
    """The free variables of the parameters linear in the control, ``p(u) = p_a + p_b u``.

    Each pair ``(p_a, p_b)`` is fitted as the logarithms of ``p`` at the lowest and the highest
    control of the recordings, ``u_low`` and ``u_high``: the line is then positive wherever the
    peer is run, and its intercept may take either sign.  Fitted as two positive coefficients,
    the intercept could not fall below 0, so a yield law growing faster than linearly (an ER
    fluid's ``E^1.5``) could not be followed through its levels: on a two-level ER set the fit
    stopped at ``p_a`` on its bound with an NRMSE of 0.31 (0.03 at either level alone).  With
    one control level only, the pair keeps the two positive coefficients.
    """

    pairs: tuple  # ((index of p_a, index of p_b) in the free parameters, ...)
    u_low: float
    u_high: float

    @classmethod
    def of(cls, free, samples):
        """The line over every recording the peer is run on (held-out ones too: their control is an input).

        A span below :data:`LEVEL_SPAN` of the largest control is one level with noise on its
        column: there the line's ends would be ill-determined, and the pair keeps its coefficients.
        """
        u_low = min(float(np.min(s.command)) for s in samples)
        u_high = max(float(np.max(s.command)) for s in samples)
        names = [p.name for p in free]
        pairs = []
        if u_high - u_low > LEVEL_SPAN * max(abs(u_low), abs(u_high)):
            for index, name in enumerate(names):
                if name.endswith("_a_N_m") or name.endswith("_a_N_s_m"):
                    partner = name.replace("_a_N_", "_b_N_", 1) + "_per_unit"
                    if partner in names:
                        pairs.append((index, names.index(partner)))
        return cls(tuple(pairs), u_low, u_high)

    def to_variables(self, values):
        """Coefficients ``(p_a, p_b)`` (in ``values``, by free index) -> ``(p(u_low), p(u_high))``."""
        values = list(values)
        for a, b in self.pairs:
            values[a], values[b] = values[a] + values[b] * self.u_low, values[a] + values[b] * self.u_high
        return values

    def start_variables(self, coefficients):
        """:meth:`to_variables` of a start's coefficients, each end at least 1e-3 of the line's value at the
        largest |control| (a start's positive coefficients give a negative end below zero control)."""
        values = self.to_variables(coefficients)
        reach = max(abs(self.u_low), abs(self.u_high))
        for a, b in self.pairs:
            floor = 1e-3 * (coefficients[a] + coefficients[b] * reach)
            values[a], values[b] = max(values[a], floor), max(values[b], floor)
        return values

    def to_coefficients(self, values):
        """The inverse of :meth:`to_variables`."""
        values = list(values)
        for a, b in self.pairs:
            slope = (values[b] - values[a]) / (self.u_high - self.u_low)
            values[a], values[b] = values[a] - slope * self.u_low, slope
        return values

    def coefficient_jacobian(self, variables):
        """d(coefficients) / d(variables) at ``variables`` (values, not their logarithms)."""
        gradient = np.eye(len(variables))
        span = self.u_high - self.u_low
        for a, b in self.pairs:
            gradient[a, a], gradient[a, b] = 1.0 + self.u_low / span, -self.u_low / span
            gradient[b, a], gradient[b, b] = -1.0 / span, 1.0 / span
        return gradient


def fit_peer(prepared, name, *, holdout, filter_command=None, max_nfev=150):
    """Fit peer ``name`` to prepared recordings; held-out ones are predicted, not fitted.

    Parameters
    ----------
    prepared : sequence of PreparedRecording
        As :func:`hybridsim.fitting` prepares them (motion smoothed, start-up window masked).
    name : {"bouc_wen", "spencer"}
    holdout : sequence of str
        Recording names kept out of the fit.
    filter_command : bool, optional
        Fit the first-order command filter's rate ``eta``; default: when some recording's
        control changes within it.
    max_nfev : int
        Evaluations of the final fit.

    Returns
    -------
    PeerFit
    """
    from scipy.optimize import least_squares

    if name not in PEERS:
        raise InputError(f"unknown peer model {name!r} (known: {', '.join(PEERS)})", key="peers")
    model = PEERS[name]
    samples = [_samples(p) for p in prepared]
    holdout, _ = split_holdout(prepared, holdout)
    fit_samples = [s for s in samples if s.name not in holdout]
    if filter_command is None:
        filter_command = any(_switches_within(p, s) for p, s in zip(prepared, samples))
    free = model.free + ((FILTER,) if filter_command else ())
    weights = [1.0 / (math.sqrt(float(np.mean(s.force[s.mask] ** 2))) * math.sqrt(np.count_nonzero(s.mask)))
               for s in fit_samples]

    line = _ControlLine.of(free, samples)

    def vector_of(theta):
        return _vector(model, values_of(theta))

    def variables_of(theta):
        return [math.exp(value) if p.positive else float(value) for p, value in zip(free, theta)]

    def values_of(theta):
        return dict(zip((p.name for p in free), line.to_coefficients(variables_of(theta))))

    batch = _Batch(fit_samples)

    def residuals(thetas):
        """The weighted residual of each parameter row, all rows' runs in one parallel batch."""
        force, status = batch.forces(model, [vector_of(theta) for theta in thetas])
        rows = []
        for row in range(len(thetas)):
            parts = []
            for index, (s, weight) in enumerate(zip(fit_samples, weights)):
                if status[row, index] == kernel.PEER_SUCCESS:
                    part = (s.force - batch.part(force[row], index))[s.mask]
                    parts.append(weight * (part - part.mean()))
                else:
                    # beyond the model's domain: a large residual the offset projection cannot absorb
                    parts.append(np.full(np.count_nonzero(s.mask), 1e3 * weight * np.max(np.abs(s.force))))
            rows.append(np.concatenate(parts))
        return rows

    last = {}  # the residual at the last point evaluated: the trust region asks the Jacobian there next

    def residual(theta):
        value = residuals([theta])[0]
        last.update(theta=np.array(theta, copy=True), value=value)
        return value

    starts = [{**start, FILTER.name: 1.0 / 0.005} for start in _starts(model, fit_samples)]
    positive = np.array([p.positive for p in free])

    def solve(theta, centre, nfev):
        lower = np.where(positive, centre - LOG_SPAN, BETA_RATIO_BOUNDS[0])
        upper = np.where(positive, centre + LOG_SPAN, BETA_RATIO_BOUNDS[1])

        def jacobian(point):
            # every column's runs in one parallel batch
            centre_value = last["value"] if "theta" in last and np.array_equal(last["theta"], point) else residual(point)
            return forward_difference_jacobian(residuals, point, centre_value, lower, upper, DIFF_STEP)

        return least_squares(residual, theta, jac=jacobian, bounds=(lower, upper), method="trf",
                             x_scale="jac", max_nfev=nfev, ftol=1e-10, xtol=1e-10)

    def theta_of(start):
        variables = line.start_variables([start[p.name] for p in free])
        return np.array([math.log(value) if p.positive else value for p, value in zip(free, variables)])

    trials = [solve(theta_of(start), theta_of(start), START_NFEV) for start in starts]
    index = min(range(len(trials)), key=lambda i: trials[i].cost)
    final = solve(trials[index].x, theta_of(starts[index]), max_nfev)
    nfev = int(final.nfev + sum(trial.nfev for trial in trials))
    # d(coefficient) / d(theta): the line's Jacobian times d(variable) / d(theta) (the variable itself in log space)
    variables = variables_of(final.x)
    gradient = line.coefficient_jacobian(variables) * np.array(
        [value if p.positive else 1.0 for p, value in zip(free, variables)])
    return _result(model, free, final, samples, fit_samples, holdout, vector_of, values_of, nfev, gradient)


def _result(model, free, solution, samples, fit_samples, holdout, vector_of, values_of, nfev, gradient):
    vector = vector_of(solution.x)
    params = values_of(solution.x)
    jacobian = solution.jac
    weighted = solution.fun
    n_offsets = len(fit_samples)
    count = len(free) + n_offsets
    dof = max(weighted.size - count, 1)
    normal = jacobian.T @ jacobian
    errors = np.full(len(free), np.nan)
    if np.linalg.matrix_rank(normal) == len(free):
        # the fitted variables' covariance, carried to the reported coefficients by ``gradient``
        # (d coefficient / d fitted variable: the value itself for a lone positive parameter in log space)
        covariance = np.linalg.inv(normal) * float(weighted @ weighted) / dof
        variances = np.diag(gradient @ covariance @ gradient.T)
        errors = np.where(variances > 0.0, np.sqrt(np.abs(variances)), np.nan)
    # None where the data do not determine a parameter (rank-deficient or a non-positive variance)
    stderr = {p.name: float(error) if np.isfinite(error) else None for p, error in zip(free, errors)}
    nrmse, offsets, forces = {}, {}, {}
    pooled = {"fit": [0.0, 0.0], "holdout": [0.0, 0.0]}
    for s in samples:
        force = _run(model, vector, s)
        measured = s.force[s.mask]
        offsets[s.name] = float(np.mean(measured - force[s.mask]))
        force = force + offsets[s.name]
        forces[s.name] = force
        error = measured - force[s.mask]
        nrmse[s.name] = float(math.sqrt(np.mean(error**2) / np.mean(measured**2)))
        bucket = pooled["holdout" if s.name in holdout else "fit"]
        bucket[0] += float(error @ error)
        bucket[1] += float(measured @ measured)
    pooled_nrmse = {key: math.sqrt(a / b) if b > 0 else float("nan") for key, (a, b) in pooled.items()}
    # as the calibration's FitResult: from the weighted residual the fit minimised
    n_fit = weighted.size
    log_likelihood_term = n_fit * math.log(float(weighted @ weighted) / n_fit)
    return PeerFit(
        name=model.name, params=params, stderr=stderr, nrmse=nrmse, nrmse_fit=pooled_nrmse["fit"],
        nrmse_holdout=pooled_nrmse["holdout"], aic=log_likelihood_term + 2 * count,
        bic=log_likelihood_term + count * math.log(n_fit), nfev=nfev, holdout=list(holdout),
        force_offsets_N=offsets, forces=forces,
    )
