"""Study files: what to sweep, over which track, vehicle and excitation, read and checked before any run starts.

A study file (TOML; docs/studies.md has the schema, ``examples/studies/`` one file per question) names the track and
kernel, the contract and vehicle, the excitation, the communication step and duration, and the swept quantities:
a grid (``[sweep]``: every combination) and/or Monte-Carlo draws (``[draws]``). :func:`load_study` reads it and
refuses a bad file naming the key and the reason (:class:`StudyFileError`); :meth:`Study.runs` expands it into runs,
each with its values and a stable id (a hash of everything that decides its result, the content of the files it reads
(track, excitation, vehicle FMU) included, so a resumed study reads back exactly the runs it has, and runs again what a
changed file changes). Running them is :mod:`railgreen.study_runner`'s job.

Quantities are SI numbers or unit strings (``"40 m/s"``, ``"0.6 mm"``), as in track files.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from .contact import CONTRACT_CONNECTIONS, CONTRACTS, ContactParameters, train_positions
from .excitation import NAMED_SPECTRA
from .kernel import KernelSettings
from .track import TrackParameters, default_track_path, sleeper_positions
from .units import UnitError, to_si
from .vehicles.half_bogie import Parameters as HalfBogieParameters

M, KG, S = (0, 1, 0), (1, 0, 0), (0, 0, 1)
#: vehicle and contact quantities a study may fix or sweep, with their dimensions (kg, m, s exponents)
VEHICLE_QUANTITIES = {"speed": (0, 1, -1), "wheelbase": M, "static_load": (1, 1, -2), "wheel_mass": KG,
                      "frame_mass": KG, "frame_pitch_inertia": (1, 2, 0), "suspension_stiffness": (1, 0, -2),
                      "suspension_damping": (1, 0, -1), "gravity": (0, 1, -2), "hertz_constant": None}
#: where a quantity goes when an FMU has no variable of the quantity's own name: (FMU variable, factor)
ALIASES = {"wheelbase": ("semi_wheelbase", 0.5), "wheel_mass": ("mass", 1.0)}
#: the defaults of the example half bogie (railgreen.vehicles) and of the RailContact FMU
VEHICLE_DEFAULTS = {**{name: getattr(HalfBogieParameters(), name) for name in VEHICLE_QUANTITIES
                       if hasattr(HalfBogieParameters, name)},
                    "wheelbase": 2 * HalfBogieParameters().semi_wheelbase,
                    "hertz_constant": ContactParameters().hertz_constant}
#: excitation kinds and their parameters: dimension (None: a number without unit), or the Python type
EXCITATIONS: dict[str, dict[str, object]] = {
    "none": {},
    "file": {"path": str},
    "spectrum": {"levels": str, "dx": M, "seed": int, "fade": M, "shortest": M},
    "track-psd": {"class": str, "dx": M, "seed": int, "fade": M},
    "dip": {"depth": M, "length": M, "angle": (0, 0, 0), "at": M, "dx": M},
    "weld": {"height": M, "length": M, "at": M, "dx": M},
    "flat": {"length": M, "radius": M, "rounded": bool, "radius_deficit": bool, "ds": M, "phase": M},
}
RANDOM_EXCITATIONS = ("spectrum", "track-psd")
KERNEL_KEYS = {"dt": ("dt", S), "memory": ("memory", S), "range": ("influence_range", M), "f_max": ("f_max", (0, 0, -1)),
               "near_time": ("near_time", S), "grid_step": ("grid_step", M)}
RUN_KEYS = {"step": S, "duration": S, "settle": S, "cross_coupling": bool, "reference": bool, "series": bool,
            "spectrum_contact": int}
#: settings a study may also sweep: the rail's cross coupling (RailContact's parameter) and the track file
SWEPT_SETTINGS = {"cross_coupling": bool, "track": str}
#: run values that name a file the run reads (its content goes into the run's id, not only its path)
FILE_VALUES = ("track", "excitation.path", "excitation.levels")
SECTIONS = {"study": {"name", "description"}, "track": {"file", "sleepers", *KERNEL_KEYS},
            "vehicle": {"contract", "model", "fmu", "connections", "contacts", "x0", "cars", "parameters"},
            "excitation": None, "run": set(RUN_KEYS), "sweep": None, "draws": {"count", "seed", "vary"}}


class StudyFileError(ValueError):
    """A study file that cannot be run: the message names the file, the key and the reason."""


@dataclass(frozen=True)
class Run:
    """One co-simulation of a study: every value that decides it (SI), and its id."""

    values: dict[str, object]
    run_id: str


@dataclass(frozen=True)
class VehicleSpec:
    """The vehicle: the example half bogie written for the contract (``fmu`` None), or a user's FMU; ``names``: the
    FMU's variable of each of the contract's vehicle-side names, ``{i}`` standing for the contact (1, 2, ...);
    ``contacts``: the contacts of one instance."""

    fmu: Path | None
    names: dict[str, str]
    contacts: int = 2


@dataclass(frozen=True)
class Study:
    """A checked study file (SI values). ``grid``: swept name -> values; ``draws``: count, seed and name ->
    (distribution, parameters)."""

    path: Path
    name: str
    kernel: KernelSettings
    contract: str
    x0: tuple[float, ...]
    vehicle: VehicleSpec
    explicit: frozenset[str]  # the quantities the file sets (fixed, swept or drawn): a user's FMU gets only these
    fixed: dict[str, object]
    grid: dict[str, list[object]]
    draws: dict[str, object]
    run: dict[str, object] = field(default_factory=dict)
    sleepers: tuple[float, ...] = ()  # m, at (k + 1/2) d: the rail's sleeper outputs recorded (Q_pad[k], ...)

    def runs(self) -> list[Run]:
        """Every run: the grid's combinations times the draws (draw d gets ``draw`` = d and, for a random
        excitation not seeded in the file, ``excitation.seed`` = d)."""
        combos = [dict(zip(self.grid, values)) for values in itertools.product(*self.grid.values())] or [{}]
        count = int(self.draws.get("count", 0))
        rng = np.random.default_rng(int(self.draws.get("seed", 1)))
        drawn = [{"draw": d + 1, **{name: draw(rng, spec) for name, spec in self.draws.get("vary", {}).items()}}
                 for d in range(count)] or [{}]
        runs, digests = [], {}  # digests: each file a run reads, its content's (read once)
        settings = self.settings_key()
        for combo, extra in itertools.product(combos, drawn):
            values = {**self.fixed, **combo, **extra}
            if (values["excitation.kind"] in RANDOM_EXCITATIONS and "excitation.seed" not in values):
                values["excitation.seed"] = int(extra.get("draw", 1))
            files = {key: values[key] for key in FILE_VALUES if Path(str(values.get(key, ""))).is_file()}
            for path in files.values():
                digests.setdefault(path, file_digest(Path(path)))
            runs.append(Run(values, run_id({**settings, "files": {k: digests[v] for k, v in files.items()}}, values)))
        return runs

    def settings_key(self) -> dict[str, object]:
        """What every run shares and its result depends on (part of each run's id)."""
        vehicle = {"spec": repr(self.vehicle), "fmu": file_digest(self.vehicle.fmu) if self.vehicle.fmu else None}
        shared = {"contract": self.contract, "x0": self.x0, "kernel": repr(self.kernel), "vehicle": vehicle,
                  "run": {k: v for k, v in self.run.items() if k not in SWEPT_SETTINGS}}
        return {**shared, "sleepers": self.sleepers} if self.sleepers else shared  # ids without sleepers as before

    def summary(self) -> dict[str, object]:
        """What the study file said, checked and in SI (OUT/study.json)."""
        return {"study": str(self.path), "name": self.name, "contract": self.contract, "x0": self.x0,
                "vehicle": {"fmu": str(self.vehicle.fmu or "example"), "names": self.vehicle.names,
                            "contacts": self.vehicle.contacts},
                "kernel": repr(self.kernel), "sleepers": self.sleepers, "run": self.run, "fixed": self.fixed,
                "grid": self.grid, "draws": self.draws}

    def contacts(self) -> int:
        """Contacts on the rail: the vehicle's per instance, one instance per x0."""
        return self.vehicle.contacts * len(self.x0)


def draw(rng: np.random.Generator, spec: tuple[str, tuple[float, float]]) -> float:
    """One draw of (distribution, (a, b)): uniform on [a, b] or normal with mean a and standard deviation b."""
    kind, (a, b) = spec
    return float(rng.uniform(a, b) if kind == "uniform" else rng.normal(a, b))


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes: what a run read from it (a run id changes when the file does)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_id(settings: dict[str, object], values: dict[str, object]) -> str:
    """16 hex digits of SHA-256 over the shared settings and the run's values (floats to the last bit)."""
    exact = {k: (float(v).hex() if isinstance(v, float) else v) for k, v in sorted(values.items())}
    return hashlib.sha256(json.dumps([settings, exact], sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_study(path: str | Path) -> Study:
    """Read and check a study file; a bad one raises :class:`StudyFileError` naming the key and the reason."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise StudyFileError(f"study file {path}: cannot be read ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise StudyFileError(f"study file {path}: not valid TOML ({err})") from None
    return StudyReader(path, data).study()


@dataclass
class StudyReader:
    """Turns a study file's tables into a :class:`Study`, one key at a time, naming the key in every error."""

    path: Path
    data: dict

    def fail(self, key: str, reason: str) -> StudyFileError:
        return StudyFileError(f"study file {self.path}: {key}: {reason}")

    def table(self, name: str) -> dict:
        value = self.data.get(name, {})
        if not isinstance(value, dict):
            raise self.fail(f"[{name}]", "must be a table")
        allowed = SECTIONS[name]
        if allowed is not None:
            for key in value:
                if key not in allowed:
                    raise self.fail(f"{name}.{key}", f"unknown key (known: {', '.join(sorted(allowed))})")
        return value

    def study(self) -> Study:
        for name in self.data:
            if name not in SECTIONS:
                raise self.fail(f"[{name}]", f"unknown table (known: {', '.join(SECTIONS)})")
        vehicle, run = self.table("vehicle"), self.run_settings()
        contract = vehicle.get("contract", "suspension")
        if contract not in CONTRACTS:
            raise self.fail("vehicle.contract", f"must be one of {', '.join(CONTRACTS)}, got {contract!r}")
        x0 = self.leading_positions(vehicle)
        track_file = self.track_file(self.table("track").get("file", "paper"), "track.file")
        fixed = {"excitation.kind": "none", "cross_coupling": run["cross_coupling"], "track": str(track_file),
                 **self.vehicle_parameters(vehicle.get("parameters", {})), **self.excitation()}
        grid = self.sweep()
        draws = self.draw_settings()
        explicit = frozenset([*vehicle.get("parameters", {}), *grid, *draws.get("vary", {})])
        study = Study(path=self.path, name=str(self.table("study").get("name", self.path.stem)),
                      kernel=self.kernel_settings(), contract=contract, x0=x0,
                      vehicle=self.vehicle_spec(vehicle, contract), explicit=explicit,
                      fixed=fixed, grid=grid, draws=draws, run=run,
                      sleepers=self.sleepers([track_file, *map(Path, grid.get("track", []))]))
        self.check_step(study)
        if run["reference"] and (study.vehicle.fmu is not None or len(x0) != 1):
            raise self.fail("run.reference", "the monolithic reference is the example half bogie's: it needs the "
                                             "example vehicle (no vehicle.fmu) and one x0")
        if not 1 <= run["spectrum_contact"] <= study.contacts():
            raise self.fail("run.spectrum_contact", f"must be a contact 1..{study.contacts()}, got {run['spectrum_contact']}")
        return study

    def leading_positions(self, table: dict) -> tuple[float, ...]:
        """Each vehicle instance's x0 (m): ``x0`` (a value or a list), or a train of ``cars`` cars (one half bogie
        per bogie, railgreen.contact.train_positions)."""
        if "cars" in table:
            if "x0" in table:
                raise self.fail("vehicle.cars", "give either x0 or cars")
            try:
                return train_positions(self.quantity("vehicle.cars", table["cars"], int))[::2]
            except ValueError as err:
                raise self.fail("vehicle.cars", str(err)) from None
        x0 = table.get("x0", 0.0)
        return tuple(self.quantity("vehicle.x0", v, M) for v in (x0 if isinstance(x0, list) else [x0]))

    def vehicle_spec(self, table: dict, contract: str) -> VehicleSpec:
        """The example half bogie, or the user's FMU with its connection table checked against its variables."""
        if table.get("model", "example") != "example":
            raise self.fail("vehicle.model", "must be 'example' (the half bogie of railgreen.vehicles); give a vehicle "
                                             "FMU of your own as vehicle.fmu")
        to_rail, to_vehicle = CONTRACT_CONNECTIONS[contract]
        own = [*to_rail.values(), *to_vehicle]  # the contract's vehicle-side names
        connections = table.get("connections", {})
        contacts = self.quantity("vehicle.contacts", table.get("contacts", 2), int)
        if "fmu" not in table:
            if connections or contacts != 2:
                raise self.fail("vehicle.connections" if connections else "vehicle.contacts",
                                "only with vehicle.fmu (the example half bogie has two contacts, named as the contract)")
            return VehicleSpec(None, {n: f"{n}[{{i}}]" for n in own})
        if not isinstance(connections, dict) or not all(isinstance(v, str) for v in connections.values()):
            raise self.fail("vehicle.connections", "must be a table of names, e.g. za = \"za_{i}\"")
        for name in connections:
            if name not in own:
                raise self.fail(f"vehicle.connections.{name}", f"the {contract} contract's vehicle side has "
                                                               f"{', '.join(own)}")
        if contacts < 1:
            raise self.fail("vehicle.contacts", f"must be >= 1, got {contacts}")
        path = self.relative(str(table["fmu"]))
        try:
            variables = {v.name for v in read_model_description(str(path)).modelVariables}
        except Exception as err:  # fmpy raises what the zip and XML readers raise
            raise self.fail("vehicle.fmu", f"{path} is not a readable FMU ({err})") from None
        names = {n: connections.get(n, f"{n}[{{i}}]") for n in own}
        for name, pattern in names.items():
            missing = [pattern.format(i=i) for i in range(1, contacts + 1) if pattern.format(i=i) not in variables]
            if missing:
                raise self.fail(f"vehicle.connections.{name}", f"{path.name} has no variable {missing[0]!r} (the "
                                                               f"contract's {name} of contact {pattern!r})")
        return VehicleSpec(path, names, contacts)

    def quantity(self, key: str, value: object, dimension: object) -> object:
        """A value of the given dimension (SI float), Python type (bool, int, str) or number (None)."""
        if dimension is bool or dimension is str:
            if not isinstance(value, dimension):
                raise self.fail(key, f"must be {'true or false' if dimension is bool else 'a string'}, got {value!r}")
            return value
        if dimension is int:
            if not isinstance(value, int) or isinstance(value, bool):
                raise self.fail(key, f"must be an integer, got {value!r}")
            return value
        if dimension is None:  # SI number only (the Hertz constant, N/m^1.5, has no unit the parser knows)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.fail(key, f"must be a number in SI units, got {value!r}")
            number = float(value)
        else:
            try:
                number = to_si(value, dimension)
            except UnitError as err:
                raise self.fail(key, str(err)) from None
        if not math.isfinite(number):
            raise self.fail(key, f"must be finite, got {value!r}")
        return number

    def vehicle_parameters(self, table: dict) -> dict[str, object]:
        if not isinstance(table, dict):
            raise self.fail("vehicle.parameters", "must be a table")
        values = dict(VEHICLE_DEFAULTS)
        for name, value in table.items():
            values[name] = self.quantity(f"vehicle.parameters.{name}", value, self.dimension_of(f"vehicle.parameters.{name}", name))
        return values

    def dimension_of(self, key: str, name: str) -> object:
        """The dimension of a swept or fixed name: a vehicle quantity or ``excitation.<parameter>``."""
        if name.startswith("excitation."):
            kind = self.data.get("excitation", {}).get("kind", "none")
            parameter = name.removeprefix("excitation.")
            if parameter not in EXCITATIONS.get(kind, {}):
                raise self.fail(key, f"the {kind!r} excitation has no parameter {parameter!r} "
                                     f"(it has: {', '.join(EXCITATIONS.get(kind, {})) or 'none'})")
            return EXCITATIONS[kind][parameter]
        known = {**VEHICLE_QUANTITIES, **SWEPT_SETTINGS}
        if name not in known:
            raise self.fail(key, f"unknown quantity {name!r} (known: {', '.join(known)}, excitation.<parameter>)")
        return known[name]

    def excitation(self) -> dict[str, object]:
        table = self.data.get("excitation", {})
        if not isinstance(table, dict):
            raise self.fail("[excitation]", "must be a table")
        kind = table.get("kind", "none")
        if kind not in EXCITATIONS:
            raise self.fail("excitation.kind", f"must be one of {', '.join(EXCITATIONS)}, got {kind!r}")
        values: dict[str, object] = {"excitation.kind": kind}
        for key, value in table.items():
            if key != "kind":
                values[f"excitation.{key}"] = self.quantity(f"excitation.{key}", value,
                                                            self.dimension_of(f"excitation.{key}", f"excitation.{key}"))
        for key in ("path", "levels"):  # files relative to the study file; levels may name a built-in spectrum
            name = values.get(f"excitation.{key}")
            if name is not None and not (key == "levels" and name in NAMED_SPECTRA):
                values[f"excitation.{key}"] = str(self.relative(str(name)))
        return values

    def sweep(self) -> dict[str, list[object]]:
        grid: dict[str, list[object]] = {}
        for name, values in self.table("sweep").items():
            key = f"sweep.{name}"
            if not isinstance(values, list) or not values:
                raise self.fail(key, "must be a non-empty list of values")
            name = "excitation.seed" if name == "seed" else name
            grid[name] = [self.quantity(key, v, self.dimension_of(key, name)) for v in values]
            if name == "track":
                grid[name] = [str(self.track_file(v, key)) for v in grid[name]]
        return grid

    def draw_settings(self) -> dict[str, object]:
        table = self.table("draws")
        if not table:
            return {}
        count = self.quantity("draws.count", table.get("count", 1), int)
        if count < 1:
            raise self.fail("draws.count", f"must be >= 1, got {count}")
        vary = {}
        for name, spec in table.get("vary", {}).items():
            key = f"draws.vary.{name}"
            if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("uniform", "normal")):
                raise self.fail(key, "must be {uniform = [low, high]} or {normal = [mean, standard deviation]}")
            kind, pair = next(iter(spec.items()))
            dimension = self.dimension_of(key, name)
            if not isinstance(pair, list) or len(pair) != 2 or dimension in (bool, str, int):
                raise self.fail(key, f"{kind} takes two quantities of {name}")
            vary[name] = (kind, tuple(float(self.quantity(key, v, dimension)) for v in pair))
        return {"count": count, "seed": self.quantity("draws.seed", table.get("seed", 1), int), "vary": vary}

    def run_settings(self) -> dict[str, object]:
        table = self.table("run")
        run = {"step": 1e-3, "duration": 0.5, "settle": 0.0, "cross_coupling": True, "reference": False, "series": True,
               "spectrum_contact": 1}
        for key, value in table.items():
            run[key] = self.quantity(f"run.{key}", value, RUN_KEYS[key])
        for key in ("step", "duration"):
            if not run[key] > 0:
                raise self.fail(f"run.{key}", f"must be > 0, got {run[key]!r}")
        if not 0 <= run["settle"] < run["duration"]:
            raise self.fail("run.settle", f"must be in [0, duration), got {run['settle']!r}")
        return run

    def relative(self, text: str) -> Path:
        """A path from the file, relative to the study file's folder."""
        return (self.path.parent / text).resolve()

    def track_file(self, name: str, key: str) -> Path:
        """A track file ("paper": the built-in one), checked."""
        path = default_track_path() if name == "paper" else self.relative(str(name))
        try:
            TrackParameters.from_toml(path)
        except (ValueError, OSError) as err:
            raise self.fail(key, str(err)) from None
        return path

    def sleepers(self, tracks: list[Path]) -> tuple[float, ...]:
        """``track.sleepers``: positions (m) that are sleepers' ((k + 1/2) d) on every track the study runs."""
        values = self.table("track").get("sleepers", [])
        if not isinstance(values, list):
            raise self.fail("track.sleepers", f'must be a list of positions, e.g. ["-0.349 m", "0.349 m"], '
                                              f"got {values!r}")
        positions = tuple(self.quantity("track.sleepers", v, M) for v in values)
        snapped = positions
        for track in dict.fromkeys(tracks):
            try:
                snapped = sleeper_positions(positions, TrackParameters.from_toml(track).d)
            except ValueError as err:
                raise self.fail("track.sleepers", f"{err} (track {track.name})") from None
        return snapped

    def kernel_settings(self) -> KernelSettings:
        values = {KERNEL_KEYS[k][0]: self.quantity(f"track.{k}", v, KERNEL_KEYS[k][1])
                  for k, v in self.table("track").items() if k in KERNEL_KEYS}
        try:
            return KernelSettings(**values)
        except ValueError as err:
            raise self.fail("[track]", str(err)) from None

    def check_step(self, study: Study) -> None:
        ratio = study.run["step"] / study.kernel.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise self.fail("run.step", f"must be a whole multiple of the kernel's dt ({study.kernel.dt:g} s), "
                                        f"got {study.run['step']:g} s")
