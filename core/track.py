"""Track parameters of the paper's model: rail, pad, semi-sleeper, ballast, spacing, lever arms (SI).

One table, :data:`FIELDS`, defines every parameter once (TOML section and key, attribute, unit,
meaning); loading, saving, validation, the content hash and any generated interface read it.
A TOML value is either a number in SI units or a quantity string such as ``"280 MN/m"``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .units import UNIT_NAMES, Dimension, UnitError, to_si

MASS, LENGTH, AREA, INERTIA = (1, 0, 0), (0, 1, 0), (0, 2, 0), (0, 4, 0)
LINE_MASS, ROT_INERTIA, PRESSURE = (1, -1, 0), (1, 2, 0), (1, -1, -2)
STIFF, DAMP, ROT_STIFF, ROT_DAMP, ONE = (1, 0, -2), (1, 0, -1), (1, 2, -2), (1, 2, -1), (0, 0, 0)

# A value that must be > 0 ("positive"), or may also be 0 ("non-negative").
POSITIVE, NON_NEGATIVE = "positive", "non-negative"


@dataclass(frozen=True)
class Field:
    """One track parameter: where it lives in TOML, its unit, its sign constraint and meaning."""

    section: str
    key: str
    attribute: str
    dimension: Dimension
    constraint: str
    description: str

    @property
    def unit(self) -> str:
        return UNIT_NAMES[self.dimension]


FIELDS: tuple[Field, ...] = (
    Field("rail", "mass_per_length", "m", LINE_MASS, POSITIVE, "rail mass per unit length"),
    Field("rail", "area", "S", AREA, POSITIVE, "rail cross-section area"),
    Field("rail", "second_moment_of_area", "I", INERTIA, POSITIVE, "rail second moment of area (bending)"),
    Field("rail", "youngs_modulus", "E", PRESSURE, POSITIVE, "rail Young's modulus"),
    Field("rail", "shear_modulus", "G", PRESSURE, POSITIVE, "rail shear modulus"),
    Field("rail", "shear_coefficient", "kappa", ONE, POSITIVE, "Timoshenko shear coefficient"),
    Field("pad", "stiffness_vertical", "k_rz", STIFF, POSITIVE, "rail pad vertical stiffness"),
    Field("pad", "stiffness_longitudinal", "k_rx", STIFF, NON_NEGATIVE, "rail pad longitudinal stiffness"),
    Field("pad", "stiffness_rotational", "k_ra", ROT_STIFF, NON_NEGATIVE, "rail pad rotational stiffness"),
    Field("pad", "damping_vertical", "c_rz", DAMP, NON_NEGATIVE, "rail pad vertical viscous damping"),
    Field("pad", "damping_longitudinal", "c_rx", DAMP, NON_NEGATIVE, "rail pad longitudinal viscous damping"),
    Field("pad", "damping_rotational", "c_ra", ROT_DAMP, NON_NEGATIVE, "rail pad rotational viscous damping"),
    Field("sleeper", "mass", "M_s", MASS, POSITIVE, "semi-sleeper mass"),
    Field("sleeper", "rotary_inertia", "I_s", ROT_INERTIA, POSITIVE, "semi-sleeper mass moment of inertia"),
    Field("sleeper", "spacing", "d", LENGTH, POSITIVE, "sleeper spacing (span)"),
    Field("ballast", "stiffness_vertical", "k_bz", STIFF, POSITIVE, "ballast vertical stiffness"),
    Field("ballast", "stiffness_longitudinal", "k_bx", STIFF, NON_NEGATIVE, "ballast longitudinal stiffness"),
    Field("ballast", "damping_vertical", "c_bz", DAMP, NON_NEGATIVE, "ballast vertical viscous damping"),
    Field("ballast", "damping_longitudinal", "c_bx", DAMP, NON_NEGATIVE, "ballast longitudinal viscous damping"),
    Field("lever_arms", "rail_axis_to_pad", "h", LENGTH, NON_NEGATIVE, "rail neutral axis to pad (h)"),
    Field("lever_arms", "pad_to_sleeper_centre", "h1", LENGTH, NON_NEGATIVE, "pad to sleeper centroid (h1)"),
    Field("lever_arms", "sleeper_centre_to_ballast", "h2", LENGTH, NON_NEGATIVE, "sleeper centroid to ballast (h2)"),
)


class TrackParameterError(ValueError):
    """Invalid track description; the message names the offending field."""


@dataclass(frozen=True)
class TrackParameters:
    """Parameters of one rail on discrete semi-sleepers, all SI (see :data:`FIELDS` for meanings)."""

    m: float
    S: float
    I: float  # noqa: E741 - the paper's symbol
    E: float
    G: float
    kappa: float
    k_rz: float
    k_rx: float
    k_ra: float
    c_rz: float
    c_rx: float
    c_ra: float
    M_s: float
    I_s: float
    d: float
    k_bz: float
    k_bx: float
    c_bz: float
    c_bx: float
    h: float
    h1: float
    h2: float

    def __post_init__(self) -> None:
        for f in FIELDS:
            value = getattr(self, f.attribute)
            name = f"{f.section}.{f.key}"
            if not isinstance(value, (int, float)) or value != value or value in (float("inf"), -float("inf")):
                raise TrackParameterError(f"{name}: expected a finite number in {f.unit}, got {value!r}")
            if f.constraint == POSITIVE and value <= 0:
                raise TrackParameterError(f"{name} ({f.description}) must be > 0 {f.unit}, got {value!r}")
            if f.constraint == NON_NEGATIVE and value < 0:
                raise TrackParameterError(f"{name} ({f.description}) must be >= 0 {f.unit}, got {value!r}")
        if self.k_bx == 0 or (self.h2 == 0 and self.k_ra + self.h1**2 * self.k_rx == 0):
            raise TrackParameterError(
                "the semi-sleeper is not held statically along the rail or in rotation: "
                "ballast.stiffness_longitudinal must be > 0, and sleeper_centre_to_ballast > 0 or the pad must "
                "have rotational or longitudinal stiffness"
            )

    @property
    def rho(self) -> float:
        """Rail density, kg/m^3 (m / S)."""
        return self.m / self.S

    @property
    def shear_stiffness(self) -> float:
        """kappa G S, N."""
        return self.kappa * self.G * self.S

    @property
    def bending_stiffness(self) -> float:
        """E I, N m^2."""
        return self.E * self.I

    def replace(self, **changes: float) -> TrackParameters:
        """A copy with some attributes changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, dict[str, float]]:
        """Nested ``{section: {key: SI value}}``, the TOML layout."""
        out: dict[str, dict[str, float]] = {}
        for f in FIELDS:
            out.setdefault(f.section, {})[f.key] = float(getattr(self, f.attribute))
        return out

    def content_hash(self) -> str:
        """Stable SHA-256 (hex) of the SI values, exact to the last bit; for caching kernels."""
        exact = {f"{f.section}.{f.key}": float(getattr(self, f.attribute)).hex() for f in FIELDS}
        return hashlib.sha256(json.dumps(exact, sort_keys=True).encode()).hexdigest()

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "track") -> TrackParameters:
        """Build from ``{section: {key: number or quantity string}}``; errors name the field."""
        known = {(f.section, f.key) for f in FIELDS}
        for section, table in data.items():
            if section == DEFECT_TABLE:
                continue  # local defects: read_defects
            if not isinstance(table, dict):
                raise TrackParameterError(f"{source}: [{section}] must be a table of parameters")
            for key in table:
                if (section, key) not in known:
                    raise TrackParameterError(f"{source}: unknown parameter {section}.{key}")
        values: dict[str, float] = {}
        for f in FIELDS:
            name = f"{f.section}.{f.key}"
            if f.key not in data.get(f.section, {}):
                raise TrackParameterError(f"{source}: missing {name} ({f.description}, {f.unit})")
            try:
                values[f.attribute] = to_si(data[f.section][f.key], f.dimension)
            except UnitError as err:
                raise TrackParameterError(f"{source}: {name}: {err}") from None
        return cls(**values)

    @classmethod
    def from_toml(cls, path: str | Path) -> TrackParameters:
        """Load a track file (see ``core/tracks/paper.toml``, the built-in default)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise TrackParameterError(f"track file not found: {path}") from None
        except tomllib.TOMLDecodeError as err:
            raise TrackParameterError(f"{path}: not valid TOML: {err}") from None
        return cls.from_dict(data, source=str(path))

    def to_toml(self, path: str | Path) -> None:
        """Write a track file with SI values and unit comments; loads back bit-identically."""
        lines: list[str] = []
        section = None
        for f in FIELDS:
            if f.section != section:
                section = f.section
                lines.append(f"{'' if not lines else chr(10)}[{section}]")
            lines.append(f"{f.key} = {float(getattr(self, f.attribute))!r}  # {f.unit}, {f.description}")
        Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


DEFECT_TABLE = "defect"  # [[defect]]: the track file's local defects (read_defects)
#: a [[defect]] table's keys: (dimension, default, lowest allowed value, whether that lowest value is allowed, meaning)
DEFECT_KEYS = {
    "pad_factor": (ONE, 1.0, 0.0, False, "scales the sleeper's vertical pad stiffness and damping"),
    "ballast_factor": (ONE, 1.0, 0.0, True, "scales the sleeper's vertical ballast stiffness and damping"),
    "gap": (LENGTH, None, 0.0, True, "a hanging sleeper: the ballast carries load (in compression only) once the "
                                     "sleeper has moved down by the gap"),
}


@dataclass(frozen=True)
class Defect:
    """A local defect of one sleeper's vertical support: its sleeper (m, at (k + 1/2) d), the factors on its vertical
    pad and ballast (stiffness and damping), and a gap (m) under it (None: the ballast is linear and can pull; 0: a
    ballast that cannot pull). The rotational and longitudinal elements stay intact."""

    sleeper: float
    pad_factor: float = 1.0
    ballast_factor: float = 1.0
    gap: float | None = None

    def support(self, track: TrackParameters) -> TrackParameters:
        """The track's parameters with this sleeper's vertical pad and ballast scaled: one sleeper's support, not a
        periodic track's (its ballast may be 0, so TrackParameters' checks are not run on it)."""
        scaled = {**dataclasses.asdict(track), "k_rz": track.k_rz * self.pad_factor, "c_rz": track.c_rz * self.pad_factor,
                  "k_bz": track.k_bz * self.ballast_factor, "c_bz": track.c_bz * self.ballast_factor}
        support = object.__new__(TrackParameters)
        for name, value in scaled.items():
            object.__setattr__(support, name, value)
        return support


def read_defects(path: str | Path, spacing: float) -> tuple[Defect, ...]:
    """The [[defect]] tables of a track file (units as elsewhere: ``sleeper = "0.349 m"``, ``gap = "1 mm"``); errors
    name the defect and the key."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8")).get(DEFECT_TABLE, [])
    if not isinstance(data, list):
        raise TrackParameterError(f"{path}: defects are [[{DEFECT_TABLE}]] tables (an array of tables)")
    defects = [_defect(table, spacing, f"{path}: defect {n + 1}") for n, table in enumerate(data)]
    positions = [d.sleeper for d in defects]
    for n, x in enumerate(positions):
        if x in positions[:n]:
            raise TrackParameterError(f"{path}: defect {n + 1}: the sleeper at {x:.6g} m has a defect already")
    return tuple(defects)


def _defect(table: dict, spacing: float, where: str) -> Defect:
    unknown = set(table) - set(DEFECT_KEYS) - {"sleeper"}
    if unknown:
        raise TrackParameterError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (known: sleeper, "
                                  f"{', '.join(DEFECT_KEYS)})")
    if "sleeper" not in table:
        raise TrackParameterError(f'{where}: missing sleeper (its position, e.g. sleeper = "0.349 m")')
    values = {}
    for key, (dimension, default, *_rest) in (("sleeper", (LENGTH, None)), *DEFECT_KEYS.items()):
        try:
            values[key] = to_si(table[key], dimension) if key in table else default
        except UnitError as err:
            raise TrackParameterError(f"{where}: {key}: {err}") from None
    try:
        values["sleeper"] = sleeper_positions((values["sleeper"],), spacing)[0]
    except ValueError as err:
        raise TrackParameterError(f"{where}: {err}") from None
    for key, (_, _, lowest, allowed, meaning) in DEFECT_KEYS.items():
        value = values[key]
        if value is not None and not (math.isfinite(value) and (value >= lowest if allowed else value > lowest)):
            raise TrackParameterError(f"{where}: {key} = {value:g} must be {'>=' if allowed else '>'} {lowest:g} "
                                      f"({meaning})")
    return Defect(**values)


#: how far (m) a sleeper position given by a user may be from (k + 1/2) d: a typed decimal of a multiple of d
SLEEPER_POSITION_TOLERANCE = 1e-6


def sleeper_positions(positions: tuple[float, ...], spacing: float) -> tuple[float, ...]:
    """The sleepers at these positions (m), each snapped to (k + 1/2) d exactly; ValueError naming the nearest
    sleepers of a position that is no sleeper's, or a sleeper named twice (spacing d in m)."""
    snapped = []
    for x in positions:
        if not math.isfinite(x):
            raise ValueError(f"sleeper position {x} is not finite")
        nearest = (round(x / spacing - 0.5) + 0.5) * spacing
        if abs(x - nearest) > SLEEPER_POSITION_TOLERANCE:
            below = (math.floor(x / spacing - 0.5) + 0.5) * spacing
            raise ValueError(f"sleeper position {x:g} m is no sleeper's: sleepers stand at (k + 1/2) d "
                             f"(d = {spacing:g} m); the nearest are at {below:.6g} m and {below + spacing:.6g} m")
        if nearest in snapped:
            raise ValueError(f"sleeper at {nearest:.6g} m is named twice")
        snapped.append(nearest)
    return tuple(snapped)


def default_track_path() -> Path:
    """The built-in track: the paper's numerical application."""
    return Path(str(resources.files("railgreen") / "tracks" / "paper.toml"))


def paper_track() -> TrackParameters:
    """The paper's numerical application (rail 56 kg/m on concrete sleepers, d = 0.698 m)."""
    return TrackParameters.from_toml(default_track_path())
