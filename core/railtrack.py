"""The RailTrack model: what the rail FMU does, written once for Python and free of FMI (numpy only).

Variables are addressed by the attribute and index of the model's variable list: flags
``start_static``, ``cross_coupling``, ``delayed_inputs`` and observer positions ``x_obs`` (fixed
parameters); inputs ``F`` (N), ``x`` (m), ``v`` (m/s) per contact; outputs :meth:`output` (w at the
contacts, then the observers, m; then the sleeper and observer quantities) and :meth:`coupling` ((w_pred, C0, C1) per
contact). Each quantity is a stream of its own (its kernel, fed the rail stream's inputs), evaluated only when one of
its outputs is read (once per state). The C twin,
``rail_model.c``, follows the same rules with the same messages:

* in initialization mode the outputs show the start under the current values; the stream starts
  (static equilibrium or at rest) when initialization ends or at the first step;
* fixed parameters can be set only before initialization ends;
* an input that is not finite or beyond its limit (:data:`LIMITS`) is refused with a message, the
  last valid value kept, and the next step is refused;
* a step is a positive integer multiple of dt (:func:`~railgreen.streaming.step_samples`); with
  ``delayed_inputs`` exactly dt, the inputs at a communication point being a wheel's values of that point,
  solved in its previous step against this model's w_pred, C0, C1 (a master that sets them after
  initialization restarts the stream from them);
* within a step the inputs are extrapolated (not in the delayed mode): after ``step(t, h)`` contact i
  stands at x_i + s_i h, or x_i + (dx_i/dt) h if the master gave that derivative at t
  (:meth:`set_derivative`, FMI 2.0's fmi2SetRealInputDerivatives, order 1), with s_i the contact's speed
  (:func:`contact_speed`): v_i, or where v_i = 0 (a master that connects F and x only) the speed of the last
  step, (x_i(t) - x_i(t - h_last)) / h_last (0 at the first step, which has no earlier point); F is held, or
  F + (dF/dt) h; v is held, or v + (dv/dt) h. A load whose x does not move is a standing load. The samples of the step
  ramp linearly to those values (the stream's first-order hold), which become the current inputs (F,
  x, v read them back): the outputs after the step are those of t + h. Inputs set at t + h replace them
  (the step's samples are re-shaped as before). Derivatives are set "with respect to the beginning of a
  communication step" (FMI 2.0, 4.2.1): they hold for the one step from the point they were set at
  (a setReal at that point keeps them), not in the delayed mode. A step whose extrapolated inputs are
  not finite or beyond their limits is refused;
* a state is the bytes of :meth:`to_bytes`, one layout for both runtimes (:data:`STATE_HEADER`); it
  carries the derivatives given for the coming step and the last communication point's x and step.

A refused call raises :class:`Refused` (a value not taken :class:`ValueKept`); the model is then unchanged.
"""

from __future__ import annotations

import struct

import numpy as np

from .kernel import SLEEPER_QUANTITIES, GreenKernel, observer_quantities
from .streaming import LONGEST_RAMP, RailStream, StepRefused, format_real, step_samples

#: |value| limit of each real variable, in its unit (N, m, m/s, m): beyond it positions lose their meaning
LIMITS = {"F": 1e12, "x": 1e9, "v": 1e6, "x_obs": 1e9}
FLAGS = ("start_static", "cross_coupling", "delayed_inputs")
#: the inputs, in the order of their derivatives (set_derivative) and of their extrapolation checks
INPUTS = ("F", "x", "v")
STATE_MAGIC = b"RGSTATE\0"
STATE_VERSION = 7  # 7: the sleepers' far fields (6: the last communication point's x and step)
#: magic, version, contacts, observers, fast method (0/1), n_lags, head, interval, steps_done, the three flags, the
#: number of sleepers, kernel hash
STATE_HEADER = struct.Struct("<8s4I4q4i64s")


class Refused(ValueError):
    """A call the model refuses; the message says why, the model is unchanged."""


class ValueKept(Refused):
    """A value the model does not take: it keeps the last valid one and refuses the next step."""


def samples_of_step(pending: str, current_time: float, step_size: float, dt: float) -> float:
    """The kernel samples of a communication step (:func:`~railgreen.streaming.step_samples`), or Refused: first
    for a value not taken since the last step (pending: its message), then for a step no whole multiple of dt."""
    if pending:
        raise Refused(f"step at t = {format_real(current_time)} refused: {pending}")
    try:
        return step_samples(step_size, dt)
    except StepRefused as refusal:
        raise Refused(str(refusal)) from None


def contact_speed(v: float, x: float, previous_x: float, previous_step: float) -> float:
    """The speed (m/s) at which a contact moves within a step: its input v, or where v = 0 (never set, or left at
    its start value) the speed over the last step, (x - previous_x) / previous_step, from the positions (m) at
    the current and the previous communication point and the step between them (s; 0: no step yet, no speed)."""
    if v != 0.0 or not previous_step > 0.0:
        return v
    return (x - previous_x) / previous_step


def limit_reason(value: float, limit: float) -> str:
    """Why a value beyond its limit is refused (the wording of every model's messages)."""
    return "is not finite" if not np.isfinite(value) else f"is beyond +-{format_real(limit)}"


def kernel_hash_bytes(kernel: GreenKernel) -> bytes:
    """The kernel's hash as a state header carries it: 64 bytes, zero-padded."""
    return str(kernel.metadata.get("kernel_hash", "")).encode().ljust(64, b"\0")[:64]


def kernel_quantity(kernel: GreenKernel) -> str:
    """What a kernel's receivers read (:data:`~railgreen.kernel.KERNEL_QUANTITIES`)."""
    return kernel.metadata.get("settings", {}).get("quantity", "w")


def quantity_streams(rail: GreenKernel, kernels: tuple[GreenKernel, ...], contacts: int, receivers: tuple[float, ...],
                     method: str, quantities: tuple[str, ...] = SLEEPER_QUANTITIES) -> list[RailStream]:
    """One stream per quantity (its kernel, in the order of quantities) observing the receivers (m); ValueError if the
    kernels are not those quantities' or not sampled as the rail's kernel (their rings are the rail's in a state)."""
    found = tuple(kernel_quantity(k) for k in kernels)
    if found != quantities:
        raise ValueError(f"these outputs need kernels of {', '.join(quantities)}, got {', '.join(found)}")
    for quantity, kernel in zip(quantities, kernels):
        if (kernel.dt, kernel.n_lags) != (rail.dt, rail.n_lags):
            raise ValueError(f"the {quantity} kernel has dt {kernel.dt} s and {kernel.n_lags} lags, the rail's kernel "
                             f"{rail.dt} s and {rail.n_lags}: build them with the same settings")
    return [RailStream(kernel, contacts, receivers, method=method) for kernel in kernels]


sleeper_streams = quantity_streams  # the sleeper quantities' streams, by RailContact's name (core/contact.py)


class RailTrackModel:
    """The RailTrack FMU's behaviour for N contacts and fixed observers, on one kernel (and one per quantity of the
    sleepers and observers)."""

    def __init__(self, kernel: GreenKernel, contacts: int, observers: tuple[float, ...] = (),
                 initial_positions: tuple[float, ...] | None = None, method: str = "fast",
                 sleepers: tuple[float, ...] = (), sleeper_kernels: tuple[GreenKernel, ...] = (),
                 observer_kernels: tuple[GreenKernel, ...] = ()) -> None:
        """sleepers: positions (m, at (k + 1/2) d) whose rail-seat force, ballast force and displacement are outputs,
        read from sleeper_kernels (kernels of :data:`~railgreen.kernel.SLEEPER_QUANTITIES`, in that order);
        observer_kernels: a kernel per quantity the observers read besides w (some of
        :data:`~railgreen.kernel.OBSERVER_QUANTITIES`, in that order)."""
        self.kernel, self.contacts = kernel, int(contacts)
        self.start_observers = tuple(float(x) for x in observers)
        self.start_positions = tuple(float(x) for x in (initial_positions or (0.0,) * self.contacts))
        if len(self.start_positions) != self.contacts:
            raise ValueError(f"{len(self.start_positions)} initial positions for {self.contacts} contacts")
        self.stream = RailStream(kernel, self.contacts, self.start_observers, method=method)
        self.sleepers = tuple(float(x) for x in sleepers)
        self.sleeper_streams = (quantity_streams(kernel, sleeper_kernels, self.contacts, self.sleepers, method)
                                if sleepers else [])
        self.observer_quantities = observer_quantities(tuple(kernel_quantity(k) for k in observer_kernels))
        self.observer_streams = quantity_streams(kernel, observer_kernels, self.contacts, self.start_observers, method,
                                                 self.observer_quantities)
        self._groups = self._output_groups()
        self.reset()

    def reset(self) -> None:
        """Start values of all variables, not initialized: as a new instance."""
        n = self.contacts
        self.flags = {"start_static": True, "cross_coupling": True, "delayed_inputs": False}
        self.values = {"F": [0.0] * n, "x": list(self.start_positions), "v": [0.0] * n,
                       "x_obs": list(self.start_observers)}
        self.initialized, self.steps_done, self.problem = False, 0, ""
        self.started_with = np.zeros(3 * n)
        self.previous_x, self.previous_step = list(self.start_positions), 0.0  # x (m) at the last point, the step (s)
        self._clear_derivatives()
        self._invalidate()

    def _invalidate(self) -> None:
        """The outputs and coupling terms belong to another state: evaluate them again when read."""
        self._values: list[np.ndarray | None] = [None] * len(self._groups)
        self._coupling = None

    def _output_groups(self) -> list[tuple[RailStream, int, int]]:
        """Per stream (the rail's, the sleeper quantities', the observer quantities'): the stream, the first of its
        values that are outputs, and its first output's index (:meth:`output`)."""
        groups, first = [(self.stream, 0, 0)], self.contacts + len(self.start_observers)
        for streams, count in ((self.sleeper_streams, len(self.sleepers)),
                               (self.observer_streams, len(self.start_observers))):
            for stream in streams:
                groups.append((stream, self.contacts, first))
                first += count
        return groups

    def _clear_derivatives(self) -> None:
        """No input derivative given for the coming step (F, v held; x moves at v)."""
        n = self.contacts
        self.derivatives = {name: [0.0] * n for name in INPUTS}  # d/dt of each input, per unit (N/s, m/s, m/s2)
        self.given = {name: [False] * n for name in INPUTS}

    # ---- variables ----------------------------------------------------------------------------------
    def set_real(self, attribute: str, index: int, value: float) -> None:
        """Set F, x, v (inputs) or x_obs (fixed parameter) element index; Refused if not accepted."""
        if attribute == "x_obs" and self.initialized:
            raise Refused(f"{attribute}[{index + 1}] is a fixed parameter: it can be set only before initialization ends")
        limit = LIMITS[attribute]
        if not abs(value) <= limit:
            self.problem = (f"{attribute}[{index + 1}] = {format_real(value)} {limit_reason(value, limit)}; "
                            "the last valid value is kept")
            raise ValueKept(self.problem)
        self.values[attribute][index] = float(value)
        self._invalidate()
        if self.initialized and attribute in ("F", "x"):
            for stream in self._streams():
                stream.set_input(0 if attribute == "F" else 1, index, float(value))

    def set_derivative(self, attribute: str, index: int, order: int, value: float, name: str | None = None) -> None:
        """The order-th time derivative of input attribute[index] at the current communication point, for the
        coming step (FMI 2.0 fmi2SetRealInputDerivatives); name: the variable's name for the messages.
        Refused: another order than 1, a variable that is not one of :data:`INPUTS`, the delayed mode; a
        value that is not finite is not taken (:class:`ValueKept`: the next step is refused)."""
        name = name or f"{attribute}[{index + 1}]"
        if attribute not in INPUTS:
            raise Refused(f"the derivative of {name} is refused: input derivatives are taken for the inputs F, x "
                          f"and v only")
        if order != 1:
            raise Refused(f"the derivative of {name} of order {order} is refused: this FMU takes first derivatives "
                          f"(order 1) only")
        if self.flags["delayed_inputs"]:
            raise Refused(f"the derivative of {name} is refused: with delayed_inputs the inputs are a wheel's "
                          f"values of each point, they are not extrapolated")
        if not np.isfinite(value):
            self.problem = f"d{name}/dt = {format_real(value)} is not finite; the last valid value is kept"
            raise ValueKept(self.problem)
        self.derivatives[attribute][index] = float(value)
        self.given[attribute][index] = True

    def set_flag(self, attribute: str, value: bool) -> None:
        """Set one of :data:`FLAGS` (fixed parameters); Refused after initialization."""
        if self.initialized:
            raise Refused(f"{attribute} is a fixed parameter: it can be set only before initialization ends")
        self.flags[attribute] = bool(value)
        self._invalidate()

    def output(self, index: int) -> float:
        """Output index of :meth:`outputs`, evaluating only its stream (once per state)."""
        group = next(g for g in range(len(self._groups) - 1, -1, -1) if self._groups[g][2] <= index)
        _, skipped, first = self._groups[group]
        return float(self._stream_values(group)[skipped + index - first])

    def outputs(self) -> np.ndarray:
        """w at the contacts, then at the observers (m), then per sleeper quantity (Q_pad N, Q_ballast N, z_sleeper
        m) its values at the sleepers, then per observer quantity (v m/s, a m/s2, M N m) its values at the observers:
        at the current time, or in the delayed mode after its first step at the time of the (delayed) inputs."""
        return np.concatenate([self._stream_values(g)[skipped:] for g, (_, skipped, _) in enumerate(self._groups)])

    def _stream_values(self, group: int) -> np.ndarray:
        """The values of stream group (:meth:`_output_groups`) at its receivers (the contacts, then its observers)."""
        self._ensure_started()
        if self._values[group] is None:
            stream = self._groups[group][0]
            delayed = self.flags["delayed_inputs"] and self.steps_done
            self._values[group] = stream.previous_displacements() if delayed else stream.displacements()
        return self._values[group]

    def coupling(self) -> np.ndarray:
        """(w_pred (m), C0 (m/N), C1 (m/N)) per contact, interleaved, for the next contact solve."""
        self._ensure_started()
        if self._coupling is None:
            known = 1 if (self.flags["delayed_inputs"] and self.steps_done) else 0
            speeds = np.array(self.values["v"]) if self.flags["delayed_inputs"] else None
            predicted, (c0, c1) = self.stream.predicted(known, speeds), self.stream.compliances(known, speeds)
            self._coupling = np.column_stack([predicted, c0, c1]).ravel()
        return self._coupling

    # ---- life cycle ---------------------------------------------------------------------------------
    def exit_initialization(self) -> None:
        self._start_stream()
        self.initialized = True

    def step(self, current_time: float, step_size: float) -> None:
        """Advance by step_size s from current_time s; Refused (with the reason) if the step cannot be taken."""
        pending, self.problem = self.problem, ""
        samples = samples_of_step(pending, current_time, step_size, self.kernel.dt)
        delayed = self.flags["delayed_inputs"]
        ahead = None if delayed else self._extrapolated(current_time, step_size)
        if not self.initialized:
            self.exit_initialization()
        if delayed:
            if samples != 1:
                raise Refused(f"step at t = {format_real(current_time)} refused: with delayed_inputs the "
                              f"communication step must be exactly the kernel time step {format_real(self.kernel.dt)} s")
            if self.steps_done == 0 and np.any(self._current() != self.started_with):
                self._start_stream()  # the master set the inputs after initialization: start from those
            self._set_stream_inputs()
        for stream in self._streams():
            stream.advance(samples)
        self.previous_x, self.previous_step = list(self.values["x"]), float(step_size)
        if ahead is not None:  # the inputs at the end of the step: the samples of the step ramp to them
            self.values.update(ahead)
            self._set_stream_inputs()
        self._clear_derivatives()
        self.steps_done += 1
        self._invalidate()

    def _extrapolated(self, current_time: float, step_size: float) -> dict[str, list[float]]:
        """F, x, v at the end of a step of step_size s: each held, or moved by its given derivative times the
        step; x without a derivative moves at the contact's speed (:func:`contact_speed`). Refused if one is not
        finite or beyond its limit."""
        ahead = {}
        speeds = [contact_speed(v, x, previous, self.previous_step)
                  for v, x, previous in zip(self.values["v"], self.values["x"], self.previous_x)]
        for name in INPUTS:
            values, rates, given, limit = self.values[name], self.derivatives[name], self.given[name], LIMITS[name]
            moved = ahead[name] = list(values)
            for i in range(self.contacts):
                rate = rates[i] if given[i] else (speeds[i] if name == "x" else 0.0)
                if rate != 0.0:
                    moved[i] = values[i] + rate * step_size
                if not abs(moved[i]) <= limit:
                    raise Refused(f"step at t = {format_real(current_time)} refused: extrapolated over the step, "
                                  f"{name}[{i + 1}] = {format_real(moved[i])} {limit_reason(moved[i], limit)}")
        return ahead

    def _current(self) -> np.ndarray:
        return np.array(self.values["F"] + self.values["x"] + self.values["v"])

    def _ensure_started(self) -> None:
        if not self.initialized:  # initialization mode: the start under the current values
            self._start_stream()

    def _streams(self) -> list[RailStream]:
        """The rail's stream, the sleepers' and the observers' (one per quantity), fed the same inputs."""
        return [stream for stream, _, _ in self._groups]

    def _set_stream_inputs(self) -> None:
        for stream in self._streams():
            stream.set_inputs(self.values["F"], self.values["x"])

    def _place_observers(self) -> None:
        """The observers' streams read at x_obs."""
        for stream in (self.stream, *self.observer_streams):
            stream.observers = np.array(self.values["x_obs"])

    def _start_stream(self) -> None:
        self._place_observers()
        speeds = np.array(self.values["v"]) if self.flags["delayed_inputs"] else None
        for stream in self._streams():
            stream.cross_coupling = self.flags["cross_coupling"]
            stream.start(self.values["F"], self.values["x"], static=self.flags["start_static"], speeds=speeds)
        self.started_with = self._current()
        self._invalidate()

    # ---- state: one layout for both runtimes -------------------------------------------------------
    def _layout(self) -> tuple[int, int]:
        """(header bytes, float64 values) of a state of this model."""
        n, m = self.contacts, self.kernel.n_lags
        far = self._far_size()
        return STATE_HEADER.size, 2 * n * m + 4 * n + 3 * n + len(self.start_observers) + 3 * n + (n + 1) + 6 * n + far

    def to_bytes(self) -> bytes:
        """The whole state: header (:data:`STATE_HEADER`) then float64 rings, inputs, anchor, F, x, v, x_obs,
        the values the stream started from, x at the last communication point and the step since (s), the input
        derivatives given for the coming step (dF/dt, dx/dt,
        dv/dt) and whether each was given (1.0 or 0.0), then the far field."""
        if not self.initialized:
            self.exit_initialization()
        s = self.stream.snapshot()  # the live samples written, as the native runtime keeps them
        header = STATE_HEADER.pack(STATE_MAGIC, STATE_VERSION, self.contacts, len(self.start_observers), self._fast(),
                                   self.kernel.n_lags, s["head"], s["interval"], self.steps_done,
                                   *(int(self.flags[f]) for f in FLAGS), len(self.sleepers),
                                   kernel_hash_bytes(self.kernel))
        far = [] if s["far"] is None else [s["far"], *(stream.snapshot()["far"] for stream in self._streams()[1:])]
        values = np.concatenate([s["force"].ravel(), s["position"].ravel(), s["inputs"].ravel(), s["anchor"].ravel(),
                                 self._current(), self.values["x_obs"], self.started_with, self.previous_x,
                                 [self.previous_step], *(self.derivatives[name] for name in INPUTS),
                                 *(self.given[name] for name in INPUTS),
                                 *far])
        return header + values.astype("<f8").tobytes()

    def restore(self, data: bytes) -> None:
        """Continue from :meth:`to_bytes` output; Refused (model unchanged) for anything else."""
        if not self.initialized:
            self.exit_initialization()
        header_size, count = self._layout()
        if len(data) != header_size + 8 * count:
            raise Refused(f"FMU state rejected: {len(data)} bytes, expected {header_size + 8 * count}")
        fields = STATE_HEADER.unpack(data[:header_size])
        problem = self._header_problem(fields)
        values = np.frombuffer(data, dtype="<f8", offset=header_size)
        if problem is None and not np.all(np.isfinite(values)):
            problem = "non-finite values (corrupt state)"
        given = values[count - self._far_size() - 3 * self.contacts: count - self._far_size()]
        if problem is None and not np.all((given == 0.0) | (given == 1.0)):
            problem = "input-derivative flags other than 0 and 1 (corrupt state)"
        if problem is not None:
            raise Refused(f"FMU state rejected: {problem}")
        self._unpack(fields, values)

    def _header_problem(self, fields: tuple) -> str | None:
        magic, version, contacts, observers, fast, n_lags, head, interval, steps_done, *_, sleepers, kernel = fields
        if magic != STATE_MAGIC:
            return "not a railgreen state (bad magic)"
        if version != STATE_VERSION:
            return "state version differs from this runtime's"
        if (contacts, observers, n_lags, fast, sleepers, kernel) != (
                self.contacts, len(self.start_observers), self.kernel.n_lags, self._fast(), len(self.sleepers),
                kernel_hash_bytes(self.kernel)):
            return "state belongs to another kernel, method or number of contacts/observers/sleepers"
        if not (0 <= head < n_lags and 1 <= interval <= LONGEST_RAMP and steps_done >= 0):
            return "state counters out of range (corrupt state)"
        return None

    def _unpack(self, fields: tuple, values: np.ndarray) -> None:
        n, m, k = self.contacts, self.kernel.n_lags, len(self.start_observers)
        *_, head, interval, steps_done, start_static, cross_coupling, delayed_inputs, _, _ = fields
        ring, rest = values[: 2 * n * m].reshape(2, n, m), values[2 * n * m:]
        inputs, anchor, current = rest[: 2 * n], rest[2 * n: 4 * n], rest[4 * n: 7 * n]
        self.values = {"F": current[:n].tolist(), "x": current[n: 2 * n].tolist(), "v": current[2 * n:].tolist(),
                       "x_obs": rest[7 * n: 7 * n + k].tolist()}
        self.started_with = rest[7 * n + k: 10 * n + k].copy()
        self.previous_x, self.previous_step = rest[10 * n + k: 11 * n + k].tolist(), float(rest[11 * n + k])
        derivatives = rest[11 * n + k + 1:]
        rates, given = derivatives[: 3 * n].reshape(3, n), derivatives[3 * n: 6 * n].reshape(3, n)
        self.derivatives = {name: rates[q].tolist() for q, name in enumerate(INPUTS)}
        self.given = {name: (given[q] == 1.0).tolist() for q, name in enumerate(INPUTS)}
        self.flags = dict(zip(FLAGS, (bool(start_static), bool(cross_coupling), bool(delayed_inputs))))
        self.steps_done, self.problem = int(steps_done), ""
        self._place_observers()
        fars = np.cumsum([0] + [self._stream_far_size(stream) for stream in self._streams()])
        for stream, first, last in zip(self._streams(), fars[:-1], fars[1:]):
            stream.cross_coupling = self.flags["cross_coupling"]
            stream.restore({"force": ring[0], "position": ring[1], "inputs": inputs.reshape(2, n),
                            "anchor": anchor.reshape(2, n), "head": int(head), "interval": int(interval),
                            "far": derivatives[6 * n + first: 6 * n + last]})
        self._invalidate()

    @staticmethod
    def _stream_far_size(stream: RailStream) -> int:
        return 0 if stream.far is None else stream.far.size()

    def _far_size(self) -> int:
        """float64 values of the far fields in a state: the rail's, then each sleeper and observer quantity's."""
        return sum(self._stream_far_size(stream) for stream in self._streams())

    def _fast(self) -> int:
        return int(self.stream.method == "fast")

