"""Parameter dataclasses: the rig in physical form, and the lumped damper model.

Everything is SI inside the package.  Files carry fields in kV/mm (the seed's
unit); :attr:`DamperParameters.control_unit` says what the control input of a
lumped damper is measured in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

#: The control units a lumped config may name (docs/design.md section 4).
CONTROL_UNITS = ("kV_per_mm", "A", "V")


@dataclass(frozen=True)
class DamperParameters:
    """The lumped spring-mass-damper model that both techniques solve.

    Attributes
    ----------
    damping_N_s_m : float
        Newtonian damping ``c = 12 mu l A^2 / (b h^3)`` (zero-field slope).
    yield_force_coeff_N : float
        ``F_y = yield_force_coeff_N * |u|**yield_exponent`` with ``u`` the
        control input in :attr:`control_unit`.
    yield_exponent : float
        Exponent of the yield law (the seed's fluid: 1.5).
    stiffness_N_m : float
        ``k``, stiffness of one fluid column (``B A^2 / V_c``); the locked
        damper is ``2 k`` stiff.
    mass_kg : float
        ``m``, fluid mass lumped at the piston head (``rho V_total``).
    control_unit : str
        ``"kV_per_mm"`` (ER field), ``"A"`` (MR coil current) or ``"V"``.
    control_max : float
        Largest control input the fluid is rated for, in :attr:`control_unit`;
        inputs beyond it are refused.
    hedstrom_loss : float
        Dynamic-Hedstrom fraction ``d`` of the yield lost at high Reynolds
        number, in [0, 1); 0 is the ideal Bingham plastic.
    hedstrom_transition_speed_m_s : float
        Piston speed ``u_c`` at the transition Reynolds number ``pi2_c``
        (``u_c = pi2_c b mu / (rho A)``); ignored when ``hedstrom_loss == 0``.
    viscosity_field_gain : float
        ``a`` of a post-yield damping that rises with the control,
        ``c(u) = c (1 + a |u|^q)`` (:meth:`damping_at`), per control unit to the
        power ``q``; 0 (the seed model): ``c`` at every control.
    viscosity_field_exponent : float
        ``q`` of that law (no unit).
    yield_saturation_per_unit : float
        ``r = 1 / u_sat`` of a magnetic circuit that saturates: the yield law sees the
        effective control ``|u| / (1 + (r |u|)^s)^(1/s)`` (:meth:`yield_force`), per
        control unit; 0 (the seed model): no saturation.
    yield_saturation_sharpness : float
        ``s`` of that law (no unit): the sharpness of the knee at ``u_sat``.
    """

    damping_N_s_m: float
    yield_force_coeff_N: float
    yield_exponent: float
    stiffness_N_m: float
    mass_kg: float
    control_unit: str = "kV_per_mm"
    control_max: float = 10.0
    hedstrom_loss: float = 0.0
    hedstrom_transition_speed_m_s: float = math.inf
    viscosity_field_gain: float = 0.0
    viscosity_field_exponent: float = 1.0
    yield_saturation_per_unit: float = 0.0
    yield_saturation_sharpness: float = 2.0

    def yield_force(self, control):
        """Yield force ``F_y`` (N) at control input ``control`` (scalar or array).

        ``coeff u_eff^exponent`` with ``u_eff = |u|``, or with a saturating magnetic
        circuit ``u_eff = |u| / (1 + (r |u|)^s)^(1/s)`` (``r`` =
        :attr:`yield_saturation_per_unit`, ``s`` = :attr:`yield_saturation_sharpness`).
        """
        import numpy as np

        magnitude = np.abs(control)
        if self.yield_saturation_per_unit > 0.0:
            sharpness = self.yield_saturation_sharpness
            magnitude = magnitude / (1.0 + (self.yield_saturation_per_unit * magnitude) ** sharpness) ** (1.0 / sharpness)
        return self.yield_force_coeff_N * magnitude ** self.yield_exponent

    def damping_at(self, control):
        """Post-yield damping ``c(u) = c (1 + a |u|^q)`` (N s/m) at control ``control`` (scalar or array)."""
        import numpy as np

        if self.viscosity_field_gain == 0.0:
            return self.damping_N_s_m + 0.0 * np.abs(control)
        return self.damping_N_s_m * (1.0 + self.viscosity_field_gain * np.abs(control) ** self.viscosity_field_exponent)

    def replace(self, **changes):
        """A copy with some fields changed (unknown names raise ``TypeError``)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class RigGeometry:
    """Physical description of an ER damper (the config's full form), SI units.

    Field names follow the config keys of docs/design.md section 4.
    """

    length_m: float
    gap_m: float
    breadth_m: float
    area_m2: float
    density_kg_m3: float
    viscosity_Pa_s: float
    bulk_modulus_Pa: float
    yield_coeff_Pa: float
    yield_exponent: float
    column_m3: float
    total_m3: float
    dyn_hedstrom_loss: float = 0.0
    dyn_hedstrom_re: float = math.inf
    stiffness_N_m: float | None = None
    mass_kg: float | None = None
    max_field_kV_per_mm: float = 10.0

    @property
    def damping_N_s_m(self):
        """Newtonian damping ``c = 12 mu l A^2 / (b h^3)``, N s/m."""
        return 12.0 * self.viscosity_Pa_s * self.length_m * self.area_m2**2 / (
            self.breadth_m * self.gap_m**3
        )

    @property
    def yield_force_coeff_N(self):
        """``F_y`` at 1 kV/mm: ``A 2 l alpha / h``, N."""
        return self.area_m2 * 2.0 * self.length_m * self.yield_coeff_Pa / self.gap_m

    @property
    def stiffness_from_bulk_modulus_N_m(self):
        """``k = B A^2 / V_c``, N/m (seed section 5)."""
        return self.bulk_modulus_Pa * self.area_m2**2 / self.column_m3

    @property
    def mass_from_density_kg(self):
        """``m = rho V_total``, kg (seed section 5)."""
        return self.density_kg_m3 * self.total_m3

    @property
    def transition_speed_m_s(self):
        """Piston speed at the transition Reynolds number: ``pi2_c b mu / (rho A)``."""
        return self.dyn_hedstrom_re * self.breadth_m * self.viscosity_Pa_s / (
            self.density_kg_m3 * self.area_m2
        )

    def damper(self):
        """The lumped model these physical data give (``[model]`` overrides win)."""
        stiffness = self.stiffness_N_m if self.stiffness_N_m is not None else self.stiffness_from_bulk_modulus_N_m
        mass = self.mass_kg if self.mass_kg is not None else self.mass_from_density_kg
        return DamperParameters(
            damping_N_s_m=self.damping_N_s_m,
            yield_force_coeff_N=self.yield_force_coeff_N,
            yield_exponent=self.yield_exponent,
            stiffness_N_m=stiffness,
            mass_kg=mass,
            control_unit="kV_per_mm",
            control_max=self.max_field_kV_per_mm,
            hedstrom_loss=self.dyn_hedstrom_loss,
            hedstrom_transition_speed_m_s=self.transition_speed_m_s,
        )

    def replace(self, **changes):
        """A copy with some fields changed (unknown names raise ``TypeError``)."""
        return replace(self, **changes)


#: The nominal rig preset of docs/design.md section 4 (plausible values for the seed's rig).
NOMINAL_RIG = RigGeometry(
    length_m=0.1,
    gap_m=1.0e-3,
    breadth_m=0.157,
    area_m2=1.5e-3,
    density_kg_m3=1700.0,
    viscosity_Pa_s=0.2,
    bulk_modulus_Pa=1.0e9,
    yield_coeff_Pa=943.0,
    yield_exponent=1.5,
    column_m3=6.4e-4,
    total_m3=1.3e-3,
)


def field_names(cls):
    """Names of a dataclass's fields, in order."""
    return [f.name for f in fields(cls)]
