"""pythonfmu slave of the RailTrack FMU: a thin adapter from FMI calls to railgreen's RailStream.

build_fmu.py copies this file into each FMU under a unique module and class name, next to a
vendored copy of the numpy-only runtime (kernel.py, streaming.py, variables.py) under a unique
package name, so two RailTrack FMUs in one process never share modules (pythonfmu issue #228).

FMI behaviour: outputs w are evaluated lazily from the current inputs (direct feedthrough: the
newest force sample carries dt/2 of the kernel); a communication step must be a positive integer
multiple of the kernel's dt. A refused step (bad step size, non-finite input) is logged as an
error and do_step returns False, which pythonfmu reports as fmi2Discard; the FMU's status shim
(status_shim.c) turns that into fmi2Error. (A Python exception would become fmi2Fatal.)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from railgreen.kernel import GreenKernel
from railgreen.streaming import RailStream, StepRefused, StreamStateError, format_real, step_samples
from fmi_adapter import fmi_variable, state_bytes
from railtrack_variables import railtrack_variables


class RailTrack(Fmi2Slave):
    """Rail vertical displacement at N moving wheel contacts from their contact forces (Green's-function kernel)."""

    author = "railgreen"
    description = "Discretely supported Timoshenko rail (Green's-function kernel): contact forces and positions in, rail displacements out"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        resources = Path(self.resources)
        self.config = json.loads((resources / "railtrack.json").read_text())
        self.kernel = GreenKernel.load(resources / "kernel.npz", expected_hash=self.config["kernel_hash"])
        n = self.config["contacts"]
        self.start_static, self.cross_coupling, self.delayed_inputs = True, True, False
        self.x_obs = list(self.config["observers"])
        self.F = [0.0] * n
        self.x = list(self.config["initial_positions"])
        self.v = [0.0] * n
        self.stream: RailStream | None = None
        self.initialized = False
        self.coupling_cache: np.ndarray | None = None  # invalidated by every input, step and state change
        self.steps_done = 0
        self.started_with: tuple = ()
        self.problem = ""  # why the last input was refused (reported at the next step)
        for var in railtrack_variables(n, tuple(self.x_obs), tuple(self.x)):
            self.register_variable(self._fmi_variable(var))

    # ---- variables --------------------------------------------------------------------------------
    def _fmi_variable(self, var):
        if var.attribute == "w":
            getter, setter = (lambda i=var.index: float(self._outputs()[i])), None
        elif var.attribute == "coupling":
            getter, setter = (lambda i=var.index: float(self._coupling()[i])), None
        elif var.index < 0:
            getter = lambda a=var.attribute: getattr(self, a)  # noqa: E731
            setter = lambda v, a=var.attribute: setattr(self, a, bool(v))  # noqa: E731
        else:
            getter = lambda a=var.attribute, i=var.index: getattr(self, a)[i]  # noqa: E731
            setter = lambda v, a=var.attribute, i=var.index: self._set_element(a, i, v)  # noqa: E731
        return fmi_variable(var, getter, setter)

    def _set_element(self, attribute: str, index: int, value: float) -> None:
        if not np.isfinite(value):
            self.problem = f"{attribute}[{index + 1}] = {value} is not finite; the last valid value is kept"
            self.log(self.problem, Fmi2Status.error)
            return
        getattr(self, attribute)[index] = float(value)
        self.coupling_cache = None
        if self.stream is not None and attribute in ("F", "x"):
            self.stream.set_inputs(self.F, self.x)

    def _outputs(self) -> np.ndarray:
        if not self.initialized:  # initialization mode: the static (or resting) start with the current values
            self._start_stream()
        if self.delayed_inputs and self.steps_done:
            return self.stream.previous_displacements()  # at the time of the (delayed) inputs
        return self.stream.displacements()

    def _coupling(self) -> np.ndarray:
        """(w_pred, C0, C1) per contact, interleaved, for the next contact solve (computed once per state)."""
        if not self.initialized:
            self._start_stream()
            self.coupling_cache = None
        if self.coupling_cache is None:
            known = 1 if (self.delayed_inputs and self.steps_done) else 0
            speeds = np.array(self.v) if self.delayed_inputs else None
            predicted, (c0, c1) = self.stream.predicted(known, speeds), self.stream.compliances(known, speeds)
            self.coupling_cache = np.column_stack([predicted, c0, c1]).ravel()
        return self.coupling_cache

    def _start_stream(self) -> None:
        self.stream = RailStream(self.kernel, len(self.F), tuple(self.x_obs), self.cross_coupling)
        self.stream.start(self.F, self.x, static=self.start_static,
                          speeds=np.array(self.v) if self.delayed_inputs else None)
        self.started_with = (tuple(self.F), tuple(self.x), tuple(self.v))

    # ---- FMI life cycle ---------------------------------------------------------------------------
    def exit_initialization_mode(self) -> None:
        self._start_stream()
        self.initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.coupling_cache = None
        if self.problem:
            self.log(f"step at t = {format_real(current_time)} refused: {self.problem}", Fmi2Status.error)
            self.problem = ""
            return False
        try:
            samples = step_samples(step_size, self.kernel.dt)
        except StepRefused as refusal:
            self.log(str(refusal), Fmi2Status.error)
            return False
        if not self.initialized:
            self.exit_initialization_mode()
        if self.delayed_inputs:
            return self._delayed_step(current_time, samples)
        self.stream.advance(samples)
        self.steps_done += 1
        return True

    def _delayed_step(self, current_time: float, samples: float) -> bool:
        """Delayed coupling: the inputs are the previous point's; commit them, move one sample on."""
        if samples != 1:
            self.log(f"step at t = {format_real(current_time)} refused: with delayed_inputs the communication step "
                     f"must be exactly the kernel time step {format_real(self.kernel.dt)} s", Fmi2Status.error)
            return False
        if self.steps_done == 0 and self.started_with != (tuple(self.F), tuple(self.x), tuple(self.v)):
            self._start_stream()  # the master set the inputs after initialization: start from those
        self.stream.set_inputs(self.F, self.x)
        self.stream.advance(1)
        self.steps_done += 1
        return True

    # ---- FMU state: always the versioned bytes of RailStream.to_bytes ------------------------------
    def _get_fmu_state(self) -> bytes:
        if not self.initialized:
            self.exit_initialization_mode()
        extra = {"F": self.F, "x": self.x, "v": self.v, "x_obs": self.x_obs, "start_static": self.start_static,
                 "cross_coupling": self.cross_coupling, "delayed_inputs": self.delayed_inputs,
                 "steps_done": self.steps_done}
        return self.stream.to_bytes(extra=extra)

    def _set_fmu_state(self, state: bytes) -> None:
        if not self.initialized:
            self.exit_initialization_mode()
        try:
            restored, extra = self.stream.from_bytes(bytes(state))
            values = {name: [float(v) for v in extra[name]] for name in ("F", "x", "v", "x_obs")}
            flags = {name: bool(extra[name]) for name in ("start_static", "cross_coupling", "delayed_inputs")}
            steps_done = int(extra["steps_done"])
        except (StreamStateError, KeyError, TypeError, ValueError) as err:
            self.log(f"FMU state rejected: {err}", Fmi2Status.error)
            raise StreamStateError(str(err)) from err
        self.F, self.x, self.x_obs, self.v = values["F"], values["x"], values["x_obs"], values["v"]
        self.start_static, self.cross_coupling = flags["start_static"], flags["cross_coupling"]
        self.delayed_inputs, self.steps_done = flags["delayed_inputs"], steps_done
        self.stream = RailStream(self.kernel, len(self.F), tuple(self.x_obs), self.cross_coupling)
        self.stream.restore(restored)
        self.problem = ""
        self.coupling_cache = None

    _fmu_state_to_bytes = staticmethod(state_bytes)
    _fmu_state_from_bytes = staticmethod(state_bytes)
