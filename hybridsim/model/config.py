"""Rig config files (TOML): load, validate, save.  Keys are a contract (docs/design.md section 4).

Two forms:

* **full** -- ``[valve]``, ``[piston]``, ``[fluid]``, ``[volumes]`` and the
  optional ``[model]`` overrides, for a damper whose geometry and fluid are known;
* **lumped** -- ``[lumped]`` alone, for a bought damper (an MR damper, say).

An optional ``[meta]`` table of strings is kept and written back untouched.
Every problem raises :class:`~hybridsim.errors.InputError` naming the file,
the line and the dotted key.
"""

from __future__ import annotations

import math
from types import MappingProxyType
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from hybridsim.errors import InputError
from hybridsim.model.params import CONTROL_UNITS, NOMINAL_RIG, DamperParameters, RigGeometry

YIELD_EXPONENT_RANGE = (0.1, 4.0)

# (required, kind) per key; kind: "positive", "nonnegative", "exponent", "fraction", "unit"
_FULL_SCHEMA = {
    "valve": {"length_m": (True, "positive"), "gap_m": (True, "positive"), "breadth_m": (True, "positive")},
    "piston": {"area_m2": (True, "positive")},
    "fluid": {
        "density_kg_m3": (True, "positive"),
        "viscosity_Pa_s": (True, "positive"),
        "bulk_modulus_Pa": (True, "positive"),
        "yield_coeff_Pa": (True, "nonnegative"),
        "yield_exponent": (True, "exponent"),
        "dyn_hedstrom_loss": (False, "fraction"),
        "dyn_hedstrom_re": (False, "positive"),
        "max_field_kV_per_mm": (False, "positive"),
    },
    "volumes": {"column_m3": (True, "positive"), "total_m3": (True, "positive")},
    "model": {"stiffness_N_m": (False, "positive"), "mass_kg": (False, "nonnegative")},
}
_LUMPED_SCHEMA = {
    "lumped": {
        "damping_N_s_m": (True, "positive"),
        "yield_force_coeff_N": (True, "nonnegative"),
        "yield_exponent": (True, "exponent"),
        "control_unit": (True, "unit"),
        "stiffness_N_m": (True, "positive"),
        "mass_kg": (True, "nonnegative"),
        "control_max": (False, "positive"),
    }
}


def config_schema(form):
    """``{section: {key: (required, kind)}}`` of a config form: the keys a file may hold (read-only).

    Raises
    ------
    ValueError
        For a form other than ``"full"`` and ``"lumped"``.
    """
    schemas = {"full": _FULL_SCHEMA, "lumped": _LUMPED_SCHEMA}
    if form not in schemas:
        raise ValueError(f"unknown config form {form!r} (known: full, lumped)")
    return MappingProxyType({section: MappingProxyType(keys) for section, keys in schemas[form].items()})


_OPTIONAL_SECTIONS = {"model", "meta"}

#: Default rated control input per unit, when a lumped config gives none.
DEFAULT_CONTROL_MAX = {"kV_per_mm": 10.0, "A": 5.0, "V": 10.0}


@dataclass(frozen=True)
class RigConfig:
    """A validated rig config: either physical ``geometry`` or ``lumped`` parameters.

    Attributes
    ----------
    geometry : RigGeometry or None
        The full form (None in lumped form).
    lumped : DamperParameters or None
        The lumped form (None in full form).
    meta : dict
        Free-form ``[meta]`` strings.
    source : str
        Where it came from (a path, or ``"<nominal preset>"``).
    """

    geometry: RigGeometry | None = None
    lumped: DamperParameters | None = None
    meta: dict = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def form(self):
        """``"full"`` or ``"lumped"``."""
        return "full" if self.geometry is not None else "lumped"

    def __post_init__(self):
        if (self.geometry is None) == (self.lumped is None):
            raise ValueError("a RigConfig holds either geometry or lumped parameters")
        # derived once: the config is frozen, and solvers ask for it on every call
        object.__setattr__(self, "_damper", self.geometry.damper() if self.geometry is not None else self.lumped)

    def damper(self):
        """The lumped model both solvers take."""
        return self._damper

    def to_toml(self):
        """TOML text that :func:`load_config` reads back to an equal config."""
        lines = []
        if self.meta:
            lines.append("[meta]")
            lines += [f"{key} = {_toml_value(value)}" for key, value in self.meta.items()]
            lines.append("")
        if self.geometry is not None:
            g = self.geometry
            sections = {
                "valve": {"length_m": g.length_m, "gap_m": g.gap_m, "breadth_m": g.breadth_m},
                "piston": {"area_m2": g.area_m2},
                "fluid": {
                    "density_kg_m3": g.density_kg_m3,
                    "viscosity_Pa_s": g.viscosity_Pa_s,
                    "bulk_modulus_Pa": g.bulk_modulus_Pa,
                    "yield_coeff_Pa": g.yield_coeff_Pa,
                    "yield_exponent": g.yield_exponent,
                },
                "volumes": {"column_m3": g.column_m3, "total_m3": g.total_m3},
            }
            if g.dyn_hedstrom_loss > 0.0:
                sections["fluid"]["dyn_hedstrom_loss"] = g.dyn_hedstrom_loss
                sections["fluid"]["dyn_hedstrom_re"] = g.dyn_hedstrom_re
            if g.max_field_kV_per_mm != NOMINAL_RIG.max_field_kV_per_mm:
                sections["fluid"]["max_field_kV_per_mm"] = g.max_field_kV_per_mm
            model = {}
            if g.stiffness_N_m is not None:
                model["stiffness_N_m"] = g.stiffness_N_m
            if g.mass_kg is not None:
                model["mass_kg"] = g.mass_kg
            if model:
                sections["model"] = model
        else:
            p = self.lumped
            sections = {
                "lumped": {
                    "damping_N_s_m": p.damping_N_s_m,
                    "yield_force_coeff_N": p.yield_force_coeff_N,
                    "yield_exponent": p.yield_exponent,
                    "control_unit": p.control_unit,
                    "stiffness_N_m": p.stiffness_N_m,
                    "mass_kg": p.mass_kg,
                    "control_max": p.control_max,
                }
            }
        for name, table in sections.items():
            lines.append(f"[{name}]")
            lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
            lines.append("")
        return "\n".join(lines)

    def save(self, path):
        """Write :meth:`to_toml` to ``path``."""
        Path(path).write_text(self.to_toml(), encoding="utf-8")


def nominal_config():
    """The package's default config: the nominal rig preset (full form)."""
    return RigConfig(geometry=NOMINAL_RIG, source="<nominal preset>")


def _toml_value(value):
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(value))


def _key_line(text, section, key):
    """1-based line of ``key`` inside ``[section]`` of TOML ``text`` (None if absent)."""
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line.startswith("[") and line.endswith("]"):
            current = line.strip("[] ")
            if key is None and current == section:
                return number
            continue
        if current == section and key is not None and line.split("=", 1)[0].strip().strip('"') == key:
            return number
    return None


def load_config(path=None):
    """Read and validate a rig config; ``None`` gives the nominal preset.

    Raises
    ------
    InputError
        Missing or unknown sections and keys, wrong types, values out of range;
        the message names the file, the line and the dotted key.
    """
    if path is None:
        return nominal_config()
    path = Path(path)
    try:
        # utf-8-sig: a leading byte-order mark (Windows editors write one) is not part of the TOML
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("config file not found", file=path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read config: {error}", file=path) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"not valid TOML: {error}", file=path) from None
    return config_from_dict(data, source=str(path), text=text)


def config_from_dict(data, *, source="<memory>", text=""):
    """Validate a parsed TOML mapping (see :func:`load_config`)."""

    def fail(message, section=None, key=None):
        dotted = None if section is None else (section if key is None else f"{section}.{key}")
        line = _key_line(text, section, key) if (text and section is not None) else None
        raise InputError(message, file=source, line=line, key=dotted)

    if not isinstance(data, dict):
        fail("config must be a TOML table")
    sections = set(data)
    meta = data.get("meta", {})
    if not isinstance(meta, dict) or not all(isinstance(v, str) for v in meta.values()):
        fail("[meta] must hold strings only", "meta")
    if "lumped" in sections:
        others = sorted(sections - {"lumped", "meta"})
        if others:
            fail(f"a lumped config takes only [lumped] (and [meta]); found [{others[0]}] too", others[0])
        schema = _LUMPED_SCHEMA
    else:
        schema = _FULL_SCHEMA
    for section in sorted(sections - set(schema) - {"meta"}):
        known = ", ".join(f"[{s}]" for s in list(schema) + ["meta"])
        fail(f"unknown section [{section}] (known: {known})", section)
    values = {}
    for section, keys in schema.items():
        table = data.get(section)
        if table is None:
            if section in _OPTIONAL_SECTIONS:
                continue
            fail(f"missing section [{section}]", section)
        if not isinstance(table, dict):
            fail(f"[{section}] must be a table", section)
        for key in table:
            if key not in keys:
                fail(f"unknown key (known in [{section}]: {', '.join(keys)})", section, key)
        for key, (required, kind) in keys.items():
            if key not in table:
                if required:
                    fail("missing key", section, key)
                continue
            values[key] = _check_value(table[key], kind, lambda m: fail(m, section, key))

    if schema is _LUMPED_SCHEMA:
        unit = values["control_unit"]
        lumped = DamperParameters(
            damping_N_s_m=values["damping_N_s_m"],
            yield_force_coeff_N=values["yield_force_coeff_N"],
            yield_exponent=values["yield_exponent"],
            stiffness_N_m=values["stiffness_N_m"],
            mass_kg=values["mass_kg"],
            control_unit=unit,
            control_max=values.get("control_max", DEFAULT_CONTROL_MAX[unit]),
        )
        return RigConfig(lumped=lumped, meta=dict(meta), source=source)

    loss = values.get("dyn_hedstrom_loss", 0.0)
    if loss > 0.0 and "dyn_hedstrom_re" not in values:
        fail("dyn_hedstrom_loss > 0 needs dyn_hedstrom_re (the transition Reynolds number)", "fluid", "dyn_hedstrom_loss")
    geometry = RigGeometry(
        length_m=values["length_m"],
        gap_m=values["gap_m"],
        breadth_m=values["breadth_m"],
        area_m2=values["area_m2"],
        density_kg_m3=values["density_kg_m3"],
        viscosity_Pa_s=values["viscosity_Pa_s"],
        bulk_modulus_Pa=values["bulk_modulus_Pa"],
        yield_coeff_Pa=values["yield_coeff_Pa"],
        yield_exponent=values["yield_exponent"],
        column_m3=values["column_m3"],
        total_m3=values["total_m3"],
        dyn_hedstrom_loss=loss,
        dyn_hedstrom_re=values.get("dyn_hedstrom_re", math.inf),
        stiffness_N_m=values.get("stiffness_N_m"),
        mass_kg=values.get("mass_kg"),
        max_field_kV_per_mm=values.get("max_field_kV_per_mm", NOMINAL_RIG.max_field_kV_per_mm),
    )
    if loss > 0.0:
        from hybridsim.model.valve import damper_function_is_increasing

        damper = geometry.damper()
        if not damper_function_is_increasing(damper, damper.control_max):
            fail(
                "dyn_hedstrom_loss with this dyn_hedstrom_re makes the damper force fall with velocity "
                "(chi not increasing up to the rated field); lower the loss or raise the Reynolds number",
                "fluid",
                "dyn_hedstrom_loss",
            )
    return RigConfig(geometry=geometry, meta=dict(meta), source=source)


def _check_value(value, kind, fail):
    if kind == "unit":
        if not isinstance(value, str):
            fail(f"must be a string, one of {', '.join(CONTROL_UNITS)}")
        if value not in CONTROL_UNITS:
            fail(f"unknown control unit {value!r} (known: {', '.join(CONTROL_UNITS)})")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(f"must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        fail(f"must be finite, got {value}")
    if kind == "positive" and not value > 0.0:
        fail(f"must be > 0, got {value}")
    if kind == "nonnegative" and not value >= 0.0:
        fail(f"must be >= 0, got {value}")
    if kind == "fraction" and not 0.0 <= value < 1.0:
        fail(f"must be in [0, 1), got {value}")
    if kind == "exponent":
        low, high = YIELD_EXPONENT_RANGE
        if not low <= value <= high:
            fail(f"must be in [{low}, {high}], got {value}")
    return value
