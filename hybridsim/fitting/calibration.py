"""Calibration to rig recordings (seed section 7; DESIGN.md section 5).

The seed's updating procedure, one function per step, each reported:

1. :func:`viscosity_from_zero_field` -- a straight line through the zero-field
   force/velocity response; its slope is the damping ``c`` (so the viscosity).
2. :func:`stiffness_from_flow_reversal` -- the force/displacement slope just
   after each piston reversal, where the damper is locked and the spring is
   on its ``2 k`` branch.
3. :func:`yield_by_error` -- per control level the yield force that minimises
   the force error, then the yield law through those levels.

then :func:`fit_recordings`: a joint bounded least-squares fit (SciPy ``trf``)
of all free parameters over the whole set, simulated with technique 1 at the
recordings' own sample times, with standard errors from the Jacobian, AIC/BIC
and per-recording NRMSE ``rms(F_meas - F_model) / rms(F_meas)``.

**Initial state.** A recording starts mid-motion in an unknown damper state.
The model starts relaxed (``x1 = x``, no spring force) at the first sample and
the first motion cycle is left out of every residual and NRMSE: the *start-up
window* (its length is reported).  A start-up transient is not missing physics.

**Hold-out.** By default, within each constant control level with two or more
recordings, the one at the highest frequency is held out of the fit and only
predicted; the field-switching tests form one more such group.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np

from hybridsim.simulation.batch import simulate_batch
from hybridsim.model.config import RigConfig
from hybridsim.errors import InputError, NumericalError
from hybridsim import effects as effects_registry
from hybridsim.effects import EffectContext, extension_array
from hybridsim.model.params import DamperParameters
from hybridsim.model.valve import damper_function_is_increasing

#: Largest simulation step used for recordings, s (an integer fraction of the sample interval).
MAX_STEP_S = 2.5e-4
#: Relative finite-difference step of the Jacobian columns.
RELATIVE_FD_STEP = 1e-6
#: Residual scale of a point outside the model (a valve force that falls with speed), relative to the start.
WALL_FACTOR = 10.0
#: Scan values (those best once the base re-tunes to first order) also tried with the base re-tuned.
SCAN_RETUNED = 3


def eff_scale(effect_name, parameter_name):
    """The start value of an effect parameter: the scale of its finite-difference step."""
    for parameter in effects_registry.get(effect_name).parameters:
        if parameter.name == parameter_name:
            return parameter.start
    raise KeyError(parameter_name)

#: Lumped parameter names the fit can free, and their config keys.
LUMPED_KEYS = {
    "damping_N_s_m": "lumped.damping_N_s_m",
    "yield_force_coeff_N": "lumped.yield_force_coeff_N",
    "yield_exponent": "lumped.yield_exponent",
    "stiffness_N_m": "lumped.stiffness_N_m",
    "mass_kg": "lumped.mass_kg",
}
FULL_KEYS = {
    "damping_N_s_m": "fluid.viscosity_Pa_s",
    "yield_force_coeff_N": "fluid.yield_coeff_Pa",
    "yield_exponent": "fluid.yield_exponent",
    "stiffness_N_m": "model.stiffness_N_m",
    "mass_kg": "model.mass_kg",
}


@dataclass(frozen=True)
class PreparedRecording:
    """A recording turned into a simulation job (internal to calibration and diagnosis).

    Attributes
    ----------
    recording : Recording
    motion : SampledMotion
    schedule : FieldSchedule
    dt_s : float
    mask : ndarray of bool
        Samples outside the start-up window (the ones every residual uses).
    startup_s : float
    """

    recording: object
    motion: object
    schedule: object
    dt_s: float
    mask: np.ndarray
    startup_s: float

    @property
    def name(self):
        return self.recording.name

    def simulate_forces(self, models, *, threads=None, context=None):
        """Force traces at the recording's sample times, one row per model (technique 1, batch).

        ``models``: DamperParameters, or ``(damper, effects)`` pairs with
        ``effects = {name: {parameter: value}}`` (:mod:`hybridsim.effects`).
        Models with the same channel delay share one parallel batch call.
        """
        from hybridsim.simulation.batch import forces_at_sample_times

        try:
            return forces_at_sample_times(models, self.motion, self.schedule, sample_times_s=self.recording.t_s,
                                          dt_s=self.dt_s, x1_initial_m=float(self.motion.x_m[0]), threads=threads,
                                          context=context)
        except NumericalError as error:
            raise RuntimeError(f"{self.name}: {error}") from None


def prepare_recording(recording, *, startup_cycles=1.0):
    """Build the simulation job of one recording (motion, control schedule, step, start-up window)."""
    interval = recording.sample_interval_s
    substeps = max(1, math.ceil(interval / MAX_STEP_S - 1e-9))
    motion = recording.motion()
    startup = startup_cycles / recording.frequency_Hz
    mask = recording.t_s >= recording.t_s[0] + startup
    if np.count_nonzero(mask) < 10:
        raise InputError(f"fewer than 10 samples after the {startup:.3g} s start-up window", file=recording.path)
    return PreparedRecording(recording, motion, recording.schedule(), interval / substeps, mask, startup)


def nrmse(measured, model):
    """``rms(measured - model) / rms(measured)``."""
    measured = np.asarray(measured)
    return float(np.sqrt(np.mean((measured - model) ** 2)) / np.sqrt(np.mean(measured**2)))


# --- the seed's updating procedure ---------------------------------------------------------------


def viscosity_from_zero_field(prepared):
    """Step 1: damping ``c`` from a straight line through the zero-field force/velocity response.

    Returns
    -------
    dict or None
        ``damping_N_s_m`` (the slope), ``intercept_N``, ``r_squared``, ``recordings``;
        None when no recording is at zero field.
    """
    chosen = [p for p in prepared if p.recording.control_level == 0.0]
    if not chosen:
        return None
    velocity = np.concatenate([p.motion.v_m_s[p.mask] for p in chosen])
    force = np.concatenate([p.recording.force_N[p.mask] for p in chosen])
    slope, intercept = np.polyfit(velocity, force, 1)
    predicted = slope * velocity + intercept
    r_squared = 1.0 - np.sum((force - predicted) ** 2) / np.sum((force - force.mean()) ** 2)
    return {"damping_N_s_m": float(slope), "intercept_N": float(intercept), "r_squared": float(r_squared),
            "recordings": [p.name for p in chosen]}


def stiffness_from_flow_reversal(prepared, *, mass_kg=0.0, swing_fraction=0.5):
    """Step 2: ``k`` from the force/displacement slope just after piston reversals.

    After the piston reverses the damper is locked and the force runs along the
    spring's ``2 k`` branch (seed Fig. 16).  For each reversal, the samples from
    the reversal until the force has covered ``swing_fraction`` of its swing
    towards the opposite peak are fitted with a line ``F - m a = s x + b``;
    ``k`` is half the median slope.  Zero-field recordings have no lock and are skipped.

    Returns
    -------
    dict or None
        ``stiffness_N_m``, ``slopes_N_m`` (per reversal), ``recordings``; None if no reversal qualified.
    """
    slopes = []
    used = []
    for p in prepared:
        level = p.recording.control_level
        if level == 0.0:
            continue
        v = p.motion.v_m_s
        x = p.recording.x_m
        force = p.recording.force_N - mass_kg * p.motion.a_m_s2
        peak = np.percentile(np.abs(force[p.mask]), 95)
        reversals = np.flatnonzero((np.signbit(v[1:]) != np.signbit(v[:-1])) & p.mask[1:]) + 1
        count = 0
        for r in reversals:
            start_force = force[r]
            target = start_force - np.sign(start_force) * swing_fraction * (abs(start_force) + peak)
            end = r
            while end + 1 < force.size and abs(force[end + 1] - start_force) < abs(target - start_force) \
                    and np.signbit(v[end + 1]) == np.signbit(v[r]):
                end += 1
            if end - r < 3:
                continue
            slope = np.polyfit(x[r:end + 1], force[r:end + 1], 1)[0]
            if slope > 0:
                slopes.append(slope)
                count += 1
        if count:
            used.append(p.name)
    if not slopes:
        return None
    return {"stiffness_N_m": float(np.median(slopes) / 2.0), "slopes_N_m": [float(s) for s in slopes], "recordings": used}


def yield_by_error(prepared, damper, *, exponent_free=True, force_offsets=True):
    """Step 3: per control level, the yield force minimising the force error; then the yield law.

    Returns
    -------
    dict
        ``levels`` (control, best yield force N, NRMSE), ``yield_force_coeff_N``,
        ``yield_exponent`` (a log-log line through the levels when two or more
        non-zero levels exist and ``exponent_free``, else the config's exponent).
    """
    from scipy.optimize import minimize_scalar

    by_level = {}
    for p in prepared:
        level = p.recording.control_level
        if level is not None and level != 0.0:
            by_level.setdefault(abs(level), []).append(p)
    levels = []
    for level, group in sorted(by_level.items()):
        nominal = float(damper.yield_force(level))

        def error(log_yield, group=group, level=level):
            coeff = math.exp(log_yield) / level**damper.yield_exponent
            trial = damper.replace(yield_force_coeff_N=coeff)
            total = 0.0
            for p in group:
                model = p.simulate_forces([trial])[0][p.mask]
                measured = p.recording.force_N[p.mask]
                if force_offsets:
                    model = model + np.mean(measured - model)
                total += nrmse(measured, model) ** 2
            return total

        guess = math.log(max(nominal, 1.0))
        best = minimize_scalar(error, bounds=(guess - math.log(20.0), guess + math.log(20.0)), method="bounded",
                               options={"xatol": 1e-3})
        levels.append({"control": level, "yield_force_N": float(math.exp(best.x)),
                       "nrmse": float(math.sqrt(best.fun / len(group)))})
    if not levels:
        return {"levels": [], "yield_force_coeff_N": damper.yield_force_coeff_N, "yield_exponent": damper.yield_exponent}
    controls = np.array([lv["control"] for lv in levels])
    forces = np.array([lv["yield_force_N"] for lv in levels])
    if exponent_free and controls.size >= 2:
        exponent, log_coeff = np.polyfit(np.log(controls), np.log(forces), 1)
        exponent = float(np.clip(exponent, 0.1, 4.0))
        coeff = float(np.exp(np.mean(np.log(forces) - exponent * np.log(controls))))
    else:
        exponent = damper.yield_exponent
        coeff = float(np.exp(np.mean(np.log(forces) - exponent * np.log(controls))))
    return {"levels": levels, "yield_force_coeff_N": coeff, "yield_exponent": exponent}


# --- the joint fit -------------------------------------------------------------------------------


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_recordings` (lmfit-like).

    Attributes
    ----------
    params, stderr : dict
        Fitted values and standard errors keyed by dotted config keys.
    damper : DamperParameters
        The fitted lumped model.
    config : RigConfig
        The fitted config (``fitted.toml``).
    nrmse : dict
        Per-recording NRMSE (file name -> value), fit and hold-out alike.
    nrmse_fit, nrmse_holdout : float
        Pooled over the fit and hold-out recordings: ``sqrt(sum r^2 / sum F^2)``.
    holdout : list of str
    aic, bic : float
        ``N ln(SSR/N) + 2p`` and ``N ln(SSR/N) + p ln N`` with the weighted
        residuals of the fit (each recording normalised by its rms force).
    nfev : int
    free : list of str
        Lumped names of the free parameters.
    steps : dict
        The updating procedure's reports (viscosity, stiffness, yield).
    startup_s : dict
        Start-up window per recording, s.
    forces : dict
        Model force per recording at its sample times, its force offset included.
    force_offsets_N : dict
        Fitted load-cell zero offset per recording, N (empty when not fitted).
    elapsed_s : float
    """

    params: dict
    stderr: dict
    damper: DamperParameters
    config: RigConfig
    nrmse: dict
    nrmse_fit: float
    nrmse_holdout: float
    holdout: list
    aic: float
    bic: float
    nfev: int
    free: list
    steps: dict
    startup_s: dict
    forces: dict = field(repr=False, default_factory=dict)
    elapsed_s: float = 0.0
    effects: dict = field(default_factory=dict)
    n_samples: int = 0
    ssr: float = float("nan")
    force_offsets_N: dict = field(default_factory=dict)

    def to_json(self):
        """The ``fit.json`` mapping (DESIGN.md section 9)."""
        return {
            "params": self.params,
            "stderr": self.stderr,
            "nrmse": self.nrmse,
            "nrmse_fit": self.nrmse_fit,
            "nrmse_holdout": self.nrmse_holdout,
            "holdout": self.holdout,
            "aic": self.aic,
            "bic": self.bic,
            "nfev": self.nfev,
            "free": [LUMPED_KEYS[name] for name in self.free],
            "updating_steps": self.steps,
            "startup_window_s": self.startup_s,
            "force_offsets_N": self.force_offsets_N,
            "elapsed_s": self.elapsed_s,
        }


def default_holdout(recordings):
    """Names held out: per constant control level with >= 2 recordings, the highest frequency one.

    Recordings whose control switches form one more group (the field-switching
    tests), so an effect seen only at field steps can be judged on a held-out test too.
    """
    groups = {}
    for r in recordings:
        level = r.control_level
        key = "switching" if level is None else round(level, 9)
        groups.setdefault(key, []).append(r)
    held = []
    for group in groups.values():
        if len(group) >= 2:
            held.append(max(group, key=lambda r: (r.frequency_Hz, r.name)).name)
    return sorted(held)


def _config_params(config, damper):
    """Dotted config keys -> values for a lumped damper, in the config's own form."""
    if config.form == "lumped":
        return {LUMPED_KEYS[name]: float(getattr(damper, name)) for name in LUMPED_KEYS}
    g = config.geometry
    scale_c = 12.0 * g.length_m * g.area_m2**2 / (g.breadth_m * g.gap_m**3)
    scale_y = g.area_m2 * 2.0 * g.length_m / g.gap_m
    return {
        "fluid.viscosity_Pa_s": damper.damping_N_s_m / scale_c,
        "fluid.yield_coeff_Pa": damper.yield_force_coeff_N / scale_y,
        "fluid.yield_exponent": damper.yield_exponent,
        "model.stiffness_N_m": damper.stiffness_N_m,
        "model.mass_kg": damper.mass_kg,
    }


def config_with_damper(config, damper):
    """The config (same form) whose lumped model is ``damper``."""
    values = _config_params(config, damper)
    if config.form == "lumped":
        return replace(config, lumped=damper)
    geometry = config.geometry.replace(
        viscosity_Pa_s=values["fluid.viscosity_Pa_s"], yield_coeff_Pa=values["fluid.yield_coeff_Pa"],
        yield_exponent=values["fluid.yield_exponent"], stiffness_N_m=values["model.stiffness_N_m"],
        mass_kg=values["model.mass_kg"],
    )
    return replace(config, geometry=geometry)


def fit_recordings(recordings, config, *, free=None, holdout=None, start=None, updating=True, threads=None,
                   progress=False, max_nfev=60, effects=None, force_offsets=True):
    """Calibrate the seed model to a recording set.

    Parameters
    ----------
    recordings : list of Recording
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
    progress : bool
        Report progress on stderr.
    effects : dict, optional
        Candidate physics to include, ``{name: {parameter: start value}}``; their
        fittable parameters are freed along with the base parameters (all fitted
        together, so the base cannot hide the effect by re-tuning).
    force_offsets : bool
        Fit one load-cell zero offset per recording (default True): a constant
        force error of the transducer, not damper physics.  Each offset is the
        mean residual of its recording, eliminated from the least-squares
        problem by projection (variable projection), so it costs no iterations;
        it counts as a parameter in AIC/BIC and is added to ``forces``.

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    started = time.perf_counter()
    say = (lambda text: print(f"fit: {text}", file=sys.stderr, flush=True)) if progress else (lambda text: None)
    prepared = [prepare_recording(r) for r in recordings]
    names = [p.name for p in prepared]
    holdout = default_holdout(recordings) if holdout is None else sorted(holdout)
    unknown = set(holdout) - set(names)
    if unknown:
        raise InputError(f"hold-out recording {sorted(unknown)[0]!r} is not in the set", key="holdout")
    fit_set = [p for p in prepared if p.name not in holdout]
    if not fit_set:
        raise InputError("every recording is held out: nothing to fit", key="holdout")
    damper = start if start is not None else config.damper()
    steps = {}
    if updating and start is None:
        step = viscosity_from_zero_field(fit_set)
        steps["viscosity"] = step
        if step is not None and step["damping_N_s_m"] > 0:
            damper = damper.replace(damping_N_s_m=step["damping_N_s_m"])
            say(f"step 1, viscosity: c = {step['damping_N_s_m']:.4g} N s/m (zero-field slope, r^2 {step['r_squared']:.3f})")
        step = stiffness_from_flow_reversal(fit_set, mass_kg=damper.mass_kg)
        steps["stiffness"] = step
        if step is not None:
            damper = damper.replace(stiffness_N_m=step["stiffness_N_m"])
            say(f"step 2, stiffness: k = {step['stiffness_N_m']:.4g} N/m (median of {len(step['slopes_N_m'])} reversals)")
        levels = {abs(p.recording.control_level) for p in fit_set if p.recording.control_level not in (None, 0.0)}
        step = yield_by_error(fit_set, damper, exponent_free=len(levels) >= 2, force_offsets=force_offsets)
        steps["yield"] = step
        damper = damper.replace(yield_force_coeff_N=step["yield_force_coeff_N"], yield_exponent=step["yield_exponent"])
        say(f"step 3, yield: coeff {step['yield_force_coeff_N']:.4g} N, exponent {step['yield_exponent']:.3g}")

    if free is None:
        levels = {abs(p.recording.control_level) for p in fit_set if p.recording.control_level not in (None, 0.0)}
        free = ["damping_N_s_m", "yield_force_coeff_N", "stiffness_N_m"]
        if len(levels) >= 2:
            free.append("yield_exponent")
    free = list(free)
    for name in free:
        if name not in LUMPED_KEYS:
            raise InputError(f"unknown free parameter {name!r} (known: {', '.join(LUMPED_KEYS)})", key="free")
    context = EffectContext.of(config)
    active = {}
    for effect_name, values in (effects or {}).items():
        active[effect_name] = effects_registry.get(effect_name).complete(values)
    # slots: (effect name or None, parameter, log-scaled, lower, upper)
    slots = [(None, name, name != "yield_exponent", None, None) for name in free]
    for effect_name, values in active.items():
        for parameter in effects_registry.get(effect_name).parameters:
            if parameter.fit:
                slots.append((effect_name, parameter.name, False, parameter.lower, parameter.upper))

    def to_theta(d, eff):
        values = []
        for effect_name, name, log, _, _ in slots:
            value = getattr(d, name) if effect_name is None else eff[effect_name][name]
            values.append(math.log(value) if log else value)
        return np.array(values)

    def from_theta(theta):
        changes = {}
        eff = {k: dict(v) for k, v in active.items()}
        for (effect_name, name, log, _, _), value in zip(slots, theta):
            if effect_name is None:
                changes[name] = math.exp(value) if log else value
            else:
                eff[effect_name][name] = float(value)
        return damper.replace(**changes), eff

    theta0 = to_theta(damper, active)
    lower = np.array([v - math.log(1e3) if log else (0.1 if e is None else lo)
                      for v, (e, _, log, lo, _) in zip(theta0, slots)])
    upper = np.array([v + math.log(1e3) if log else (4.0 if e is None else hi)
                      for v, (e, _, log, _, hi) in zip(theta0, slots)])
    theta0 = np.clip(theta0, lower + 1e-12 * (upper - lower), upper - 1e-12 * (upper - lower))
    # effect parameters get a coarser relative step: the events they move (sticks, unlocks) shift
    # by tiny amounts whose rounding would dominate a 1e-6 difference
    steps_fd = np.array([RELATIVE_FD_STEP * max(1.0, abs(v)) if (log or e is None) else 1e-3 * max(abs(v), abs(eff_scale(e, n)))
                         for v, (e, n, log, _, _) in zip(theta0, slots)])
    weights = {p.name: 1.0 / (np.sqrt(np.mean(p.recording.force_N[p.mask] ** 2)) * math.sqrt(np.count_nonzero(p.mask)))
               for p in fit_set}
    cache = {}
    counter = {"nfev": 0}
    control_peak = max(p.schedule.max_abs_value for p in prepared)

    def unique_inverse(theta):
        """Whether the model at ``theta`` has a strictly increasing valve function (see _check_unique_inverse)."""
        damper_theta, effects_theta = from_theta(theta)
        applied = extension_array(effects_theta, damper_theta, context)[1]
        return applied.hedstrom_loss <= 0.0 or damper_function_is_increasing(applied, control_peak)

    def evaluate(theta, with_jacobian):
        key = theta.tobytes()
        if key in cache and (not with_jacobian or cache[key][1] is not None):
            return cache[key]
        if not unique_inverse(theta):
            # a dynamic-Hedstrom loss whose force falls with speed has no unique inverse: the
            # simulation would be an accident of the solver's guess.  Such a point is outside the
            # model; it costs 100x the start (a wall the trust region backs away from), and is never
            # simulated.  The start itself is always inside (checked below).
            return WALL_FACTOR * start_residual, None
        models = [from_theta(theta)]
        signs = []
        if with_jacobian:
            for j in range(len(slots)):
                # one-sided differences step away from the wall when the forward point is beyond it
                # (a zero column, no information, if both are: the wall is never simulated)
                shifted = theta.copy()
                for sign in (1.0, -1.0, 0.0):
                    shifted[j] = theta[j] + sign * steps_fd[j]
                    if sign == 0.0 or unique_inverse(shifted):
                        break
                signs.append(sign)
                models.append(from_theta(shifted))
        residual_parts, jacobian_parts = [], []
        for p in fit_set:
            forces = p.simulate_forces(models, threads=threads, context=context)
            measured = p.recording.force_N[p.mask]
            w = weights[p.name]
            part = (forces[0][p.mask] - measured) * w
            residual_parts.append(part - part.mean() if force_offsets else part)
            if with_jacobian:
                columns = np.column_stack([(forces[j + 1][p.mask] - forces[0][p.mask]) * w / (signs[j] * steps_fd[j] or 1.0)
                                           for j in range(len(slots))])
                jacobian_parts.append(columns - columns.mean(axis=0) if force_offsets else columns)
        counter["nfev"] += 1
        residual = np.concatenate(residual_parts)
        jacobian = np.vstack(jacobian_parts) if with_jacobian else None
        cache.clear()
        cache[key] = (residual, jacobian)
        if progress:
            print(f"\rfit: evaluation {counter['nfev']}, cost {0.5 * residual @ residual:.6g}   ", end="", file=sys.stderr, flush=True)
        return residual, jacobian

    if not unique_inverse(theta0):
        raise InputError("the start makes the damper force fall with velocity (dynamic-Hedstrom loss too large): "
                         "the inverse damper function is not unique", key="start")
    start_residual = evaluate(theta0, False)[0]
    # parameters whose error is not smooth (see Parameter.scan): start from the best of their scan values.
    # With the base held where the baseline left it, an effect the base partly absorbed looks smaller
    # than it is (a thermal drift's falling viscosity is offset by a stronger yield), so the scan values
    # that look best once the base re-tunes to first order (the residual with the base directions
    # projected out) are also tried with that re-tuning applied (one Gauss-Newton step of the base):
    # the start is the candidate of lowest *actual* cost, never a linear prediction.
    base_columns = [j for j, slot in enumerate(slots) if slot[0] is None]
    base_jacobian = None
    for j, (effect_name, name, _, _, _) in enumerate(slots):
        if effect_name is None:
            continue
        parameter = next(p_ for p_ in effects_registry.get(effect_name).parameters if p_.name == name)
        if not parameter.scan:
            continue
        if base_jacobian is None and base_columns:
            base_jacobian = evaluate(theta0, True)[1][:, base_columns]
            projector, _ = np.linalg.qr(base_jacobian)
        candidates = []
        for value in parameter.scan:
            trial = theta0.copy()
            trial[j] = min(max(value, lower[j]), upper[j])
            scan_residual = evaluate(trial, False)[0]
            predicted = scan_residual - projector @ (projector.T @ scan_residual) if base_columns else scan_residual
            candidates.append((float(scan_residual @ scan_residual), float(predicted @ predicted), trial, scan_residual))
        best_cost, _, best_theta, _ = min(candidates, key=lambda c: c[0])
        for _, _, trial, scan_residual in sorted(candidates, key=lambda c: c[1])[:SCAN_RETUNED if base_columns else 0]:
            retuned = trial.copy()
            step = np.linalg.lstsq(base_jacobian, -scan_residual, rcond=None)[0]
            retuned[base_columns] = np.clip(trial[base_columns] + step, lower[base_columns], upper[base_columns])
            residual_retuned = evaluate(retuned, False)[0]
            cost = float(residual_retuned @ residual_retuned)
            if cost < best_cost:
                best_cost, best_theta = cost, retuned
        theta0 = best_theta
        say(f"scan of {effect_name}.{name}: start at {theta0[j]:.4g}")

    solution = least_squares(lambda th: evaluate(th, False)[0], theta0, jac=lambda th: evaluate(th, True)[1],
                             bounds=(lower, upper), method="trf", x_scale="jac", max_nfev=max_nfev,
                             xtol=1e-8, ftol=1e-8, gtol=1e-8)
    if progress:
        print(file=sys.stderr)
    fitted, fitted_effects = from_theta(solution.x)
    residual, jacobian = evaluate(solution.x, True)
    n = residual.size
    p_count = len(slots) + (len(fit_set) if force_offsets else 0)
    ssr = float(residual @ residual)
    dof = max(n - p_count, 1)
    try:
        covariance = np.linalg.inv(jacobian.T @ jacobian) * ssr / dof
        theta_err = np.sqrt(np.clip(np.diag(covariance), 0, None))
    except np.linalg.LinAlgError:
        theta_err = np.full(p_count, np.nan)
    value_err = {}
    effect_err = {}
    for j, (effect_name, name, log, _, _) in enumerate(slots):
        if effect_name is None:
            value_err[name] = theta_err[j] * getattr(fitted, name) if log else theta_err[j]
        else:
            effect_err[f"effects.{effect_name}.{name}"] = float(theta_err[j])

    forces = {}
    offsets = {}
    per = {}
    pooled = {"fit": [0.0, 0.0], "holdout": [0.0, 0.0]}
    for p in prepared:
        model = p.simulate_forces([(fitted, fitted_effects)], threads=threads, context=context)[0]
        measured = p.recording.force_N[p.mask]
        # a hold-out recording's offset is its own transducer zero, like the fit recordings'
        if force_offsets:
            offsets[p.name] = float(np.mean(measured - model[p.mask]))
            model = model + offsets[p.name]
        forces[p.name] = model
        per[p.name] = nrmse(measured, model[p.mask])
        bucket = pooled["holdout" if p.name in holdout else "fit"]
        bucket[0] += float(np.sum((measured - model[p.mask]) ** 2))
        bucket[1] += float(np.sum(measured**2))

    def pooled_nrmse(bucket):
        return math.sqrt(bucket[0] / bucket[1]) if bucket[1] > 0 else float("nan")

    fitted_config = config_with_damper(config, fitted)
    params = _config_params(config, fitted)
    keys = LUMPED_KEYS if config.form == "lumped" else FULL_KEYS
    stderr = {}
    for name in free:
        key = keys[name]
        if config.form == "full" and name in ("damping_N_s_m", "yield_force_coeff_N"):
            stderr[key] = value_err[name] / getattr(fitted, name) * params[key]
        else:
            stderr[key] = value_err[name]
    for effect_name, values in fitted_effects.items():
        for name, value in values.items():
            params[f"effects.{effect_name}.{name}"] = float(value)
    stderr.update(effect_err)
    return FitResult(
        params=params,
        stderr=stderr,
        damper=fitted,
        config=fitted_config,
        nrmse=per,
        nrmse_fit=pooled_nrmse(pooled["fit"]),
        nrmse_holdout=pooled_nrmse(pooled["holdout"]),
        holdout=list(holdout),
        aic=n * math.log(ssr / n) + 2 * p_count,
        bic=n * math.log(ssr / n) + p_count * math.log(n),
        nfev=int(solution.nfev),
        free=free,
        steps=steps,
        startup_s={p.name: p.startup_s for p in prepared},
        forces=forces,
        elapsed_s=time.perf_counter() - started,
        effects=fitted_effects,
        n_samples=n,
        ssr=ssr,
        force_offsets_N=offsets,
    )
