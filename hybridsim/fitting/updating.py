"""The seed's updating procedure (seed section 7): one function per step, each reported.

1. :func:`viscosity_from_zero_field` -- a straight line through the zero-field
   force/velocity response; its slope is the damping ``c`` (so the viscosity).
2. :func:`stiffness_from_flow_reversal` -- the force/displacement slope just
   after each piston reversal, where the damper is locked and the spring is
   on its ``2 k`` branch.
3. :func:`yield_by_error` -- per control level the yield force that minimises
   the force error, then the yield law through those levels.

:func:`updating_procedure` runs the three in order, each starting from the
last one's model; its result is the start of the joint fit
(:mod:`hybridsim.fitting.calibration`).
"""

from __future__ import annotations

import math

import numpy as np

from hybridsim.fitting.preparation import nonzero_control_levels, nrmse


def viscosity_from_zero_field(prepared):
    """Step 1: damping ``c`` from a straight line through the zero-field force/velocity response.

    Returns
    -------
    dict or None
        ``damping_N_s_m`` (the slope), ``intercept_N``, ``r_squared``, ``recordings``;
        None when no recording is at zero field.
    """
    chosen = [p for p in prepared if p.control_level == 0.0]
    if not chosen:
        return None
    velocity = np.concatenate([p.motion.v_m_s[p.mask] for p in chosen])
    force = np.concatenate([p.measured_N for p in chosen])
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
        level = p.control_level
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
        level = p.control_level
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
                measured = p.measured_N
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


def updating_procedure(fit_set, damper, *, force_offsets=True, say=None):
    """The three updating steps in order, each from the model the last one left.

    Parameters
    ----------
    fit_set : list of PreparedRecording
        The recordings fitted (never the hold-out ones).
    damper : DamperParameters
        The nominal model.
    force_offsets : bool
        Whether the yield step removes each recording's mean force error (a load-cell offset).
    say : callable, optional
        Progress reporter, ``say(text)``.

    Returns
    -------
    damper : DamperParameters
        The updated model.
    steps : dict
        ``viscosity``, ``stiffness``, ``yield``: each step's report (None where a step found nothing to use).
    """
    say = say or (lambda text: None)
    steps = {}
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
    step = yield_by_error(fit_set, damper, exponent_free=len(nonzero_control_levels(fit_set)) >= 2,
                          force_offsets=force_offsets)
    steps["yield"] = step
    damper = damper.replace(yield_force_coeff_N=step["yield_force_coeff_N"], yield_exponent=step["yield_exponent"])
    say(f"step 3, yield: coeff {step['yield_force_coeff_N']:.4g} N, exponent {step['yield_exponent']:.3g}")
    return damper, steps
