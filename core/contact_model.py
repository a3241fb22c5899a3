"""The RailContact model: what a contact-carrying rail FMU does, for either contract (numpy only, free of FMI).

Variables are addressed by attribute and index (parameters: index -1): the shared parameters of
:class:`~railgreen.contact.ContactParameters`, ``roughness_amplitude`` and ``roughness_wavelength`` (m) and the
flags ``cross_coupling`` and (``hertz``) ``trapezoidal_vehicle`` (fixed parameters; the latter: how the vehicle
integrates the F_apply it holds, :data:`~railgreen.contact.VEHICLE_INTEGRATIONS`); with a wheel profile compiled in, per contact ``wheel_profile`` (a flag:
the contact's wheel carries it; default contact 1 only, :func:`wheel_profile_defaults`) and ``wheel_phase`` (m,
:class:`~railgreen.contact.WheelProfile`'s phase), fixed parameters too; the contract's inputs and outputs per
contact (:data:`~railgreen.contact.CONTRACT_INPUTS`, ``CONTRACT_OUTPUTS``). The rules are the RailTrack model's:

* in initialization mode the outputs show the start (static equilibrium) under the current values; the model
  starts when initialization ends, and again at the first step if the inputs changed in between (a master
  that passes connected values only before the first step, as libcosim and Ecos do, starts from those);
* fixed parameters can be set only before initialization ends; invalid ones are refused when it ends;
* an input that is not finite or beyond its limit (:data:`~railgreen.railtrack.LIMITS`) is refused with a
  message, the last valid value kept, and the next step is refused;
* a step is a positive integer multiple of the kernel dt, sub-stepped at dt (inputs extrapolated linearly;
  a contact whose v is 0 moves at the speed of its last step, :func:`~railgreen.railtrack.contact_speed`), and
  at most ``max_step`` s long: each sample is a contact solve, so a longer step is refused at once (the
  parameter raises the limit, up to :data:`LONGEST_MAX_STEP`);
* start values that contradict the parameters beyond rounding (:data:`START_TOLERANCE`; :meth:`_start_warning`)
  are reported as a warning by the call that starts the model from them (exit_initialization, or the first step
  when the inputs changed in between), which returns it;
* a state is the bytes of :meth:`to_bytes`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, fields

import numpy as np

from .contact import (CONTRACT_INPUTS, CONTRACTS, VEHICLE_INTEGRATIONS, ContactParameters, ContactRail, Exchange,
                      Roughness, Unsprung, WheelProfile)
from .defects import Defects, SupportParameters
from .kernel import GreenKernel
from .railtrack import Refused, ValueKept, contact_speed, kernel_hash_bytes, limit_reason, samples_of_step
from .streaming import format_real

LIMITS = {"F": 1e12, "S": 1e12, "x": 1e9, "v": 1e6, "z": 1.0, "za": 1.0, "vz": 1e3, "vza": 1e3, "r_wheel": 0.1}
#: s: the default longest communication step, 80 000 samples of the default kernel (25 us): one call of it takes 0.4 s
#: in the native runtime and about 1 min in the Python one (2 contacts, measured); a thousand vehicle coupling steps
MAX_STEP = 2.0
LONGEST_MAX_STEP = 3600.0  #: s: the largest max_step (1.4e8 samples at 25 us: some 13 min of native wall time)
#: every contract's parameters with their defaults (SI), in the state's order: the contact's, the sine roughness,
#: the longest step
PARAMETER_DEFAULTS = {**asdict(ContactParameters()), "roughness_amplitude": 0.0, "roughness_wavelength": 1.0,
                      "max_step": MAX_STEP}
PARAMETERS = tuple(PARAMETER_DEFAULTS)
#: a start value that implies a force this far (relative) from the parameters' static one contradicts them
START_TOLERANCE = 0.01
NOT_THE_DATUM = (" at the start is not the equilibrium datum 0 (displacements are from the static equilibrium of the "
                 "start): ")
STATE_MAGIC = b"RGCONTC\0"
#: 2: max_step, the last communication point's x; 3: the wheel profile's flags, phases and x_start; 4: the force the
#: vehicle applies in effect (Exchange.effective), trapezoidal_vehicle among the flags
STATE_VERSION = 5  # 5: the sleepers' far fields after the rail's (their number sets the state's length)
#: magic, version, contract, contacts, n_lags, head, interval, steps_done, flags (FLAGS), kernel hash
STATE_HEADER = struct.Struct("<8s4I3qi64s")
FLAGS = ("cross_coupling", "trapezoidal_vehicle")  #: the header's flags, bit k the k-th
Table = tuple[tuple[float, ...], tuple[float, ...]]  # a profile's points and values, m (empty: none)


def defects_of(rows: tuple[tuple[float, ...], ...]) -> Defects | None:
    """The defective sleepers from their configuration rows (:func:`defect_rows`; None without any)."""
    if len(rows) < 2:
        return None
    intact = SupportParameters(*rows[0][1:6])
    return Defects.of(tuple(row[0] for row in rows[1:]), intact,
                      tuple(SupportParameters(*row[1:6], gap=row[6] if row[6] >= 0 else None) for row in rows[1:]))


def defect_rows(intact: SupportParameters, defects: tuple[tuple[float, SupportParameters], ...]
                ) -> tuple[tuple[float, ...], ...]:
    """The configuration both runtimes read: (0, the intact support) then per defect (its sleeper's x (m), its
    support: k_pad, c_pad, mass, k_ballast, c_ballast, gap (m; -1: a linear ballast)); () without defects."""
    if not defects:
        return ()
    def row(x: float, p: SupportParameters) -> tuple[float, ...]:
        return (x, p.k_pad, p.c_pad, p.mass, p.k_ballast, p.c_ballast, -1.0 if p.gap is None else p.gap)
    return (row(0.0, intact), *(row(x, p) for x, p in defects))


def wheel_profile_defaults(contacts: int) -> np.ndarray:
    """Which contacts carry the wheel profile by default: contact 1 only (a flat is on one wheel; a master sets
    wheel_profile[i] for others, each with its own wheel_phase[i])."""
    return np.arange(contacts) == 0


def _percent(off: float, of: float) -> float:
    """off as a percentage of of (inf where of is 0)."""
    return 100 * off / of if of else math.inf


class ContactRailModel:
    """A RailContact FMU's behaviour: N contacts of one contract on one kernel."""

    def __init__(self, kernel: GreenKernel, contract: str, contacts: int, initial_positions: tuple[float, ...],
                 table: Table = ((), ()), method: str = "fast", wheel_table: Table = ((), ()),
                 sleepers: tuple[float, ...] = (), sleeper_kernels: tuple[GreenKernel, ...] = (),
                 defects: tuple[tuple[float, ...], ...] = ()) -> None:
        """table: the rail-fixed roughness table (x, r); wheel_table: the wheel profile (s, r), both m; sleepers
        (m) and their kernels: the sleeper outputs (:class:`~railgreen.contact.ContactRail`); defects: the intact
        sleeper's support then each defective one's, as :func:`defect_rows` gives them."""
        if contract not in CONTRACTS:
            raise ValueError(f"contract must be one of {CONTRACTS}, got {contract!r}")
        if len(initial_positions) != contacts:
            raise ValueError(f"{len(initial_positions)} initial positions for {contacts} contacts")
        self.kernel, self.contract, self.contacts, self.method = kernel, contract, int(contacts), method
        self.start_positions, self.table, self.wheel_table = tuple(float(x) for x in initial_positions), table, wheel_table
        self.sleepers, self.sleeper_kernels = tuple(float(x) for x in sleepers), tuple(sleeper_kernels)
        self.defect_rows = tuple(tuple(float(v) for v in row) for row in defects)
        self.reset()

    def reset(self) -> None:
        """Start values of all variables, not initialized: as a new instance."""
        self.parameters = dict(PARAMETER_DEFAULTS)
        self.cross_coupling = True
        self.trapezoidal_vehicle = False
        self.wheel_profile = wheel_profile_defaults(self.contacts)
        self.wheel_phase = np.zeros(self.contacts)  # m
        self.inputs = {name: np.zeros(self.contacts) for name in CONTRACT_INPUTS[self.contract]}
        self.inputs["x"] = np.array(self.start_positions)
        if "S" in self.inputs:
            self.inputs["S"][:] = PARAMETER_DEFAULTS["static_load"]
        self.rail: ContactRail | None = None
        self.initialized, self.steps_done, self.problem = False, 0, ""
        self.started_with: np.ndarray | None = None
        self.previous_x = np.array(self.start_positions)  # m: x at the last communication point

    # ---- variables ----------------------------------------------------------------------------------
    def set_real(self, attribute: str, index: int, value: float) -> None:
        """Set a parameter (index -1), a wheel_phase or an input element; Refused if not accepted."""
        if attribute in PARAMETERS or attribute == "wheel_phase":
            self._fixed(attribute)
            if attribute == "wheel_phase":
                self.wheel_phase[index] = float(value)
            else:
                self.parameters[attribute] = float(value)
            self.rail = None
            return
        name, limit = f"{attribute}[{index + 1}]", LIMITS[attribute]
        if not abs(value) <= limit:
            self.problem = f"{name} = {format_real(value)} {limit_reason(value, limit)}; the last valid value is kept"
            raise ValueKept(self.problem)
        self.inputs[attribute][index] = float(value)
        if not self.initialized:
            self.rail = None

    def set_flag(self, attribute: str, index: int, value: bool) -> None:
        """cross_coupling, trapezoidal_vehicle (index -1) or a contact's wheel_profile (fixed parameters)."""
        self._fixed(attribute)
        if attribute == "wheel_profile":
            self.wheel_profile[index] = bool(value)
        else:
            setattr(self, attribute, bool(value))
        self.rail = None

    def get_flag(self, attribute: str, index: int) -> bool:
        """cross_coupling, trapezoidal_vehicle (index -1) or a contact's wheel_profile."""
        return bool(self.wheel_profile[index]) if attribute == "wheel_profile" else getattr(self, attribute)

    def get_real(self, attribute: str, index: int) -> float:
        """A parameter (index -1), a wheel_phase, an input or an output element at the current time."""
        if attribute in PARAMETERS:
            return self.parameters[attribute]
        if attribute == "wheel_phase":
            return float(self.wheel_phase[index])
        if attribute in self.inputs:
            return float(self.inputs[attribute][index])
        self._ensure_started()
        return float(self.rail.outputs()[attribute][index])

    def _fixed(self, attribute: str) -> None:
        if self.initialized:
            raise Refused(f"{attribute} is a fixed parameter: it can be set only before initialization ends")

    # ---- life cycle ---------------------------------------------------------------------------------
    def exit_initialization(self) -> str:
        """Check the parameters and start; Refused (with the reason) for invalid ones. Returns a warning ("" if
        none) about start values that contradict the parameters."""
        self._start()
        self.initialized = True
        return self._start_warning()

    def step(self, current_time: float, step_size: float) -> str:
        """Advance by step_size s from current_time s; Refused (model unchanged) if the step cannot be taken.
        Returns a warning ("" if none) when it started the model from start values that contradict the parameters."""
        pending, self.problem = self.problem, ""
        samples = samples_of_step(pending, current_time, step_size, self.kernel.dt)
        max_step = self.parameters["max_step"]
        if step_size > max_step:
            raise Refused(f"communication step {format_real(step_size)} s refused: it is longer than max_step = "
                          f"{format_real(max_step)} s, the longest step this FMU takes in one call (it solves the "
                          f"contacts at every kernel time step, {format_real(self.kernel.dt)} s); set the parameter "
                          f"max_step (up to {format_real(LONGEST_MAX_STEP)} s) before initialization ends to take "
                          f"longer steps")
        if samples > 2**31:
            raise Refused(f"communication step {format_real(step_size)} s refused: this model sub-steps every kernel "
                          f"time step and takes at most 2^31 of them per step")
        warning = "" if self.initialized else self.exit_initialization()
        if self.steps_done == 0 and not np.array_equal(self._current(), self.started_with):
            self._start()  # the master passed its values after initialization: start from those
            warning = self._start_warning()
        span = self.rail.exchange.span  # the last step (0 after a start)
        speeds = [contact_speed(v, x, previous, span)
                  for v, x, previous in zip(self.inputs["v"], self.inputs["x"], self.previous_x)]
        self.rail.step({**self.inputs, "v": np.array(speeds)}, int(samples))
        self.previous_x = self.inputs["x"].copy()
        self.steps_done += 1
        return warning

    def _start_warning(self) -> str:
        """The start values that contradict the parameters by more than START_TOLERANCE, and what the FMU does with
        them (the first contact so affected, and how many others): wheel: S[i] against static_load; suspension:
        za[i] (k za against static_load); hertz: z[i] (the Hertz force there against static_load + m g)."""
        clauses = [clause for i in range(self.contacts) if (clause := self._contradiction(i))]
        others = f" (and at {len(clauses) - 1} more contact(s))" if len(clauses) > 1 else ""
        warnings = [f"start values contradict the parameters: {clauses[0]}{others}"] if clauses else []
        return "; ".join(warnings + ([defect] if (defect := self._defect_contradiction()) else []))

    def _defect_contradiction(self) -> str:
        """A defective sleeper the start loads (railgreen.defects.Defects.start_mismatch) by more than START_TOLERANCE
        of the static contact force: the start is then not in equilibrium; or ""."""
        defects = self.rail.defects
        if defects is None:
            return ""
        mismatch = defects.start_mismatch()
        j = int(np.argmax(np.abs(mismatch)))
        static = self.parameters["static_load"] + self.parameters["mass"] * self.parameters["gravity"]
        if not abs(mismatch[j]) > START_TOLERANCE * static:
            return ""
        return (f"the defective sleeper at {format_real(defects.positions[j])} m is loaded at the start: its support "
                f"carries {abs(mismatch[j]):.6g} N {'less' if mismatch[j] > 0 else 'more'} than an intact one would "
                f"under the start's rail, which the start leaves out (not in equilibrium: a transient follows); start "
                f"the contacts beyond the influence range ({format_real(self.kernel.influence_range)} m) of every defect")

    def _contradiction(self, i: int) -> str:
        """Contact i's start value that contradicts the parameters (see :meth:`_start_warning`), or ""."""
        check = {"wheel": self._wheel_load, "suspension": self._attachment_datum, "hertz": self._wheel_datum}
        return check[self.contract](i, self.parameters)

    def _wheel_load(self, i: int, p: dict[str, float]) -> str:
        s, s0 = float(self.inputs["S"][i]), p["static_load"]
        if not abs(s - s0) > START_TOLERANCE * s0:
            return ""
        return (f"S[{i + 1}] = {format_real(s)} N at the start differs from static_load = {format_real(s0)} N by "
                f"{_percent(abs(s - s0), s0):.3g} per cent; the FMU starts in static equilibrium under the S[{i + 1}] "
                f"sent (contact force S[{i + 1}] + m g = {s + p['mass'] * p['gravity']:.6g} N; the wheel contract does "
                f"not use static_load)")

    def _attachment_datum(self, i: int, p: dict[str, float]) -> str:
        za, s0 = float(self.inputs["za"][i]), p["static_load"]
        spring = p["suspension_stiffness"] * za
        if not abs(spring) > START_TOLERANCE * s0:
            return ""
        return (f"za[{i + 1}] = {format_real(za)} m{NOT_THE_DATUM}the suspension force S0 + k za would be "
                f"{s0 + spring:.6g} N, {_percent(abs(spring), s0):.3g} per cent off static_load = {format_real(s0)} "
                f"N; the FMU takes the start as the equilibrium (z[{i + 1}] starts at za[{i + 1}], S[{i + 1}] at "
                f"static_load)")

    def _wheel_datum(self, i: int, p: dict[str, float]) -> str:
        z, hertz = float(self.inputs["z"][i]), p["hertz_constant"]
        f0 = p["static_load"] + p["mass"] * p["gravity"]
        pressed = hertz * max((f0 / hertz) ** (2 / 3) + z, 0.0) ** 1.5
        if not abs(pressed - f0) > START_TOLERANCE * f0:
            return ""
        return (f"z[{i + 1}] = {format_real(z)} m{NOT_THE_DATUM}a wheel there would press the rail with {pressed:.6g} "
                f"N, {_percent(abs(pressed - f0), f0):.3g} per cent off the static contact force static_load + m g = "
                f"{f0:.6g} N; the FMU takes the start as the equilibrium (F[{i + 1}] starts at {f0:.6g} N)")

    def _ensure_started(self) -> None:
        if self.rail is None:
            self._start()

    def _start(self) -> None:
        self.rail = self._rail()
        self.rail.start(self.inputs)
        self.started_with = self._current()

    def _rail(self) -> ContactRail:
        """A contact rail of the current parameters (not started); Refused for invalid ones."""
        values = self.parameters
        try:
            parameters = ContactParameters(**{f.name: values[f.name] for f in fields(ContactParameters)})
            roughness = Roughness(*self.table, amplitude=values["roughness_amplitude"],
                                  wavelength=values["roughness_wavelength"])
            if not (math.isfinite(roughness.amplitude) and roughness.wavelength > 0 and math.isfinite(roughness.wavelength)):
                raise ValueError(f"roughness_wavelength must be finite and > 0 and roughness_amplitude finite, got "
                                 f"{format_real(roughness.wavelength)} and {format_real(roughness.amplitude)}")
            if self.contract != "hertz" and parameters.mass <= 0:
                raise ValueError(f"mass must be > 0 for the {self.contract} contract (the rail carries the wheel)")
            if not self.kernel.dt <= values["max_step"] <= LONGEST_MAX_STEP:
                raise ValueError(f"max_step must be between the kernel time step {format_real(self.kernel.dt)} s and "
                                 f"{format_real(LONGEST_MAX_STEP)} s, got {format_real(values['max_step'])}")
            profiles = self._wheel_profiles()
            if self.defect_rows and not self.cross_coupling:
                raise ValueError("defects need cross_coupling: a defective sleeper's force acts on every contact")
        except ValueError as err:
            raise Refused(f"invalid parameters: {err}") from None
        return ContactRail(self.kernel, self.contract, self.contacts, parameters, roughness,
                           cross_coupling=self.cross_coupling, method=self.method, wheel_profiles=profiles,
                           vehicle_integration=VEHICLE_INTEGRATIONS[self.trapezoidal_vehicle],
                           sleepers=self.sleepers, sleeper_kernels=self.sleeper_kernels,
                           defects=defects_of(self.defect_rows))

    def _wheel_profiles(self) -> tuple[WheelProfile | None, ...]:
        """Per contact the compiled-in wheel profile at its wheel_phase where wheel_profile is set, else None (every
        phase checked); ValueError naming the contact for a bad phase."""
        if not self.wheel_table[0]:
            return ()
        profiles = []
        for i, (carried, phase) in enumerate(zip(self.wheel_profile, self.wheel_phase)):
            try:
                profile = WheelProfile(*self.wheel_table, phase=float(phase))
            except ValueError as err:
                raise ValueError(f"wheel_phase[{i + 1}]: {err}") from None
            profiles.append(profile if carried else None)
        return tuple(profiles)

    def _current(self) -> np.ndarray:
        return np.concatenate([self.inputs[name] for name in CONTRACT_INPUTS[self.contract]])

    # ---- state --------------------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The whole state: header (:data:`STATE_HEADER`) then float64 values (:meth:`_values`)."""
        if not self.initialized:
            self.exit_initialization()
        stream = self.rail.stream
        header = STATE_HEADER.pack(STATE_MAGIC, STATE_VERSION, CONTRACTS.index(self.contract), self.contacts,
                                   self.kernel.n_lags, stream.head, stream.interval, self.steps_done,
                                   self._flags(), kernel_hash_bytes(self.kernel))
        return header + self._values().astype("<f8").tobytes()

    def _flags(self) -> int:
        """The header's flags: bit k set where FLAGS[k] is."""
        return sum(1 << k for k, name in enumerate(FLAGS) if getattr(self, name))

    def _values(self) -> np.ndarray:
        rail, stream = self.rail, self.rail.stream
        snapshot = stream.snapshot()
        unsprung = [getattr(rail.state, f.name) for f in fields(Unsprung)]
        return np.concatenate([[self.parameters[name] for name in PARAMETERS], self.wheel_phase, self.wheel_profile,
                               self._current(), self.started_with, self.previous_x, *unsprung,
                               *rail.exchange.arrays(), rail.offset, rail.w, rail.origin,
                               [rail.exchange.span, rail.time], rail.defect_force, rail.defect_values.ravel(),
                               rail.defects.state() if rail.defects else [],
                               snapshot["force"].ravel(), snapshot["position"].ravel(),
                               snapshot["inputs"].ravel(), snapshot["anchor"].ravel(),
                               *([] if s.far is None else s.snapshot()["far"] for s in rail.streams())])

    def _parts(self) -> list[int]:
        """The float64 count of each part of a state after its header, in order (:meth:`_values`)."""
        n, m, inputs = self.contacts, self.kernel.n_lags, len(CONTRACT_INPUTS[self.contract]) * self.contacts
        per_contact = len(fields(Unsprung)) + len(fields(Exchange)) - 1 + 3  # Exchange but its span; offset, w, origin
        fars = [stream.far.size() for stream in self.rail.streams() if stream.far is not None]  # rail's, sleepers'
        d = self.rail.defect_count
        sources = n + d  # the streams' rings hold the contacts' samples, then the defects'
        return [len(PARAMETERS), n, n, inputs, inputs, n, *[n] * per_contact, 2, d, 3 * d, 12 * d,
                sources * m, sources * m, 2 * sources, 2 * sources, *fars]

    def restore(self, data: bytes) -> None:
        """Continue from :meth:`to_bytes` output; Refused (model unchanged) for anything else."""
        if not self.initialized:
            self.exit_initialization()
        expected = STATE_HEADER.size + 8 * sum(self._parts())
        if len(data) != expected:
            raise Refused(f"FMU state rejected: {len(data)} bytes, expected {expected}")
        magic, version, contract, contacts, n_lags, head, interval, steps_done, flags, kernel = \
            STATE_HEADER.unpack(data[: STATE_HEADER.size])
        values = np.frombuffer(data, dtype="<f8", offset=STATE_HEADER.size)
        if magic != STATE_MAGIC or version != STATE_VERSION:
            raise Refused("FMU state rejected: not a RailContact state of this version")
        if (contract, contacts, n_lags, kernel) != (CONTRACTS.index(self.contract), self.contacts, self.kernel.n_lags,
                                                    kernel_hash_bytes(self.kernel)):
            raise Refused("FMU state rejected: it belongs to another contract, kernel or number of contacts")
        if not (np.all(np.isfinite(values)) and 0 <= head < n_lags and interval >= 1 and steps_done >= 0):
            raise Refused("FMU state rejected: non-finite values or counters out of range (corrupt state)")
        self._unpack(values, head, interval, steps_done, flags)

    def _unpack(self, values: np.ndarray, head: int, interval: int, steps_done: int, flags: int) -> None:
        n, m, names = self.contacts, self.kernel.n_lags, CONTRACT_INPUTS[self.contract]
        parts = iter(np.split(values, np.cumsum(self._parts())[:-1]))
        self.parameters = dict(zip(PARAMETERS, next(parts).tolist()))
        self.wheel_phase, self.wheel_profile = next(parts).copy(), next(parts) != 0
        self.inputs = dict(zip(names, next(parts).reshape(len(names), n).copy()))
        started_with, previous_x = next(parts).copy(), next(parts).copy()
        for k, name in enumerate(FLAGS):
            setattr(self, name, bool(flags >> k & 1))
        self.rail = rail = self._rail()  # the restored parameters; its state is the saved one, not a start
        rail.state = Unsprung(*(next(parts).copy() for _ in fields(Unsprung)))
        rail.exchange = Exchange(*(next(parts).copy() for _ in range(len(fields(Exchange)) - 1)))  # all but span
        rail.offset, rail.w, rail.origin = (next(parts).copy() for _ in range(3))
        rail.exchange.span, rail.time = next(parts).tolist()
        rail.defect_force, rail.defect_values = next(parts).copy(), next(parts).reshape(3, -1).copy()
        chains = next(parts)
        if rail.defects is not None:
            rail.defects.load(chains)
        n = n + rail.defect_count  # the streams' sources
        force, position, inputs, anchor = (next(parts) for _ in range(4))
        for stream in rail.streams():  # their rings are the rail's: the same forces at the same positions
            stream.restore({"force": force.reshape(n, m), "position": position.reshape(n, m),
                            "inputs": inputs.reshape(2, n), "anchor": anchor.reshape(2, n), "head": head,
                            "interval": interval, "far": next(parts, None)})
        self.started_with, self.previous_x, self.steps_done, self.problem = started_with, previous_x, steps_done, ""
