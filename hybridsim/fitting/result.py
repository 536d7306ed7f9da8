"""The outcome of a calibration, computing its own statistics, and the config form of a fitted model.

:meth:`FitResult.from_solution` predicts every recording (fit and hold-out) with
the fitted model, fits each recording's load-cell offset as its mean residual,
and computes the per-recording and pooled NRMSE, the standard errors in the
config's own keys, AIC and BIC.  The effects stay structured
(:attr:`FitResult.effects`, :attr:`FitResult.effect_stderr`); only ``params``
and ``stderr`` -- the ``fit.json`` contract -- name them with dotted keys
``effects.NAME.PARAMETER``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hybridsim.fitting.parameters import LUMPED_KEYS, model_of
from hybridsim.fitting.preparation import nrmse
from hybridsim.model.config import RigConfig
from hybridsim.model.params import DamperParameters

#: Config keys of the base parameters in a full (physical) config.
FULL_KEYS = {
    "damping_N_s_m": "fluid.viscosity_Pa_s",
    "yield_force_coeff_N": "fluid.yield_coeff_Pa",
    "yield_exponent": "fluid.yield_exponent",
    "stiffness_N_m": "model.stiffness_N_m",
    "mass_kg": "model.mass_kg",
}
#: Base parameters a full config holds through a geometry factor (viscosity, yield stress coefficient).
GEOMETRY_SCALED = ("damping_N_s_m", "yield_force_coeff_N")

#: ``fit.json`` key -> FitResult attribute, in the file's order (docs/design.md, fit.json).
JSON_FIELDS = {
    "params": "params", "stderr": "stderr", "nrmse": "nrmse", "nrmse_fit": "nrmse_fit",
    "nrmse_holdout": "nrmse_holdout", "holdout": "holdout", "aic": "aic", "bic": "bic", "nfev": "nfev",
    "free": "free_keys", "updating_steps": "steps", "startup_window_s": "startup_s",
    "force_offsets_N": "force_offsets_N", "elapsed_s": "elapsed_s",
}


def config_params(config, damper):
    """Config keys -> values for a lumped damper, in the config's own form."""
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
    values = config_params(config, damper)
    if config.form == "lumped":
        return replace(config, lumped=damper)
    geometry = config.geometry.replace(
        viscosity_Pa_s=values["fluid.viscosity_Pa_s"], yield_coeff_Pa=values["fluid.yield_coeff_Pa"],
        yield_exponent=values["fluid.yield_exponent"], stiffness_N_m=values["model.stiffness_N_m"],
        mass_kg=values["model.mass_kg"],
    )
    return replace(config, geometry=geometry)


def config_stderr(config, damper, base_stderr, params):
    """Standard errors of the base parameters ``{name: error}`` under the config's keys.

    A full config's viscosity and yield coefficient are the lumped values over a
    geometry factor: their errors scale by the same factor (``params`` holds the values).
    """
    keys = LUMPED_KEYS if config.form == "lumped" else FULL_KEYS
    stderr = {}
    for name, error in base_stderr.items():
        key = keys[name]
        if config.form == "full" and name in GEOMETRY_SCALED:
            stderr[key] = error / getattr(damper, name) * params[key]
        else:
            stderr[key] = error
    return stderr


def dotted(effects):
    """``{effect: {parameter: value}}`` as the ``fit.json`` keys ``effects.NAME.PARAMETER``."""
    return {f"effects.{name}.{parameter}": float(value) for name, values in effects.items()
            for parameter, value in values.items()}


@dataclass(frozen=True)
class Prediction:
    """The fitted model on every recording: forces, offsets, NRMSE per recording and pooled."""

    forces: dict
    offsets: dict
    nrmse: dict
    nrmse_fit: float
    nrmse_holdout: float

    @classmethod
    def of(cls, model, prepared, holdout, *, force_offsets, threads=None, context=None):
        """Simulate ``model = (damper, effects)`` on each prepared recording; pool fit and hold-out apart.

        Pooled NRMSE: ``sqrt(sum r^2 / sum F^2)`` over the group's samples.
        """
        forces, offsets, per = {}, {}, {}
        pooled = {"fit": [0.0, 0.0], "holdout": [0.0, 0.0]}
        for p in prepared:
            force = p.simulate_forces([model], threads=threads, context=context)[0]
            measured = p.measured_N
            # a hold-out recording's offset is its own transducer zero, like the fit recordings'
            if force_offsets:
                offsets[p.name] = float(np.mean(measured - force[p.mask]))
                force = force + offsets[p.name]
            forces[p.name] = force
            per[p.name] = nrmse(measured, force[p.mask])
            bucket = pooled["holdout" if p.name in holdout else "fit"]
            bucket[0] += float(np.sum((measured - force[p.mask]) ** 2))
            bucket[1] += float(np.sum(measured**2))
        fit, held = (math.sqrt(b[0] / b[1]) if b[1] > 0 else float("nan") for b in (pooled["fit"], pooled["holdout"]))
        return cls(forces=forces, offsets=offsets, nrmse=per, nrmse_fit=fit, nrmse_holdout=held)


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`hybridsim.fitting.calibration.fit_recordings` (lmfit-like).

    Attributes
    ----------
    params, stderr : dict
        Fitted values and standard errors keyed by dotted config keys (effects as
        ``effects.NAME.PARAMETER``): the ``fit.json`` form.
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
    elapsed_s : float
    effects : dict
        The fitted effects ``{name: {parameter: value}}`` (fixed and held parameters included).
    n_samples : int
        Residual samples of the fit.
    ssr : float
        Sum of squared weighted residuals.
    force_offsets_N : dict
        Fitted load-cell zero offset per recording, N (empty when not fitted).
    effect_stderr : dict
        Standard errors of the fitted effect parameters ``{name: {parameter: error}}`` (none for a fixed
        parameter, or one the form the fit chose does not use).
    n_varying : int
        Model parameters the fit varied (base and effect; the load-cell offsets not counted).
    stopped_early : bool
        A ``stop`` rule ended the least-squares fit before it converged (the values are where it stopped).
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
    effect_stderr: dict = field(default_factory=dict)
    n_varying: int = 0
    stopped_early: bool = False

    @classmethod
    def from_solution(cls, solution, parameters, damper, *, config, prepared, holdout, force_offsets, free, steps,
                      threads=None, context=None):
        """The result of a solved fit, its statistics computed here.

        Parameters
        ----------
        solution : Solution
        parameters : Parameters
            The set at the start; the solution's vector gives the fitted values.
        damper : DamperParameters
            The base fields the set does not hold.
        config : RigConfig
            The nominal config (its form decides the keys).
        prepared : list of PreparedRecording
            Every recording, fit and hold-out.
        holdout : list of str
        force_offsets : bool
        free : list of str
        steps : dict
        """
        fitted = parameters.with_vector(solution.vector)
        fitted_damper, fitted_effects = model_of(fitted, damper)
        prediction = Prediction.of((fitted_damper, fitted_effects), prepared, holdout, force_offsets=force_offsets,
                                   threads=threads, context=context)
        fitted_recordings = sum(1 for p in prepared if p.name not in holdout)
        n_parameters = len(fitted.varying) + (fitted_recordings if force_offsets else 0)
        errors = fitted.stderr(solution.stderr(n_parameters))
        effect_stderr = {}
        for (effect, name), error in errors.items():
            if effect is not None:
                effect_stderr.setdefault(effect, {})[name] = float(error)
        params = config_params(config, fitted_damper)
        stderr = config_stderr(config, fitted_damper, {name: e for (effect, name), e in errors.items() if effect is None},
                               params)
        n, ssr = solution.residual.size, solution.ssr
        return cls(
            params={**params, **dotted(fitted_effects)}, stderr={**stderr, **dotted(effect_stderr)},
            damper=fitted_damper, config=config_with_damper(config, fitted_damper), nrmse=prediction.nrmse,
            nrmse_fit=prediction.nrmse_fit, nrmse_holdout=prediction.nrmse_holdout, holdout=list(holdout),
            aic=n * math.log(ssr / n) + 2 * n_parameters, bic=n * math.log(ssr / n) + n_parameters * math.log(n),
            nfev=solution.nfev, free=list(free), steps=steps, startup_s={p.name: p.startup_s for p in prepared},
            forces=prediction.forces, effects=fitted_effects, n_samples=n, ssr=ssr,
            force_offsets_N=prediction.offsets, effect_stderr=effect_stderr, n_varying=len(fitted.varying),
            stopped_early=solution.stopped_early,
        )

    @property
    def free_keys(self):
        """The free base parameters as lumped config keys."""
        return [LUMPED_KEYS[name] for name in self.free]

    def summary(self):
        """Values, errors and NRMSE (the part of a fit a diagnosis report repeats)."""
        return {"params": self.params, "stderr": self.stderr, "nrmse_fit": self.nrmse_fit,
                "nrmse_holdout": self.nrmse_holdout, "nrmse": self.nrmse}

    def to_json(self):
        """The ``fit.json`` mapping (docs/design.md, fit.json)."""
        return {key: getattr(self, attribute) for key, attribute in JSON_FIELDS.items()}
