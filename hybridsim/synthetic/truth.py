"""The true damper of the proof: an independent simulator, its concealed effects, and drawn test plans.

The proof of the diagnosis (``hybridsim prove``) is only as good as its data.
This module makes recording sets whose physics is written here alone: it
imports none of the package's kernels, effect force laws or valve functions
(:mod:`hybridsim.synthetic.truth_kernel` integrates it), the concealed effects
have forms that differ from the catalogue's, and the sample rates, time stamps,
test plans and noise are drawn from a seed.

Entry points
------------
:func:`draw_set`
    A whole recording set from a seed: recordings and the truth dict.
:func:`write_truth_set`
    The same, written as a folder of recordings plus ``config.toml``, and the
    truth JSON beside it.
:func:`simulate_truth`
    One test of a :class:`TruthModel`, noise-free, at chosen sample times.

The base model is the massless seed model in its inverse-function form
(docs/design.md sections 2-3); the effects are frozen dataclasses with SI units
in their field names (:data:`EFFECT_KINDS`).  Each names the catalogue answer a
correct diagnosis gives (``catalogue_name``; ``"discovered"`` for the effects
outside the catalogue).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import ClassVar

import numpy as np

from hybridsim.errors import InputError
from hybridsim.synthetic import truth_kernel as kernel

#: Largest RK4 step, s.  The step is the sample interval cut into equal pieces no longer than this.
#: With k / c up to ~1e3 1/s, k dt / c <= 0.02 -- far inside RK4's stability limit (2.785 on the
#: negative real axis; the package refuses beyond 2.5) -- and the measured discretisation error
#: of the force is below 1e-6 of the peak (tests/test_truth.py), 1e-4 of the weakest noise drawn.
MAX_STEP_S = 1e-5
#: RK4 stability bound on k dt / c_min that a run must meet (checked after the run with the smallest damping seen).
STABILITY_LIMIT = 2.5

SAMPLE_RATES_HZ = (500.0, 1000.0, 1024.0, 2000.0, 2500.0, 5000.0)
TIME_DECIMALS = (3, 4, 5, 6, 7)
FORCE_FULL_SCALE_N = 1e4
DISPLACEMENT_FULL_SCALE_M = 0.02
CONVERTER_BITS = 16
MIN_SWITCH_INTERVAL_S = 0.02
#: Largest omega dt of the valve mass's ringing: RK4's phase error per step is ~(omega dt)^5 / 120, 3e-6 at 0.2.
RING_STEP_LIMIT = 0.2


def _require(condition, kind, name, text):
    if not condition:
        raise InputError(text, key=f"{kind}.{name}")


def _positive(effect, *names):
    for name in names:
        value = getattr(effect, name)
        _require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0, effect.kind, name,
                 f"must be finite and > 0, got {value!r}")


# --- the base model --------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrueBase:
    """The true damper's seed-model parameters (SI).

    Attributes
    ----------
    damping_N_s_m : float
        Newtonian damping ``c`` (zero-field slope).
    stiffness_N_m : float
        ``k`` of one fluid column (the locked damper is ``2 k`` stiff).
    yield_force_coeff_N : float
        ``F_y = coeff * |E / (1 kV/mm)|^exponent``.
    yield_exponent : float
    mass_kg : float
        Fluid mass lumped at the piston head.
    """

    damping_N_s_m: float
    stiffness_N_m: float
    yield_force_coeff_N: float
    yield_exponent: float
    mass_kg: float

    kind: ClassVar[str] = "base"

    def __post_init__(self):
        _positive(self, "damping_N_s_m", "stiffness_N_m", "yield_exponent")
        for name in ("yield_force_coeff_N", "mass_kg"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value >= 0.0, "base", name, f"must be finite and >= 0, got {value!r}")

    @classmethod
    def from_damper(cls, damper):
        """From a :class:`hybridsim.model.params.DamperParameters` (its Hedstrom fields are not used)."""
        return cls(damping_N_s_m=damper.damping_N_s_m, stiffness_N_m=damper.stiffness_N_m,
                   yield_force_coeff_N=damper.yield_force_coeff_N, yield_exponent=damper.yield_exponent,
                   mass_kg=damper.mass_kg)

    def yield_force(self, field_kV_mm):
        """``F_y`` (N) at field ``field_kV_mm`` (scalar or array)."""
        return self.yield_force_coeff_N * np.abs(field_kV_mm) ** self.yield_exponent


# --- concealed effects ------------------------------------------------------------------------------


class _Effect:
    """Shared behaviour of the concealed effects (frozen dataclasses with SI units in their field names).

    Class attributes: ``kind`` (the truth's name), ``catalogue_name`` (what a
    correct diagnosis names), ``slots`` (field -> kernel parameter slot, for the
    effects the integrator carries), ``catalogue_size`` (the catalogue's size
    parameter and the field nearest to it in meaning: the forms differ, so the
    two are comparable only roughly; empty outside the catalogue).  Every field
    must be finite and > 0 unless a subclass's ``_check`` says otherwise.
    """

    kind: ClassVar[str]
    catalogue_name: ClassVar[str]
    catalogue_size: ClassVar[tuple] = ()
    slots: ClassVar[dict] = {}
    signed: ClassVar[tuple] = ()

    def __post_init__(self):
        _positive(self, *[f.name for f in fields(self) if f.name not in self.signed])
        self._check()

    def _check(self):
        pass

    def fill(self, params):
        """Write this effect's kernel parameters into ``params`` (shape (N_PARAMS,))."""
        for name, slot in self.slots.items():
            params[slot] = getattr(self, name)


@dataclass(frozen=True)
class StribeckFriction(_Effect):
    """Seal friction with a Stribeck peak: ``(F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_r)`` on the piston speed."""

    coulomb_force_N: float
    static_force_N: float
    stribeck_speed_m_s: float
    regularising_speed_m_s: float

    kind: ClassVar[str] = "stribeck_friction"
    catalogue_name: ClassVar[str] = "seal_friction"
    catalogue_size: ClassVar[tuple] = ("friction_force_N", "coulomb_force_N")

    def _check(self):
        _require(self.static_force_N >= self.coulomb_force_N, self.kind, "static_force_N",
                 "the static (breakaway) force must be at least the Coulomb force")

    def force_N(self, piston_m, piston_velocity_m_s):
        """Friction force (N) at piston positions and velocities (arrays)."""
        v = piston_velocity_m_s
        level = self.coulomb_force_N + (self.static_force_N - self.coulomb_force_N) * np.exp(-(v / self.stribeck_speed_m_s) ** 2)
        return level * np.tanh(v / self.regularising_speed_m_s)


@dataclass(frozen=True)
class SlewLimitedFieldLag(_Effect):
    """The yield force follows its command through a lag with a slew-rate limit: ``F_y' = clip((F_cmd - F_y) / tau, -S, S)``."""

    time_constant_s: float
    slew_rate_N_per_s: float

    kind: ClassVar[str] = "slew_limited_field_lag"
    catalogue_name: ClassVar[str] = "field_lag"
    catalogue_size: ClassVar[tuple] = ("time_constant_s", "time_constant_s")
    slots: ClassVar[dict] = {"time_constant_s": kernel.P_LAG_TIME, "slew_rate_N_per_s": kernel.P_LAG_SLEW}


@dataclass(frozen=True)
class PolytropicAir(_Effect):
    """Entrained gas compressed exactly polytropically: column extension ``f (1 - phi) / k + phi V_c / A (1 - (p0 / (p0 + f / A))^(1/n))``.

    ``bladder_pressure_Pa`` is absolute.
    """

    gas_fraction: float
    polytropic_exponent: float
    bladder_pressure_Pa: float
    area_m2: float
    column_m3: float

    kind: ClassVar[str] = "polytropic_air"
    catalogue_name: ClassVar[str] = "entrained_air"
    catalogue_size: ClassVar[tuple] = ("gas_fraction", "gas_fraction")
    slots: ClassVar[dict] = {"gas_fraction": kernel.P_AIR_FRACTION, "polytropic_exponent": kernel.P_AIR_EXPONENT,
                             "bladder_pressure_Pa": kernel.P_AIR_PRESSURE, "area_m2": kernel.P_AIR_AREA,
                             "column_m3": kernel.P_AIR_COLUMN}

    def _check(self):
        _require(self.gas_fraction < 0.5, self.kind, "gas_fraction", f"must be < 0.5, got {self.gas_fraction}")
        _require(1.0 <= self.polytropic_exponent <= 1.67, self.kind, "polytropic_exponent",
                 f"must be in [1, 1.67] (isothermal to monatomic adiabatic), got {self.polytropic_exponent}")


@dataclass(frozen=True)
class TwoNodeThermal(_Effect):
    """Heating along a fluid-housing-ambient path; ``c = c0 exp(-b theta_f)`` with ``theta_f`` the fluid's temperature rise."""

    viscosity_temperature_coeff_per_K: float
    fluid_heat_capacity_J_per_K: float
    housing_heat_capacity_J_per_K: float
    fluid_housing_conductance_W_per_K: float
    housing_ambient_conductance_W_per_K: float

    kind: ClassVar[str] = "two_node_thermal"
    catalogue_name: ClassVar[str] = "thermal_drift"
    catalogue_size: ClassVar[tuple] = ("viscosity_temperature_coeff_per_K", "viscosity_temperature_coeff_per_K")
    slots: ClassVar[dict] = {"viscosity_temperature_coeff_per_K": kernel.P_THERMAL_COEFF,
                             "fluid_heat_capacity_J_per_K": kernel.P_FLUID_CAPACITY,
                             "housing_heat_capacity_J_per_K": kernel.P_HOUSING_CAPACITY,
                             "fluid_housing_conductance_W_per_K": kernel.P_FLUID_HOUSING,
                             "housing_ambient_conductance_W_per_K": kernel.P_HOUSING_AMBIENT}


@dataclass(frozen=True)
class ExponentialYieldLoss(_Effect):
    """Flow breaks the chains: ``F_y,eff(u) = F_y (1 - d (1 - exp(-|u| / u_c)))`` in the forward cubic."""

    yield_loss_fraction: float
    transition_speed_m_s: float

    kind: ClassVar[str] = "exponential_yield_loss"
    catalogue_name: ClassVar[str] = "flow_yield_loss"
    catalogue_size: ClassVar[tuple] = ("yield_loss_fraction", "yield_loss_fraction")
    slots: ClassVar[dict] = {"yield_loss_fraction": kernel.P_LOSS_FRACTION, "transition_speed_m_s": kernel.P_LOSS_SPEED}

    def _check(self):
        _require(self.yield_loss_fraction < 1.0, self.kind, "yield_loss_fraction", f"must be < 1, got {self.yield_loss_fraction}")


@dataclass(frozen=True)
class ChannelDelay(_Effect):
    """The recorded force is the damper's force ``delay_s`` earlier: ``F_rec(t) = F(t - delay)`` (applied by :func:`simulate_truth`)."""

    delay_s: float

    kind: ClassVar[str] = "channel_delay"
    catalogue_name: ClassVar[str] = "channel_skew"
    catalogue_size: ClassVar[tuple] = ("delay_s", "delay_s")
    signed: ClassVar[tuple] = ("delay_s",)

    def _check(self):
        _require(math.isfinite(self.delay_s) and self.delay_s != 0.0 and abs(self.delay_s) <= 0.05, self.kind, "delay_s",
                 f"must be non-zero and within +-50 ms, got {self.delay_s!r}")


@dataclass(frozen=True)
class SplitFluidMass(_Effect):
    """The fluid's mass in two parts: a port mass on the piston and a valve mass behind a compliance.

    The port mass is the base's ``mass_kg`` (it moves with the piston).  The
    valve mass ``m_v`` at ``y`` is joined to the piston by a linear compliance
    ``k_j`` (a share of the column's) with a small loss ``c_j``, and drives the
    column spring: ``m_v y'' = k_j (x_p - y) + c_j (v_p - y') - kappa(y - x1)``;
    the rod carries ``m a_p + k_j (x_p - y) + c_j (v_p - y')``.  The catalogue's
    ``fluid_inertia`` puts one mass between the spring and the valve instead.
    """

    valve_mass_kg: float
    joint_stiffness_N_m: float
    joint_damping_N_s_m: float

    kind: ClassVar[str] = "split_fluid_mass"
    catalogue_name: ClassVar[str] = "fluid_inertia"
    catalogue_size: ClassVar[tuple] = ("fluid_mass_kg", "valve_mass_kg")
    slots: ClassVar[dict] = {"valve_mass_kg": kernel.P_SPLIT_MASS, "joint_stiffness_N_m": kernel.P_SPLIT_STIFFNESS,
                             "joint_damping_N_s_m": kernel.P_SPLIT_DAMPING}

    def ring_rate_rad_s(self, stiffness_N_m):
        """Angular frequency of the valve mass against the joint and the locked column spring (``2 k``), rad/s."""
        return math.sqrt((self.joint_stiffness_N_m + 2.0 * stiffness_N_m) / self.valve_mass_kg)


@dataclass(frozen=True)
class FreePlay(_Effect):
    """Backlash in the linkage: the piston follows the rod through a play operator of total gap ``gap_m``.

    The piston stays while ``|x - x_p| < g / 2`` and follows beyond (``a_p = a``
    while following, 0 in the gap: the impact at engagement is not modelled).
    This is a kinematic play: the piston is taken to be held while the rod
    crosses the gap.  Outside the catalogue.
    """

    gap_m: float

    kind: ClassVar[str] = "free_play"
    catalogue_name: ClassVar[str] = "discovered"
    slots: ClassVar[dict] = {"gap_m": kernel.P_GAP}


@dataclass(frozen=True)
class StrokeEndFriction(_Effect):
    """Friction rising toward the stroke ends: ``F_e (|x_p| / X_end)^p tanh(v_p / v_r)``.  Outside the catalogue."""

    end_force_N: float
    stroke_end_m: float
    exponent: float
    regularising_speed_m_s: float

    kind: ClassVar[str] = "stroke_end_friction"
    catalogue_name: ClassVar[str] = "discovered"

    def force_N(self, piston_m, piston_velocity_m_s):
        """Friction force (N) at piston positions and velocities (arrays)."""
        return (self.end_force_N * (np.abs(piston_m) / self.stroke_end_m) ** self.exponent
                * np.tanh(piston_velocity_m_s / self.regularising_speed_m_s))


EFFECT_KINDS = {cls.kind: cls for cls in (StribeckFriction, SlewLimitedFieldLag, PolytropicAir, TwoNodeThermal,
                                          ExponentialYieldLoss, ChannelDelay, FreePlay, StrokeEndFriction,
                                          SplitFluidMass)}

#: Pairs that occur together on real rigs (drawn when a set conceals two effects).
EFFECT_PAIRS = (
    ("slew_limited_field_lag", "two_node_thermal"),
    ("polytropic_air", "stribeck_friction"),
    ("stribeck_friction", "two_node_thermal"),
    ("slew_limited_field_lag", "polytropic_air"),
    ("channel_delay", "stribeck_friction"),
    ("exponential_yield_loss", "two_node_thermal"),
    ("slew_limited_field_lag", "stribeck_friction"),
    ("polytropic_air", "two_node_thermal"),
    ("free_play", "stribeck_friction"),
    ("split_fluid_mass", "polytropic_air"),
)


def _effect_record(effect):
    record = {"kind": effect.kind, "catalogue_name": effect.catalogue_name, "params": asdict(effect)}
    if effect.catalogue_size:
        name, own = effect.catalogue_size
        record["catalogue_size"] = {"parameter": name, "true_value": getattr(effect, own)}
    return record


@dataclass(frozen=True)
class TruthModel:
    """The true damper: a base and at most one effect of each kind.

    Attributes
    ----------
    base : TrueBase
    effects : tuple
        Effect instances from :data:`EFFECT_KINDS`.
    """

    base: TrueBase
    effects: tuple = ()

    def __post_init__(self):
        if not isinstance(self.base, TrueBase):
            raise InputError(f"base must be a TrueBase, got {type(self.base).__name__}", key="base")
        object.__setattr__(self, "effects", tuple(self.effects))
        kinds = [getattr(e, "kind", None) for e in self.effects]
        for effect, kind in zip(self.effects, kinds):
            if EFFECT_KINDS.get(kind) is not type(effect):
                raise InputError(f"unknown effect {effect!r} (known: {', '.join(EFFECT_KINDS)})", key="effects")
        if len(set(kinds)) != len(kinds):
            raise InputError("an effect kind appears twice", key="effects")
        if "split_fluid_mass" in kinds and "free_play" in kinds:
            # the joint's loss needs the piston's velocity, which the play operator makes a step function
            raise InputError("a split fluid mass and free play are not simulated together", key="effects")

    def effect(self, kind):
        """The effect of ``kind``, or None."""
        return next((e for e in self.effects if e.kind == kind), None)

    @property
    def expected_names(self):
        """What a correct diagnosis names: catalogue names, ``"discovered"`` for out-of-catalogue effects."""
        return sorted({e.catalogue_name for e in self.effects})

    def kernel_parameters(self):
        """The kernel's parameter array without the motion slots."""
        params = np.zeros(kernel.N_PARAMS)
        params[kernel.P_DAMPING] = self.base.damping_N_s_m
        params[kernel.P_STIFFNESS] = self.base.stiffness_N_m
        params[kernel.P_MASS] = self.base.mass_kg
        params[kernel.P_LOSS_SPEED] = 1.0
        for effect in self.effects:
            effect.fill(params)
        return params

    def output_force_N(self, piston_m, piston_velocity_m_s):
        """The friction forces in parallel with the damper (N)."""
        total = np.zeros_like(np.asarray(piston_m, dtype=float))
        for effect in self.effects:
            if hasattr(effect, "force_N"):
                total = total + effect.force_N(piston_m, piston_velocity_m_s)
        return total

    def smallest_slope_N_s_m(self, field_max_kV_mm, speed_max_m_s, *, damping_N_s_m=None):
        """The smallest slope of chi up to ``speed_max_m_s`` at the largest field, N s/m.

        ``damping_N_s_m`` replaces the base damping (a warmed fluid's is lower,
        and a lower damping lets the loss pull chi down more easily).

        Raises
        ------
        InputError
            When the flow-yield loss makes chi fall somewhere (its inverse would not be unique).
        """
        loss = self.effect("exponential_yield_loss")
        if loss is None:
            return self.base.damping_N_s_m if damping_N_s_m is None else damping_N_s_m
        damping = self.base.damping_N_s_m if damping_N_s_m is None else damping_N_s_m
        yield_force = float(self.base.yield_force(field_max_kV_mm))
        speeds = np.unique(np.concatenate([np.linspace(0.0, speed_max_m_s, 4001), np.geomspace(1e-6, speed_max_m_s, 400)]))
        forces = np.array([kernel.damper_forward(u, yield_force, damping, loss.yield_loss_fraction, loss.transition_speed_m_s)
                           for u in speeds])
        slopes = np.diff(forces) / np.diff(speeds)
        if not np.all(slopes > 0.0):
            where = speeds[int(np.argmin(slopes))]
            raise InputError(
                f"the yield loss d = {loss.yield_loss_fraction:g} at u_c = {loss.transition_speed_m_s:g} m/s makes the "
                f"damper force fall with speed near {where:.3g} m/s at {field_max_kV_mm:g} kV/mm (c = {damping:.4g} N s/m): "
                "the massless model's velocity would not be unique; lower d or raise u_c",
                key="exponential_yield_loss.yield_loss_fraction")
        return float(slopes.min())


# --- tests and plans ---------------------------------------------------------------------------


@dataclass(frozen=True)
class TestSpec:
    """One sinusoidal test with a right-continuous field schedule.

    Attributes
    ----------
    name : str
        File name of the recording.
    frequency_Hz, amplitude_m, phase_rad : float
        The rod motion ``amplitude sin(2 pi f t + phase)``.
    duration_s : float
    switch_times_s, field_kV_mm : tuple of float
        The field ``field_kV_mm[i]`` holds from ``switch_times_s[i]`` on; the first time is 0.
    """

    __test__ = False  # not a pytest class

    name: str
    frequency_Hz: float
    amplitude_m: float
    phase_rad: float
    duration_s: float
    switch_times_s: tuple = (0.0,)
    field_kV_mm: tuple = (0.0,)

    def __post_init__(self):
        key = f"test {self.name}"
        if not (self.frequency_Hz > 0.0 and self.amplitude_m > 0.0 and self.duration_s > 0.0):
            raise InputError("frequency, amplitude and duration must be > 0", key=key)
        times = np.asarray(self.switch_times_s, dtype=float)
        if times.size == 0 or times.size != len(self.field_kV_mm) or times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise InputError("switch times must start at 0, increase, and match the field values", key=key)
        object.__setattr__(self, "switch_times_s", tuple(float(t) for t in times))
        object.__setattr__(self, "field_kV_mm", tuple(float(v) for v in self.field_kV_mm))

    @property
    def switching(self):
        return len(self.switch_times_s) > 1

    def field_at(self, t):
        """Commanded field (kV/mm) at times ``t`` (right-continuous; before 0 the first value)."""
        index = np.searchsorted(np.asarray(self.switch_times_s), np.asarray(t, dtype=float), side="right") - 1
        return np.asarray(self.field_kV_mm)[np.clip(index, 0, None)]


@dataclass(frozen=True)
class TrueTrace:
    """A noise-free simulation of one test at its sample times (arrays of shape (n,), SI units).

    ``force_N`` is the force channel as recorded (spring force, inertia and
    friction, delayed by a channel delay); the other channels are at the sample times.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    piston_m: np.ndarray
    piston_velocity_m_s: np.ndarray
    x1_m: np.ndarray
    x1_velocity_m_s: np.ndarray
    spring_force_N: np.ndarray
    yield_force_N: np.ndarray
    fluid_temperature_rise_K: np.ndarray
    damping_N_s_m: np.ndarray
    friction_N: np.ndarray
    force_N: np.ndarray
    control_kV_mm: np.ndarray
    step_s: float
    steps: int


def _play_breakpoints(test, gap, t_start, t_end):
    """Rod reversals and play engagements (closed form for a sine) inside ``(t_start, t_end)``; piston start."""
    omega = 2.0 * math.pi * test.frequency_Hz
    amplitude = test.amplitude_m
    first = math.ceil((omega * t_start + test.phase_rad - 0.5 * math.pi) / math.pi)
    last = math.floor((omega * t_end + test.phase_rad - 0.5 * math.pi) / math.pi)
    reversals = [(0.5 * math.pi + k * math.pi - test.phase_rad) / omega for k in range(first, last + 1)]
    if gap <= 0.0:  # a rigid linkage has no kinks: the step stays the sample interval's divisor
        return np.zeros(0), amplitude * math.sin(omega * t_start + test.phase_rad)
    if gap >= 2.0 * amplitude:
        raise InputError(f"free play {gap:g} m is as wide as the stroke {2 * amplitude:g} m", key="free_play.gap_m")
    delay = math.acos(1.0 - gap / amplitude) / omega  # the rod crosses the gap after each reversal
    times = reversals + [t + delay for t in reversals]
    times = np.array([t for t in times if t_start < t < t_end])
    angle = omega * t_start + test.phase_rad
    direction = math.copysign(1.0, math.cos(angle)) if math.cos(angle) != 0.0 else -math.copysign(1.0, math.sin(angle))
    # engaged at the start in the direction of motion, as on a rig that has been running
    piston_start = amplitude * math.sin(angle) - direction * 0.5 * gap
    return times, piston_start


def _merge(times, priority, tolerance):
    """Sorted times with any closer than ``tolerance`` merged (returns merged, index of each input).

    A merged group takes the time of its member of lowest ``priority`` (the
    samples), so a sample is never moved by a nearby switch or shifted time.
    """
    order = np.lexsort((priority, times))
    ordered = times[order]
    keep = np.concatenate([[True], np.diff(ordered) > tolerance])
    group = np.cumsum(keep) - 1
    merged = np.empty(int(group[-1]) + 1)
    best = np.full(merged.size, np.iinfo(np.int64).max)
    for position, member in enumerate(order):
        g = group[position]
        if priority[member] < best[g]:
            best[g] = priority[member]
            merged[g] = times[member]
    index = np.empty(times.size, dtype=np.int64)
    index[order] = group
    return merged, index


def simulate_truth(model, test, *, sample_times_s, max_step_s=MAX_STEP_S, settled_start=False):
    """Simulate one test of the true damper, noise-free.

    Parameters
    ----------
    model : TruthModel
    test : TestSpec
    sample_times_s : ndarray, shape (n,)
        Where to sample, s (the field is right-continuous: a sample at a switch carries the new field).
    max_step_s : float
        Largest RK4 step, s; give the sample interval divided by an integer to make the step divide it.
    settled_start : bool
        Start one motion period early, so the recording begins in steady motion;
        by default the damper starts with the spring relaxed (``x1 = x_p``) at
        the first sample, as the package's calibration assumes.

    Returns
    -------
    TrueTrace

    Raises
    ------
    InputError
        For parameters the model refuses (a falling chi, play as wide as the stroke).
    RuntimeError
        If the integration fails or the step breaks RK4's stability bound.
    """
    samples = np.ascontiguousarray(sample_times_s, dtype=float)
    delay_effect = model.effect("channel_delay")
    delay = delay_effect.delay_s if delay_effect is not None else 0.0
    force_times = samples - delay
    t_start = min(float(samples[0]), float(force_times[0])) - (1.0 / test.frequency_Hz if settled_start else 0.0)
    t_end = max(float(samples[-1]), float(force_times[-1]))
    play = model.effect("free_play")
    gap = play.gap_m if play is not None else 0.0
    kinks, piston_start = _play_breakpoints(test, gap, t_start, t_end)
    switches = np.array([t for t in test.switch_times_s if t_start < t < t_end])
    tolerance = 1e-9 * max_step_s
    requested = np.concatenate([[t_start], samples, force_times, switches, kinks, [t_end]])
    priority = np.concatenate([[1], np.zeros(samples.size), np.full(samples.size, 2), np.full(switches.size, 1),
                               np.full(kinks.size, 3), [1]]).astype(np.int64)
    breakpoints, index = _merge(requested, priority, tolerance)
    sample_rows = index[1:1 + samples.size]
    force_rows = index[1 + samples.size:1 + 2 * samples.size]
    # the field at a breakpoint holds until the next one; a switch merged onto a breakpoint applies there
    yield_commands = np.ascontiguousarray(model.base.yield_force(test.field_at(breakpoints + tolerance)), dtype=float)

    params = model.kernel_parameters()
    params[kernel.P_AMPLITUDE] = test.amplitude_m
    params[kernel.P_OMEGA] = 2.0 * math.pi * test.frequency_Hz
    params[kernel.P_PHASE] = test.phase_rad
    speed_max = 2.0 * math.pi * test.frequency_Hz * test.amplitude_m
    slope_min = model.smallest_slope_N_s_m(max(np.abs(test.field_kV_mm)), 3.0 * speed_max)
    state = np.zeros(kernel.N_STATE)
    state[kernel.S_X1] = piston_start  # the spring relaxed at the start (as the calibration assumes)
    state[kernel.S_YIELD] = yield_commands[0]
    state[kernel.S_VALVE_POS] = piston_start  # the valve mass starts at rest against the piston: the joint relaxed
    state[kernel.S_VALVE_VEL] = test.amplitude_m * params[kernel.P_OMEGA] * math.cos(params[kernel.P_OMEGA] * t_start + test.phase_rad)
    out = np.empty((breakpoints.size, kernel.N_OUT))
    status, steps = kernel.run_truth(breakpoints, yield_commands, params, float(max_step_s), state, piston_start, out,
                                     np.zeros((6, kernel.N_STATE)))
    if status != kernel.STATUS_OK:
        failure = {kernel.STATUS_NONFINITE: "a non-finite state", kernel.STATUS_SOLVE_FAILED: "a failed inverse solve"}[status]
        raise RuntimeError(f"true-model integration of {test.name} stopped with {failure}")
    damping_min = float(out[:, kernel.O_DAMPING].min())
    if damping_min < model.base.damping_N_s_m:  # the fluid warmed: chi must still be increasing at its thinnest
        slope_min = model.smallest_slope_N_s_m(max(np.abs(test.field_kV_mm)), 3.0 * speed_max, damping_N_s_m=damping_min)
    ratio = model.base.stiffness_N_m * max_step_s / min(slope_min, damping_min)
    if ratio > STABILITY_LIMIT:
        raise RuntimeError(f"true-model step {max_step_s:g} s breaks RK4's stability bound (k dt / c = {ratio:.3g} > {STABILITY_LIMIT})")
    split = model.effect("split_fluid_mass")
    if split is not None and split.ring_rate_rad_s(model.base.stiffness_N_m) * max_step_s > RING_STEP_LIMIT:
        raise RuntimeError(f"true-model step {max_step_s:g} s is too coarse for the valve mass's ringing "
                           f"(omega dt = {split.ring_rate_rad_s(model.base.stiffness_N_m) * max_step_s:.3g} > {RING_STEP_LIMIT})")
    at = out[sample_rows]
    delayed = out[force_rows]
    friction = model.output_force_N(delayed[:, kernel.O_XP], delayed[:, kernel.O_VP])
    force = delayed[:, kernel.O_JOINT] + model.base.mass_kg * delayed[:, kernel.O_AP] + friction
    return TrueTrace(
        t_s=samples, x_m=at[:, kernel.O_X].copy(), piston_m=at[:, kernel.O_XP].copy(),
        piston_velocity_m_s=at[:, kernel.O_VP].copy(), x1_m=at[:, kernel.O_X1].copy(),
        x1_velocity_m_s=at[:, kernel.O_V1].copy(), spring_force_N=at[:, kernel.O_SPRING].copy(),
        yield_force_N=at[:, kernel.O_YIELD].copy(), fluid_temperature_rise_K=at[:, kernel.O_FLUID_TEMP].copy(),
        damping_N_s_m=at[:, kernel.O_DAMPING].copy(), friction_N=friction, force_N=force,
        control_kV_mm=test.field_at(samples + tolerance), step_s=float(max_step_s), steps=int(steps),
    )


def step_for(sample_hz, *, max_step_s=MAX_STEP_S):
    """The RK4 step for a sample rate: the sample interval cut into the fewest equal pieces no longer than ``max_step_s``."""
    interval = 1.0 / sample_hz
    return interval / math.ceil(interval / max_step_s * (1.0 - 1e-12))


# --- drawn recording sets -------------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseModel:
    """The sensor model of a drawn set.

    Attributes
    ----------
    force_fraction : float
        Rms force noise over the rms clean force of each recording.
    force_correlation : float
        Lag-1 correlation of the AR(1) force noise (0: white).
    displacement_fraction : float
        Rms white displacement noise over the test's amplitude.
    force_offsets_N : tuple of float
        Load-cell zero offset per recording, N.
    force_full_scale_N, displacement_full_scale_m : float
        Converter ranges (+-), N and m.
    bits : int
        Converter resolution.
    """

    force_fraction: float
    force_correlation: float
    displacement_fraction: float
    force_offsets_N: tuple
    force_full_scale_N: float = FORCE_FULL_SCALE_N
    displacement_full_scale_m: float = DISPLACEMENT_FULL_SCALE_M
    bits: int = CONVERTER_BITS


@dataclass(frozen=True)
class SyntheticRecording:
    """One drawn recording, as the rig would log it (arrays of shape (n,)).

    ``t_s`` are the written (rounded) time stamps; the samples were taken at
    exact multiples of the sample interval.
    """

    name: str
    frequency_Hz: float
    t_s: np.ndarray
    x_m: np.ndarray
    force_N: np.ndarray
    control_kV_mm: np.ndarray

    def as_tuple(self):
        """``(name, frequency, t, x, F, E)``: the tuples of :func:`hybridsim.synthetic.generator.make_set`."""
        return (self.name, self.frequency_Hz, self.t_s, self.x_m, self.force_N, self.control_kV_mm)


@dataclass(frozen=True)
class SyntheticSet:
    """A drawn recording set and everything the generator knew (``truth``: JSON-ready)."""

    recordings: tuple
    truth: dict
    model: TruthModel
    tests: tuple
    noise: NoiseModel


def time_decimals_allowed(sample_hz, *, duration_s=10.0):
    """Decimals (3..7) whose rounding keeps every sampling interval within 0.5 % of the true one."""
    exact = np.arange(int(duration_s * sample_hz) + 1) / sample_hz
    allowed = []
    for decimals in TIME_DECIMALS:
        jitter = np.max(np.abs(np.diff(np.round(exact, decimals)) * sample_hz - 1.0))
        if jitter < 0.005:  # half the reader's 1 % tolerance, which it measures from the median interval
            allowed.append(decimals)
    return tuple(allowed)


def _non_round(rng, low, high, decimals):
    while True:
        value = round(float(rng.uniform(low, high)), decimals)
        if abs(value * 10.0 - round(value * 10.0)) > 1e-9:
            return value


#: The lowest damping, as a share of the base's, a yield-loss law is drawn to stay increasing at:
#: half alone, a fifth with a thermal drift concealed beside, whose warmed fluid reached
#: 0.26 of the base damping in a drawn set (the proof's seed-0 yield-loss + thermal set, set seed 889014).
YIELD_LOSS_DAMPING_MARGIN = {False: 0.5, True: 0.2}


def _draw_effect(kind, rng, base, geometry, field_max, speed_max, *, with_thermal=False):
    if kind == "stribeck_friction":
        coulomb = float(rng.uniform(15.0, 50.0))
        return StribeckFriction(coulomb_force_N=coulomb, static_force_N=coulomb * float(rng.uniform(1.3, 2.0)),
                                stribeck_speed_m_s=float(rng.uniform(0.005, 0.02)),
                                regularising_speed_m_s=float(rng.uniform(5e-4, 2e-3)))
    if kind == "slew_limited_field_lag":
        full_range_time = float(rng.uniform(0.008, 0.02))
        return SlewLimitedFieldLag(time_constant_s=float(rng.uniform(3e-3, 8e-3)),
                                   slew_rate_N_per_s=float(base.yield_force(4.0)) / full_range_time)
    if kind == "polytropic_air":
        return PolytropicAir(gas_fraction=float(rng.uniform(1.5e-4, 5e-4)), polytropic_exponent=float(rng.uniform(1.0, 1.2)),
                             bladder_pressure_Pa=float(rng.uniform(1.5e5, 2.5e5)), area_m2=geometry.area_m2,
                             column_m3=geometry.column_m3)
    if kind == "two_node_thermal":
        # the fluid in and near the valve warms first (tens of J/K), the housing slowly (a 10-60 s path)
        return TwoNodeThermal(viscosity_temperature_coeff_per_K=float(rng.uniform(0.04, 0.1)),
                              fluid_heat_capacity_J_per_K=float(rng.uniform(15.0, 40.0)),
                              housing_heat_capacity_J_per_K=float(rng.uniform(500.0, 2000.0)),
                              fluid_housing_conductance_W_per_K=float(rng.uniform(1.0, 4.0)),
                              housing_ambient_conductance_W_per_K=float(rng.uniform(0.5, 2.0)))
    if kind == "exponential_yield_loss":
        for _ in range(50):  # redraw until chi is increasing (a unique massless model)
            effect = ExponentialYieldLoss(yield_loss_fraction=float(rng.uniform(0.15, 0.35)),
                                          transition_speed_m_s=float(rng.uniform(0.08, 0.3)))
            try:
                # at a share of the damping: margin for a warming fluid when thermal drift is concealed with it
                margin = YIELD_LOSS_DAMPING_MARGIN[bool(with_thermal)]
                TruthModel(base, (effect,)).smallest_slope_N_s_m(field_max, 3.0 * speed_max,
                                                                 damping_N_s_m=margin * base.damping_N_s_m)
                return effect
            except InputError:
                continue
        raise RuntimeError("no increasing yield-loss law found in 50 draws")
    if kind == "channel_delay":
        return ChannelDelay(delay_s=float(rng.choice([-1.0, 1.0]) * rng.uniform(5e-4, 3e-3)))
    if kind == "free_play":
        return FreePlay(gap_m=float(rng.uniform(3e-5, 1e-4)))
    if kind == "split_fluid_mass":
        # about the catalogue generator's 2 kg in all, ringing at 150-400 Hz with a lightly damped joint
        valve_mass = float(rng.uniform(0.8, 3.0))
        joint = base.stiffness_N_m * float(rng.uniform(1.5, 4.0))
        damping_ratio = float(rng.uniform(0.05, 0.15))
        return SplitFluidMass(valve_mass_kg=valve_mass, joint_stiffness_N_m=joint,
                              joint_damping_N_s_m=2.0 * damping_ratio * math.sqrt((joint + 2.0 * base.stiffness_N_m) * valve_mass))
    if kind == "stroke_end_friction":
        return StrokeEndFriction(end_force_N=float(rng.uniform(80.0, 250.0)), stroke_end_m=float(rng.uniform(0.013, 0.018)),
                                 exponent=float(rng.uniform(3.0, 6.0)), regularising_speed_m_s=float(rng.uniform(5e-4, 2e-3)))
    raise InputError(f"unknown effect kind {kind!r} (known: {', '.join(EFFECT_KINDS)})", key="effects")


def _draw_kinds(rng, effects):
    if effects is None:
        count = int(rng.choice([0, 1, 2], p=[0.2, 0.5, 0.3]))
        if count == 0:
            return ()
        if count == 1:
            return (str(rng.choice(list(EFFECT_KINDS))),)
        return tuple(EFFECT_PAIRS[int(rng.integers(len(EFFECT_PAIRS)))])
    kinds = (effects,) if isinstance(effects, str) else tuple(effects)
    if kinds == ("none",):
        return ()
    for kind in kinds:
        if kind not in EFFECT_KINDS:
            raise InputError(f"unknown effect kind {kind!r} (known: {', '.join(EFFECT_KINDS)}, or none)", key="effects")
    if len(set(kinds)) != len(kinds) or len(kinds) > 2:
        raise InputError("give at most two different effect kinds", key="effects")
    return kinds


def _switch_schedule(rng, sample_hz, duration_s):
    """Square or random switching on the sample clock, at most one switch per 20 ms."""
    interval = 1.0 / sample_hz
    min_samples = math.ceil(MIN_SWITCH_INTERVAL_S * sample_hz - 1e-9)
    last = int(math.floor(duration_s * sample_hz + 1e-9))
    style = str(rng.choice(["square", "random"]))
    indices, values = [0], []
    if style == "square":
        high, low = round(float(rng.uniform(2.0, 4.0)), 2), round(float(rng.uniform(0.0, 1.0)), 2)
        half = max(min_samples, int(round(float(rng.uniform(0.08, 0.4)) * sample_hz)))
        start_high = bool(rng.integers(2))
        while indices[-1] + half < last:
            indices.append(indices[-1] + half)
        values = [(high if (i % 2 == 0) == start_high else low) for i in range(len(indices))]
    else:
        values = [round(float(rng.uniform(0.0, 4.0)), 2)]
        while True:
            gap = max(min_samples, int(math.ceil((MIN_SWITCH_INTERVAL_S + rng.exponential(0.12)) * sample_hz)))
            if indices[-1] + gap >= last:
                break
            indices.append(indices[-1] + gap)
            values.append(round(float(rng.uniform(0.0, 4.0)), 2))
    return style, tuple(i / sample_hz for i in indices), tuple(values), interval


def draw_plan(rng, sample_hz, *, switching_tests=None, require_switching=False):
    """A test plan: 6 to 14 sinusoidal tests, 0 to 2 of them field-switching (tuple of :class:`TestSpec`)."""
    count = int(rng.integers(6, 15))
    switching = int(rng.integers(0, 3)) if switching_tests is None else int(switching_tests)
    if require_switching:
        switching = max(switching, 1)
    levels = [round(float(rng.uniform(0.5, 4.0)), 2) for _ in range(int(rng.integers(1, 4)))]
    if rng.random() < 0.6:
        levels.append(0.0)
    levels = sorted(set(levels))
    order = rng.permutation(count - switching)
    tests = []
    for index in range(count):
        frequency = _non_round(rng, 0.8, 5.0, 3)
        amplitude = round(float(rng.uniform(3e-3, 12e-3)), 5)
        phase = float(rng.uniform(0.0, 2.0 * math.pi))
        duration = math.floor(float(rng.uniform(3.0, 6.0)) / frequency * sample_hz) / sample_hz
        if index < count - switching:
            level = levels[int(order[index]) % len(levels)]
            name = f"{index + 1:02d}_{frequency:.3f}Hz_{level:.2f}kVmm.csv"
            tests.append(TestSpec(name, frequency, amplitude, phase, duration, (0.0,), (level,)))
        else:
            style, times, values, _ = _switch_schedule(rng, sample_hz, duration)
            name = f"{index + 1:02d}_{frequency:.3f}Hz_{style}_switching.csv"
            tests.append(TestSpec(name, frequency, amplitude, phase, duration, times, values))
    return tuple(tests)


def _quantise(values, full_scale, bits):
    step = 2.0 * full_scale / 2**bits
    return np.clip(np.round(values / step) * step, -full_scale, full_scale - step)


def _force_noise(rng, size, correlation):
    """Unit-variance stationary AR(1) noise (white for correlation 0)."""
    from scipy.signal import lfilter

    white = rng.standard_normal(size)
    if correlation <= 0.0 or size < 2:
        return white
    # e_0 ~ N(0, 1) and e_k = rho e_(k-1) + sqrt(1 - rho^2) w_k: stationary from the first sample
    rest, _ = lfilter([math.sqrt(1.0 - correlation**2)], [1.0, -correlation], white[1:], zi=[correlation * white[0]])
    return np.concatenate([white[:1], rest])


def _plain(value):
    """JSON-ready copy (numpy scalars and tuples to Python)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def draw_set(seed, *, effects=None, coloured_noise=None, switching_tests=None, nominal=None, settled_start=False,
             measure_visibility=True):
    """Draw a whole recording set from ``seed`` (``numpy.random.default_rng(seed)`` is the only randomness).

    Parameters
    ----------
    seed : int
    effects : None, "none", str or tuple of str
        Kinds from :data:`EFFECT_KINDS` to conceal; ``None`` draws none, one or a
        pair (:data:`EFFECT_PAIRS`); ``"none"`` or ``()`` conceals nothing.
    coloured_noise : bool, optional
        Force AR(1) force noise (True) or white (False); drawn when None.
    switching_tests : int, optional
        Number of field-switching tests (0, 1 or 2); drawn when None (at least
        one when a field lag is concealed, which only field steps show).
    nominal : RigConfig, optional
        Nominal config (full form); default :func:`hybridsim.model.config.nominal_config`.
    settled_start : bool
        Begin each recording in steady motion (see :func:`simulate_truth`).
    measure_visibility : bool
        Also simulate the base alone and report the effect's force against the noise.

    Returns
    -------
    SyntheticSet
    """
    from hybridsim.model.config import nominal_config

    rng = np.random.default_rng(seed)
    nominal = nominal or nominal_config()
    if nominal.form != "full":
        raise InputError("the truth generator needs a full-form nominal config (geometry for the gas columns)", key="nominal")
    nominal_damper = nominal.damper()
    factors = {"viscosity": float(rng.uniform(0.4, 0.6)), "stiffness": float(rng.uniform(0.25, 0.35)),
               "yield": float(rng.uniform(1.1, 1.3))}
    base = TrueBase(damping_N_s_m=nominal_damper.damping_N_s_m * factors["viscosity"],
                    stiffness_N_m=nominal_damper.stiffness_N_m * factors["stiffness"],
                    yield_force_coeff_N=nominal_damper.yield_force_coeff_N * factors["yield"],
                    yield_exponent=nominal_damper.yield_exponent, mass_kg=nominal_damper.mass_kg)
    sample_hz = float(rng.choice(SAMPLE_RATES_HZ))
    decimals = int(rng.choice(time_decimals_allowed(sample_hz)))
    kinds = _draw_kinds(rng, effects)
    tests = draw_plan(rng, sample_hz, switching_tests=switching_tests, require_switching="slew_limited_field_lag" in kinds)
    field_max = max(max(test.field_kV_mm) for test in tests)
    speed_max = max(2.0 * math.pi * test.frequency_Hz * test.amplitude_m for test in tests)
    model = TruthModel(base, tuple(_draw_effect(kind, rng, base, nominal.geometry, max(field_max, 4.0), speed_max,
                                                with_thermal="two_node_thermal" in kinds) for kind in kinds))
    coloured = bool(rng.random() < 0.5) if coloured_noise is None else bool(coloured_noise)
    noise = NoiseModel(force_fraction=float(rng.uniform(0.005, 0.02)),
                       force_correlation=float(rng.uniform(0.9, 0.99)) if coloured else 0.0,
                       displacement_fraction=float(rng.uniform(0.001, 0.003)),
                       force_offsets_N=tuple(float(v) for v in rng.uniform(-10.0, 10.0, len(tests))))
    step = step_for(sample_hz)
    recordings, energies, floors, visibility = [], {}, [], {}
    bare = TruthModel(base) if measure_visibility and model.effects else None
    for index, test in enumerate(tests):
        exact_times = np.arange(int(math.floor(test.duration_s * sample_hz + 1e-9)) + 1) / sample_hz
        trace = simulate_truth(model, test, sample_times_s=exact_times, max_step_s=step, settled_start=settled_start)
        clean = trace.force_N
        rms = float(np.sqrt(np.mean(clean**2)))
        force_noise = noise.force_fraction * rms * _force_noise(rng, clean.size, noise.force_correlation)
        measured_force = _quantise(clean + force_noise + noise.force_offsets_N[index], noise.force_full_scale_N, noise.bits)
        x_noise = noise.displacement_fraction * test.amplitude_m * rng.standard_normal(clean.size)
        measured_x = _quantise(trace.x_m + x_noise, noise.displacement_full_scale_m, noise.bits)
        error = measured_force - clean
        energies[test.name] = {"noise_energy_N2": float(np.sum(error**2)),
                               "noise_energy_offset_removed_N2": float(np.sum((error - error.mean()) ** 2)),
                               "force_energy_N2": float(np.sum(measured_force**2))}
        floors.append(float(np.sqrt(np.mean((error - error.mean()) ** 2)) / rms))
        if bare is not None:
            plain = simulate_truth(bare, test, sample_times_s=exact_times, max_step_s=step, settled_start=settled_start).force_N
            visibility[test.name] = float(np.sqrt(np.mean((clean - plain) ** 2)) / np.std(error))
        recordings.append(SyntheticRecording(test.name, test.frequency_Hz, np.round(exact_times, decimals), measured_x,
                                             measured_force, trace.control_kV_mm))
    truth = {
        "generator": "hybridsim.synthetic.truth",
        "seed": int(seed),
        "effect": "+".join(kinds) if kinds else "none",
        "effects": [_effect_record(e) for e in model.effects],
        "expected_names": model.expected_names,
        "base_factors_vs_nominal": factors,
        "base": asdict(base),
        "sample_hz": sample_hz,
        "time_decimals": decimals,
        "step_s": step,
        "substeps_per_sample": int(round(1.0 / (sample_hz * step))),
        "settled_start": bool(settled_start),
        "noise": {**asdict(noise), "kind": "AR(1)" if coloured else "white"},
        "noise_floor_nrmse": float(np.sqrt(np.mean(np.square(floors)))),
        "noise_energy_by_recording": energies,
        "effect_rms_over_noise_rms": visibility,
        "plan": [asdict(test) for test in tests],
        "recordings": [test.name for test in tests],
    }
    return SyntheticSet(recordings=tuple(recordings), truth=_plain(truth), model=model, tests=tests, noise=noise)


def write_truth_set(seed, out, *, truth_path=None, **options):
    """Draw a set (:func:`draw_set` options) and write it: recordings and the nominal ``config.toml`` in ``out``.

    The truth JSON goes to ``truth_path`` (default ``<out>.truth.json`` beside the
    folder, never inside it).  Same seed and options, same bytes.

    Returns
    -------
    truth : dict
    truth_path : Path
    """
    import json
    from pathlib import Path

    from hybridsim.fitting.recordings import write_recording
    from hybridsim.model.config import nominal_config

    nominal = options.pop("nominal", None) or nominal_config()
    drawn = draw_set(seed, nominal=nominal, **options)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for recording in drawn.recordings:
        write_recording(out / recording.name, recording.t_s, recording.x_m, recording.force_N, recording.control_kV_mm,
                        metadata={"frequency_Hz": f"{recording.frequency_Hz:.6g}", "source": "hybridsim synth"})
    nominal.save(out / "config.toml")
    truth_path = Path(truth_path) if truth_path is not None else out.parent / f"{out.name}.truth.json"
    truth_path.write_text(json.dumps(drawn.truth, indent=2) + "\n", encoding="utf-8")
    return drawn.truth, truth_path
