"""A rail that carries the wheel contact: per contact the Hertz spring and, by contract, the unsprung mass and
the primary suspension, solved implicitly with the rail at every kernel sample (numpy only, free of FMI).

Contracts (:data:`CONTRACTS`; what the vehicle model keeps, what it exchanges per contact i):

* ``suspension``: rail side = unsprung mass + primary spring and damper + Hertz contact. In: the vehicle's
  attachment point above the wheel ``za``, ``vza`` (m, m/s), the contact's ``x``, ``v``. Out: ``S`` (N, the
  suspension force pushing the vehicle up), ``S_mean`` (its mean over the last step), ``S_apply`` (what to
  apply over the next step), ``z``, ``vz``, ``F``, ``w``. The vehicle is then its sprung part only.
* ``wheel``: rail side = unsprung mass + Hertz contact. In: ``S`` (N, the suspension force on the wheel,
  positive down), ``x``, ``v``. Out: ``z``, ``vz``, ``F``, ``F_mean``, ``w``.
* ``hertz``: rail side = the Hertz contact only. In: the wheel's ``z``, ``vz``, ``x``, ``v``. Out: ``F``,
  ``F_mean``, ``F_apply``, ``w``.

A track's defective sleepers (:mod:`railgreen.defects`) are standing sources of the rail's stream after the
contacts, their forces solved with the contacts at every sample; sleeper outputs (Q_pad, Q_ballast, z_sleeper) come
from one more stream per quantity, fed the same sources.

Every contract also takes ``r_wheel`` (m, wheel-fixed roughness, held over a step); the rail-fixed roughness
(a table and a sine, :class:`Roughness`) is evaluated at each contact's position at every sample, and so is a
wheel-fixed profile (:class:`WheelProfile`, a flat or an out-of-round wheel) at the distance each contact has
rolled since its start.

Coordinates: ``z``, ``za`` are displacements from the static equilibrium of the start, positive down (a vehicle
at rest in equilibrium sends zeros); ``w`` (m) and ``F`` (N) are absolute. Per contact and kernel sample dt:

    m z'' = S + m g - F,    S = S0 + k (za - z) + c (vza - vz)    (``wheel``: S is the input)
    F = C_H max(d, 0)^1.5,  d = z + z_eq - w + r,    w = w_known + C0 F    (RailStream.predicted, compliance_matrices)

Newmark's average acceleration makes z linear in F, so the forces are the root of one monotone scalar equation
per contact (:func:`contact_forces`): the stiff contact never sees a delayed rail. Within a communication
step the inputs are extrapolated linearly to each sample: x with v, za with vza, z with vz, S from the last two
points. For ``hertz`` the wheel's motion within a step is predicted by an interface model: a proxy of the
wheel's mass, started from the vehicle's z, vz, driven by the contact force solved with it and by the
non-contact force the vehicle's last step implies (Q = F applied + m dvz / h, held); ``mass = 0`` gives plain
linear extrapolation. What a vehicle applies over a step (``S_apply``, ``F_apply``, for a master that steps all
FMUs from the same exchanged values, as libcosim, Ecos and fmpy scripts do) is the last step's mean
extrapolated by one step and corrected by the impulse the vehicle has received beyond the rail's: over time the
two exchange the same impulse. The start is the static equilibrium under F0 = S0 + m g (``wheel``: the S it is
started with), the loads having moved at their speeds for ever (:meth:`RailStream.start`).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .defects import Defects, solve_sample
from .kernel import SLEEPER_QUANTITIES, GreenKernel
from .railtrack import sleeper_streams
from .streaming import RailStream, format_real
from .wheel import hertz_root

CONTRACTS = ("suspension", "wheel", "hertz")
#: how the vehicle integrates the force it holds over a step (the RailContact parameter ``trapezoidal_vehicle``):
#: ``hold``, as applied over the whole step (an exact zero-order hold, RK4, any one-step method); ``trapezoidal``,
#: Newmark's average acceleration, the step's start taking the force of the step before
VEHICLE_INTEGRATIONS = ("hold", "trapezoidal")
#: the inputs of each contract (per contact), in the order of the model's variable list
CONTRACT_INPUTS = {"suspension": ("za", "vza", "x", "v", "r_wheel"), "wheel": ("S", "x", "v", "r_wheel"),
                   "hertz": ("z", "vz", "x", "v", "r_wheel")}
CONTRACT_OUTPUTS = {"suspension": ("S", "S_mean", "S_apply", "z", "vz", "F", "w"), "wheel": ("z", "vz", "F", "F_mean", "w"),
                    "hertz": ("F", "F_mean", "F_apply", "w")}

#: how a vehicle model connects to each contract, per contact: (rail input <- vehicle output, vehicle input <- rail
#: output), for a master that steps all FMUs from the same exchanged values (the example vehicles' names)
CONTRACT_CONNECTIONS = {"suspension": ({"za": "za", "vza": "vza", "x": "x", "v": "v"}, {"S": "S_apply"}),
                        "wheel": ({"S": "S", "x": "x", "v": "v"}, {"z": "z", "vz": "vz"}),
                        "hertz": ({"z": "z", "vz": "vz", "x": "x", "v": "v"}, {"F": "F_apply"})}


@dataclass(frozen=True)
class ContactParameters:
    """Shared by all contacts. SI: mass kg (``hertz``: the interface model's), static_load N (S0: the static
    suspension force; ``wheel``: the start value of S), hertz_constant N/m^1.5, suspension stiffness N/m and
    damping N s/m (``suspension`` only), gravity m/s^2 (on the unsprung mass)."""

    mass: float = 600.0
    static_load: float = 60000.0
    hertz_constant: float = 9.4e10
    suspension_stiffness: float = 1.2e6
    suspension_damping: float = 1e4
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")
        if self.hertz_constant <= 0:
            raise ValueError(f"hertz_constant must be > 0, got {self.hertz_constant!r}")

    @property
    def static_force(self) -> float:
        """F0 = S0 + m g, N: the contact force of the static equilibrium."""
        return self.static_load + self.mass * self.gravity


#: m: the coach length over the couplers of :func:`train_positions` (a regional or intercity coach: the author's choice
#: within the common 24-26.4 m, not a cited vehicle); the neighbouring cars' nearest wheels are then 4.5 m apart
COACH_LENGTH = 24.5


def train_positions(cars: int = 4, wheelbase: float = 2.5, bogie_centres: float = 17.5,
                    car_length: float = COACH_LENGTH) -> tuple[float, ...]:
    """x (m) of every wheel of a train on one rail at t = 0, front to back: the leading wheel at 0, the others behind
    it (negative), two bogies per car with their centres `bogie_centres` m apart, two wheels per bogie `wheelbase`
    m apart, cars `car_length` m long over the couplers (so the neighbouring cars' nearest wheels are car_length -
    bogie_centres - wheelbase apart). 4 cars: 16 contacts, the RailContact FMU's x[1..16]."""
    if not (isinstance(cars, int) and cars >= 1):
        raise ValueError(f"cars must be an integer >= 1, got {cars!r}")
    for name, value in (("wheelbase", wheelbase), ("bogie_centres", bogie_centres), ("car_length", car_length)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite length > 0 m, got {value!r}")
    if not bogie_centres > wheelbase:
        raise ValueError(f"bogie_centres must be > wheelbase ({wheelbase} m): the two bogies of a car would overlap, "
                         f"got {bogie_centres!r}")
    if not car_length > bogie_centres + wheelbase:
        raise ValueError(f"car_length must be > bogie_centres + wheelbase ({bogie_centres + wheelbase} m): the "
                         f"neighbouring cars' bogies would overlap, got {car_length!r}")
    car = (0.0, -wheelbase, -bogie_centres, -bogie_centres - wheelbase)
    return tuple(offset - k * car_length for k in range(cars) for offset in car)


class RoughnessFileError(ValueError):
    """A roughness file that cannot be used (the message names the file, the line and what is wrong)."""


def table_value(table: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    """r at x of a table (x points, r values; m): linear between its points, zero outside."""
    return np.interp(x, *table, left=0.0, right=0.0)


def table_slope(table: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    """dr/dx at x of a table: the slope of the segment x lies in (x_j <= x < x_j+1), zero outside."""
    table_x, table_r = table
    segment = np.clip(np.searchsorted(table_x, x, side="right") - 1, 0, table_x.size - 2)
    slopes = np.diff(table_r) / np.diff(table_x)
    return np.where((x >= table_x[0]) & (x < table_x[-1]), slopes[segment], 0.0)


@dataclass(frozen=True)
class Roughness:
    """Rail-fixed roughness r(x), m (positive: a bump toward the wheel): a table (linear between its points,
    zero outside) plus a sine a sin(2 pi x / wavelength)."""

    x: tuple[float, ...] = ()
    r: tuple[float, ...] = ()
    amplitude: float = 0.0
    wavelength: float = 1.0
    _table: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:  # the table as arrays once: it is read at every kernel sample
        object.__setattr__(self, "_table", (np.asarray(self.x, dtype=float), np.asarray(self.r, dtype=float)))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        value = self.amplitude * np.sin(2 * np.pi * x / self.wavelength)
        if self.x:
            value = value + table_value(self._table, x)
        return value

    def slope(self, x: np.ndarray) -> np.ndarray:
        """dr/dx at x (the table's slope of the segment x lies in, zero outside)."""
        x = np.asarray(x, dtype=float)
        k = 2 * np.pi / self.wavelength
        value = self.amplitude * k * np.cos(k * x)
        if self.x:
            value = value + table_slope(self._table, x)
        return value


def read_csv_table(path: Path, header: tuple[str, ...], what: str, units: str) -> list[list[str]]:
    """The rows after the header line of a CSV (the first data row is line 2); RoughnessFileError naming `what` and
    the file if it cannot be read or its first line is not `header` (whose `units` the message states)."""
    try:
        with Path(path).open(newline="") as stream:
            rows = list(csv.reader(stream))
    except OSError as err:
        raise RoughnessFileError(f"{what} {path}: cannot be read ({err.strerror})") from None
    if not rows or tuple(cell.strip() for cell in rows[0]) != header:
        raise RoughnessFileError(f"{what} {path}: the first line must be the header '{','.join(header)}' ({units})")
    return rows[1:]


@dataclass(frozen=True)
class WheelProfile:
    """Wheel-fixed roughness r_w(s), m (positive: a bump toward the rail; a flat is r <= 0), over the rolled
    distance s (m): a table from s = 0 to the circumference C = s[-1], r(C) = r(0), linear between its points and
    periodic. phase (m, 0 <= phase < C): the s of the wheel's contact point when its contact is at its start
    position; after the contact has moved by a distance d (m, x - x_start) the roughness is r_w((phase + d) mod C)."""

    s: tuple[float, ...]
    r: tuple[float, ...]
    phase: float = 0.0
    _table: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.s) < 2 or len(self.s) != len(self.r) or not np.all(np.diff(self.s) > 0):
            raise ValueError("a wheel profile needs at least two points, s strictly increasing")
        problem = periodicity_problem(self.s, self.r)
        if problem:
            raise ValueError(problem[1])
        if not 0 <= self.phase < self.circumference:
            raise ValueError(f"phase = {format_real(self.phase)} m must be >= 0 and below the wheel circumference "
                             f"{format_real(self.circumference)} m (the profile's last s)")
        object.__setattr__(self, "_table", (np.asarray(self.s, dtype=float), np.asarray(self.r, dtype=float)))

    @property
    def circumference(self) -> float:
        """C, m: the profile's period."""
        return self.s[-1]

    def rolled(self, distance: float) -> float:
        """s = (phase + distance) mod C in [0, C), m (fmod, then one period added or taken: the native runtime's
        arithmetic)."""
        s = math.fmod(self.phase + distance, self.circumference)
        if s < 0:
            s += self.circumference
        return s - self.circumference if s >= self.circumference else s

    def __call__(self, distance: float) -> float:
        """r_w (m) after the contact has moved distance m from its start."""
        return float(table_value(self._table, self.rolled(distance)))

    def slope(self, distance: float) -> float:
        """dr_w/ds (m/m) there."""
        return float(table_slope(self._table, self.rolled(distance)))


def wheel_roughness(profiles: tuple[WheelProfile | None, ...], distance: np.ndarray,
                    slope: bool = False) -> np.ndarray:
    """Per contact its wheel's roughness r_w (m; slope: dr_w/ds) after moving distance m from its start; 0 where
    the contact carries no profile (None)."""
    return np.array([0.0 if p is None else (p.slope(d) if slope else p(d)) for p, d in zip(profiles, distance)])


def periodicity_problem(s: tuple[float, ...], r: tuple[float, ...]) -> tuple[int, str] | None:
    """(row, reason) if a wheel profile's s does not start at 0 or its last r differs from its first (row 0 is the
    first point), else None."""
    if s[0] != 0:
        return 0, f"s must start at 0 (the rolled distance), got {format_real(s[0])}"
    if r[-1] != r[0]:
        return len(r) - 1, (f"the last r must equal the first ({format_real(r[-1])} != {format_real(r[0])}): the "
                            f"profile is periodic, its last s the circumference")
    return None


def read_roughness(path: Path, columns: tuple[str, str] = ("x", "r"),
                   what: str = "roughness") -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(x, r) of a roughness CSV: header ``x,r`` (metres; or the columns given), at least two rows, finite, x
    strictly increasing. what: the file's name in messages."""
    path = Path(path)
    values = []
    for line, row in enumerate(read_csv_table(path, columns, f"{what} file", "metres"), start=2):
        try:
            x, r = (float(cell) for cell in row)
        except ValueError:
            raise RoughnessFileError(f"{what} file {path}, line {line}: expected two numbers {','.join(columns)}, got {row}") from None
        if not (math.isfinite(x) and math.isfinite(r)):
            raise RoughnessFileError(f"{what} file {path}, line {line}: values must be finite, got {row}")
        if values and not x > values[-1][0]:
            raise RoughnessFileError(f"{what} file {path}, line {line}: {columns[0]} must increase strictly ({x} "
                                     f"after {values[-1][0]})")
        values.append((x, r))
    if len(values) < 2:
        raise RoughnessFileError(f"{what} file {path}: needs at least two rows, has {len(values)}")
    x, r = zip(*values)
    return tuple(x), tuple(r)


def read_wheel_roughness(path: Path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(s, r) of a wheel roughness CSV: header ``s,r`` (metres), the checks of :func:`read_roughness`, s from 0 to
    the circumference C (the last s), the last r equal to the first (periodic)."""
    s, r = read_roughness(path, columns=("s", "r"), what="wheel roughness")
    problem = periodicity_problem(s, r)
    if problem:
        row, reason = problem
        raise RoughnessFileError(f"wheel roughness file {path}, line {row + 2}: {reason}")
    return s, r


def contact_forces(base: np.ndarray, slopes: np.ndarray, hertz_constant: float, guess: np.ndarray) -> np.ndarray:
    """F (N) with F_i = C_H max(base_i - sum_j slopes_ij F_j, 0)^1.5 (base m, slopes m/N): Gauss-Seidel over the
    contacts, each a scalar Hertz root, to 1e-13 of the force (the off-diagonal slopes, through the rail or a
    vehicle frame, are small beside the diagonal ones)."""
    force = np.array(guess, dtype=float)
    for _ in range(100):
        previous = force.copy()
        for i in range(force.size):
            others = slopes[i] @ force - slopes[i, i] * force[i]
            force[i] = hertz_root(base[i] - others, slopes[i, i], hertz_constant)
        if np.max(np.abs(force - previous)) <= 1e-13 * max(np.max(np.abs(force)), 1.0):
            return force
    raise ArithmeticError("the contact forces did not converge (off-diagonal compliances too large)")


@dataclass
class Unsprung:
    """The per-contact state at the last sample: z (m, from the start's equilibrium), vz (m/s), az (m/s^2),
    contact force F (N) and suspension force S (N)."""

    z: np.ndarray
    vz: np.ndarray
    az: np.ndarray
    force: np.ndarray
    suspension: np.ndarray


@dataclass
class Exchange:
    """Per contact, what the communication points carry (N, or m/s for ``before`` of hertz): the mean of the
    exchanged force (S or F) over the last step and the one before, the force a Jacobi master's vehicle holds
    over the next step (``applied``, the output S_apply / F_apply), the force it applied in effect over the last
    step (``given``) and will apply over the next (``effective``: :func:`held_output`), the impulse it has
    received beyond the rail's (``debt``, N s), the interface model's load Q (hertz), the vehicle input of the
    last point that is extrapolated from it (S for wheel, vz for hertz); ``span``: the last step, s."""

    mean: np.ndarray
    previous_mean: np.ndarray
    applied: np.ndarray
    given: np.ndarray
    debt: np.ndarray
    proxy_load: np.ndarray
    before: np.ndarray
    effective: np.ndarray
    span: float = 0.0

    @classmethod
    def at_rest(cls, force: np.ndarray, before: np.ndarray) -> Exchange:
        """The exchange of a static start: every mean and applied force the static one, no debt."""
        return cls(*(np.array(force, float) for _ in range(4)), np.zeros_like(force, dtype=float),
                   np.array(force, float), np.array(before, float), np.array(force, float))

    def arrays(self) -> list[np.ndarray]:
        return [getattr(self, f.name) for f in fields(self) if f.name != "span"]


def held_output(effective: np.ndarray, held: np.ndarray, vehicle_integration: str) -> np.ndarray:
    """The force (N) to hold over the next step so that the vehicle applies `effective` over it in effect: itself
    for a vehicle that applies the held force over the whole step (``hold``); 2 effective - held for one that
    integrates by the trapezoidal rule (``trapezoidal``: its step's impulse is h (F_before + F_held) / 2, F_before
    the force it held over the last step, `held`). The trapezoidal vehicle's state sees only such means; the held
    sequence itself may alternate about them."""
    return effective if vehicle_integration == "hold" else 2 * effective - held


class ContactRail:
    """N contacts of one contract on a rail kernel: start, sub-step at the kernel dt, outputs (no FMI)."""

    def __init__(self, kernel: GreenKernel, contract: str, contacts: int, parameters: ContactParameters,
                 roughness: Roughness = Roughness(), cross_coupling: bool = True, method: str = "fast",
                 wheel_profiles: tuple[WheelProfile | None, ...] = (), vehicle_integration: str = "hold",
                 sleepers: tuple[float, ...] = (), sleeper_kernels: tuple[GreenKernel, ...] = (),
                 defects: Defects | None = None) -> None:
        """wheel_profiles: per contact its wheel's profile or None (default: none); vehicle_integration: how the
        vehicle integrates the S_apply / F_apply it holds over a step (:data:`VEHICLE_INTEGRATIONS`); sleepers:
        positions (m, at (k + 1/2) d) whose rail-seat force, ballast force and displacement are outputs, from
        sleeper_kernels (:func:`~railgreen.railtrack.sleeper_streams`); defects: the track's defective sleepers
        (railgreen.defects), whose forces are sources of the streams after the contacts'."""
        self.defects = defects if defects is not None and defects.count else None
        if self.defects is not None and not cross_coupling:
            raise ValueError("defects need cross_coupling: a defective sleeper's force acts on every contact")
        if contract not in CONTRACTS:
            raise ValueError(f"contract must be one of {CONTRACTS}, got {contract!r}")
        if vehicle_integration not in VEHICLE_INTEGRATIONS:
            raise ValueError(f"vehicle_integration must be one of {VEHICLE_INTEGRATIONS}, got {vehicle_integration!r}")
        self.vehicle_integration = vehicle_integration
        if wheel_profiles and len(wheel_profiles) != contacts:
            raise ValueError(f"{len(wheel_profiles)} wheel profiles for {contacts} contacts")
        self.kernel, self.contract, self.contacts = kernel, contract, int(contacts)
        self.parameters, self.roughness = parameters, roughness
        self.wheel_profiles = tuple(wheel_profiles) or (None,) * self.contacts
        sources = self.contacts + self.defect_count
        self.stream = RailStream(kernel, sources, cross_coupling=cross_coupling, method=method)
        self.sleeper_streams = sleeper_streams(kernel, sleeper_kernels, sources, sleepers, method) if sleepers else []
        self.sleepers = np.array(sleepers, float)
        self.defect_force = np.zeros(self.defect_count)  # R (N, down on the rail) at the last sample
        self.defect_values = np.zeros((3, self.defect_count))  # the defective sleepers' Q_pad, Q_ballast (N), z (m)
        self.state: Unsprung | None = None
        self.exchange: Exchange | None = None
        self.offset = np.zeros(self.contacts)  # z_eq, m: absolute wheel position of z = 0
        self.w = np.zeros(self.contacts)  # rail displacement at the contacts now, m
        self.origin = np.zeros(self.contacts)  # x_start, m: where each contact started (its wheel has rolled x - x_start)
        self.time = 0.0  # s since the start

    # ---- start --------------------------------------------------------------------------------------
    def start(self, inputs: dict[str, np.ndarray]) -> None:
        """Static equilibrium at the inputs' positions, the loads having moved at their speeds for ever."""
        p, x, v = self.parameters, inputs["x"], inputs["v"]
        load = inputs["S"] + p.mass * p.gravity if self.contract == "wheel" else np.full(self.contacts, p.static_force)
        forces, positions, speeds = self._sources(load, x, v)
        for stream in self.streams():
            stream.start(forces, positions, static=True, speeds=speeds)
        w0 = self.stream.displacements()[: self.contacts]
        if self.defects is not None:
            self.defects.start(self.stream.displacements()[self.contacts:])
            self.defect_force[:], self.defect_values[:] = 0.0, 0.0
        self.origin = np.array(x, float)
        r0 = self._roughness(inputs, x)
        rolled = np.zeros(self.contacts)
        slope = self.roughness.slope(x) + wheel_roughness(self.wheel_profiles, rolled, slope=True)
        vz0 = -v * slope  # the wheel already follows the rail's and its own roughness: no start impact
        vehicle_z = {"suspension": "za", "hertz": "z"}.get(self.contract)  # the vehicle's z of the wheel at the start
        z0 = np.array(inputs[vehicle_z], float) if vehicle_z else np.zeros(self.contacts)
        self.offset = w0 + (load / p.hertz_constant) ** (2 / 3) - r0 - z0
        if self.contract == "hertz":
            vz0 = inputs["vz"]
        suspension = self._suspension_force(inputs, 0.0, z0, vz0) if self.contract == "suspension" else load - p.mass * p.gravity
        az = (suspension + p.mass * p.gravity - load) / p.mass if p.mass > 0 else np.zeros(self.contacts)
        self.state = Unsprung(z=np.array(z0, float), vz=np.array(vz0, float), az=az, force=load.copy(),
                              suspension=np.array(suspension, float))
        exchanged = self.state.suspension if self.contract == "suspension" else self.state.force
        self.exchange = Exchange.at_rest(exchanged, vz0 if self.contract == "hertz" else inputs.get("S", load))
        self.exchange.proxy_load = load.copy()
        self.w = w0
        self.time = 0.0

    # ---- stepping -----------------------------------------------------------------------------------
    def step(self, inputs: dict[str, np.ndarray], samples: int) -> None:
        """Advance `samples` kernel samples from the current communication point, whose inputs these are."""
        dt, state, exchange = self.kernel.dt, self.state, self.exchange
        span = samples * dt
        if self.contract == "hertz":
            self._start_proxy(inputs)
        if self.contract == "wheel":  # S linear from the last two points (held at the first step)
            slope = (inputs["S"] - exchange.before) / exchange.span if exchange.span > 0 else np.zeros(self.contacts)
            inputs = {**inputs, "S_slope": slope}
        impulse = np.zeros(self.contacts)
        for k in range(1, samples + 1):
            before = state.suspension if self.contract == "suspension" else state.force
            self._advance_sample(inputs, k * dt)
            after = state.suspension if self.contract == "suspension" else state.force
            impulse += 0.5 * (before + after)
        self._exchange(impulse / samples, span, inputs)
        self.time += span

    def _exchange(self, mean: np.ndarray, span: float, inputs: dict[str, np.ndarray]) -> None:
        """After a step: its mean force, and the force to apply over the next one (a Jacobi master): in effect the
        mean extrapolated by one step, less the impulse the vehicle has received beyond the rail's, spread over
        it; held as the vehicle's integration needs it (:func:`held_output`)."""
        e = self.exchange
        e.given = e.effective
        e.debt = e.debt + span * (e.given - mean)
        e.previous_mean, e.mean = e.mean, mean
        e.effective = 2 * mean - e.previous_mean - e.debt / span
        e.applied = held_output(e.effective, e.applied, self.vehicle_integration)
        e.before = np.array(inputs["vz"] if self.contract == "hertz" else inputs.get("S", e.before), float)
        e.span = span

    def _start_proxy(self, inputs: dict[str, np.ndarray]) -> None:
        """hertz: the interface model starts at the vehicle's z, vz, with the load Q the vehicle's last step
        implies (a Jacobi master's vehicle applied the F_apply of the point before: Q = that + m dvz / h)."""
        state, p, e = self.state, self.parameters, self.exchange
        if e.span > 0:
            e.proxy_load = e.given + p.mass * (inputs["vz"] - e.before) / e.span
        state.z, state.vz = np.array(inputs["z"], float), np.array(inputs["vz"], float)
        state.az = (e.proxy_load - state.force) / p.mass if p.mass > 0 else np.zeros(self.contacts)

    def _advance_sample(self, inputs: dict[str, np.ndarray], tau: float) -> None:
        """One kernel sample, tau s after the communication point: solve each contact with the rail, then commit."""
        x = inputs["x"] + inputs["v"] * tau
        forces, positions, speeds = self._sources(self.state.force, x, inputs["v"])
        c0, c1 = self.stream.compliance_matrices(speeds)
        w_known = self.stream.predicted(0, speeds) + c1 @ forces
        roughness = self._roughness(inputs, x)
        if self.defects is None:
            force = self._contact_solve(inputs, tau, w_known, c0, roughness)
            self.w = w_known + c0 @ force
        else:
            force = self._solve_with_defects(inputs, tau, w_known, c0, roughness)
        self.state.force = force
        for stream in self.streams():
            stream.advance(1)
            stream.set_inputs(*self._sources(force, x, inputs["v"])[:2])

    def _contact_solve(self, inputs: dict[str, np.ndarray], tau: float, w_known: np.ndarray, c0: np.ndarray,
                       roughness: np.ndarray) -> np.ndarray:
        """The contact forces (N) of one sample with the rail's w = w_known + c0 F at the contacts (the wheels'
        state moves on)."""
        p, state = self.parameters, self.state
        if self.contract == "hertz" and p.mass == 0:
            z, vz = inputs["z"] + inputs["vz"] * tau, np.array(inputs["vz"], float)
            force = contact_forces(z + self.offset - w_known + roughness, c0, p.hertz_constant, state.force)
            state.z, state.vz = z, vz
            return force
        return self._implicit_wheel(inputs, tau, w_known, c0, roughness)

    def _solve_with_defects(self, inputs: dict[str, np.ndarray], tau: float, w_known: np.ndarray, c0: np.ndarray,
                            roughness: np.ndarray) -> np.ndarray:
        """One sample's contact forces with the defects' (railgreen.defects.solve_sample), the wheels' state as it
        was before each try."""
        wheels = [np.array(getattr(self.state, f.name), float) for f in fields(Unsprung)]

        def contact_solve(known: np.ndarray, compliance: np.ndarray) -> np.ndarray:
            self.state = Unsprung(*(a.copy() for a in wheels))
            return self._contact_solve(inputs, tau, known, compliance, roughness)

        force, self.w, self.defect_force, self.defect_values = solve_sample(
            self.defects, self.kernel.dt, w_known, c0, self.contacts, contact_solve)
        return force

    @property
    def defect_count(self) -> int:
        return 0 if self.defects is None else self.defects.count

    def _sources(self, force: np.ndarray, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """The streams' sources: the contacts' (force N, position m, speed m/s), then the defects' (standing)."""
        if self.defects is None:
            return force, x, v
        return (np.concatenate([force, self.defect_force]), np.concatenate([x, self.defects.positions]),
                np.concatenate([v, np.zeros(self.defect_count)]))

    def _roughness(self, inputs: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
        """r (m) at the contacts at positions x: the rail's, the r_wheel input's and the wheel profiles'."""
        return self.roughness(x) + inputs["r_wheel"] + wheel_roughness(self.wheel_profiles, x - self.origin)

    def _implicit_wheel(self, inputs: dict[str, np.ndarray], tau: float, w_known: np.ndarray, c0: np.ndarray,
                        roughness: np.ndarray) -> np.ndarray:
        """The unsprung mass over one sample (Newmark average acceleration) solved with the contact: with R the
        non-contact forces at the new time were a_new = 0, (m + k dt^2/4 + c dt/2) a_new = R - F. Returns F (N)
        and updates the state."""
        p, state, dt = self.parameters, self.state, self.kernel.dt
        k, c = (p.suspension_stiffness, p.suspension_damping) if self.contract == "suspension" else (0.0, 0.0)
        z_free = state.z + dt * state.vz + dt * dt / 4 * state.az
        v_free = state.vz + dt / 2 * state.az
        applied = {"suspension": lambda: self._suspension_force(inputs, tau, z_free, v_free),
                   "wheel": lambda: inputs["S"] + inputs["S_slope"] * tau,
                   "hertz": lambda: self.exchange.proxy_load - p.mass * p.gravity}[self.contract]()
        effective_mass = p.mass + k * dt * dt / 4 + c * dt / 2
        load = applied + p.mass * p.gravity  # R: non-contact forces at the new time if a_new = 0
        compliance = dt * dt / (4 * effective_mass)
        base = z_free + compliance * load + self.offset - w_known + roughness
        force = contact_forces(base, c0 + compliance * np.eye(self.contacts), p.hertz_constant, state.force)
        az = (load - force) / effective_mass
        state.z = z_free + dt * dt / 4 * az
        state.vz = v_free + dt / 2 * az
        state.az = az
        if self.contract == "suspension":
            state.suspension = self._suspension_force(inputs, tau, state.z, state.vz)
        return force

    def _suspension_force(self, inputs: dict[str, np.ndarray], tau: float, z: np.ndarray, vz: np.ndarray) -> np.ndarray:
        """S = S0 + k (za - z) + c (vza - vz) with the attachment extrapolated tau s past the communication point."""
        p = self.parameters
        za = inputs["za"] + inputs["vza"] * tau
        return p.static_load + p.suspension_stiffness * (za - z) + p.suspension_damping * (inputs["vza"] - vz)

    # ---- outputs ------------------------------------------------------------------------------------
    def outputs(self) -> dict[str, np.ndarray]:
        """Every output of the contract at the current time (S_mean / F_mean: over the last step; S_apply /
        F_apply: to apply over the next step)."""
        state, e = self.state, self.exchange
        values = {"F": state.force, "w": self.w, "z": state.z, "vz": state.vz, "S": state.suspension,
                  "S_mean": e.mean, "F_mean": e.mean, "S_apply": e.applied, "F_apply": e.applied}
        outputs = {name: np.array(values[name], float) for name in CONTRACT_OUTPUTS[self.contract]}
        return outputs | self._sleeper_outputs()

    def _sleeper_outputs(self) -> dict[str, np.ndarray]:
        """Q_pad, Q_ballast (N), z_sleeper (m) at the sleepers: the kernels' (the intact sleepers see the defects'
        forces among the others), and a defective sleeper's own chain where the sleeper is one."""
        out = {name: stream.displacements()[self.stream.n_contacts:]
               for name, stream in zip(SLEEPER_QUANTITIES, self.sleeper_streams)}
        if self.defects is not None and out:
            for j, x in enumerate(self.defects.positions):
                for k in np.flatnonzero(self.sleepers == x):
                    for q, name in enumerate(SLEEPER_QUANTITIES):
                        out[name][k] = self.defect_values[q, j]
        return out

    def streams(self) -> list[RailStream]:
        """The rail's stream and the sleepers' (one per sleeper quantity), fed the same forces."""
        return [self.stream, *self.sleeper_streams]
