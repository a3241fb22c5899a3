"""pythonfmu slave of the reference Wheel FMU: railgreen.wheel's wheel, stepped by the master.

Implicit coupling (default, with a RailTrack FMU in delayed_inputs mode): each step solves the
Hertz contact together with the rail's affine response w = w_pred + C1 F_last + C0 F_new and
outputs that force and its position; the rail takes them one step late, so a fixed-step master
reproduces the monolithic solution. Naive coupling (implicit_contact = false): explicit update,
force from the last exchanged rail displacement w. The wheel starts in static equilibrium on the
rail displacement it receives at its first step (implicit: w_pred + (C0 + C1) P0, the rail under
the steady moving load; naive: w). A refused call is logged as an error, never raised: the FMU's
shim (fmi/status_shim.c) makes it fmi2Error.
"""

from __future__ import annotations

import struct

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from ....wheel import WheelParameters, WheelState, explicit_step, implicit_step, static_state
from ...fmi.adapter import fmi_variable, state_bytes
from .variables import WHEEL_PARAMETERS, wheel_variables

STATE_MAGIC = b"RGWHEEL\0"
STATE_VERSION = 1
_STATE = struct.Struct("<8sI?6d")  # magic, version, started, z, z', z'', F, x, z_out


class Wheel(Fmi2Slave):
    """Rigid unsprung wheel mass on the rail through a nonlinear Hertz contact."""

    author = "railgreen"
    description = "Wheel (unsprung mass, Hertz contact) for the RailTrack FMU"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name, _, default, _ in WHEEL_PARAMETERS:
            setattr(self, name, default)
        self.implicit_contact = True
        self.time_step = 2.5e-5
        self.w_pred = self.C0 = self.C1 = self.w = self.r_extra = 0.0
        self.F, self.x, self.z = self.static_load, self.x0 - self.speed * self.time_step, 0.0
        self.state: WheelState | None = None
        self.params: WheelParameters | None = None
        self.problem = ""
        for var in wheel_variables():
            if var.kind == "Boolean":
                setter = lambda v, a=var.attribute: setattr(self, a, bool(v))  # noqa: E731
            elif var.causality == "output":
                setter = None
            else:
                setter = lambda v, a=var.attribute: self._set(a, v)  # noqa: E731
            self.register_variable(fmi_variable(var, lambda a=var.attribute: getattr(self, a), setter))

    def _set(self, name: str, value: float) -> None:
        if value != value or value in (float("inf"), float("-inf")):
            self.problem = f"{name} = {value} is not finite; the last valid value is kept"
            self.log(self.problem, Fmi2Status.error)
            return
        setattr(self, name, float(value))
        if self.state is None:  # before the first step: the static state, one step before t = 0
            self.F, self.x = self.static_load, self.x0 - self.speed * self.time_step

    def exit_initialization_mode(self) -> None:
        try:
            self.params = WheelParameters(**{name: getattr(self, name) for name, *_ in WHEEL_PARAMETERS})
        except ValueError as err:
            self.problem = str(err)
            self.log(f"invalid wheel parameters: {err}", Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.params is None and not self.problem:
            self.exit_initialization_mode()
        if not self.problem and abs(step_size - self.time_step) > 1e-9 * self.time_step:
            self.problem = (f"communication step {step_size!r} s differs from the time_step parameter "
                            f"{self.time_step!r} s (set time_step to the step the master uses)")
        if self.problem or not step_size > 0:
            self.log(f"step at t = {current_time} refused: {self.problem or f'step size {step_size!r} s'}",
                     Fmi2Status.error)
            return False
        p = self.params
        x = p.position(current_time)
        roughness = p.roughness(x) + self.r_extra
        if self.state is None:  # equilibrium on the rail as it is now, one step before this one
            w_rail = self.w_pred + (self.C0 + self.C1) * p.static_load if self.implicit_contact else self.w
            self.state = static_state(p, w_rail, p.position(current_time - step_size), self.r_extra)
        if self.implicit_contact:
            w_known = self.w_pred + self.C1 * self.state.force
            self.state = implicit_step(p, self.state, step_size, w_known, self.C0, roughness)
        else:
            self.state = explicit_step(p, self.state, step_size, self.w, roughness)
        self.F, self.x, self.z = self.state.force, x, self.state.z
        return True

    # ---- FMU state: versioned bytes ---------------------------------------------------------------
    def _get_fmu_state(self) -> bytes:
        s = self.state or WheelState(0.0, 0.0, 0.0, 0.0)
        head = _STATE.pack(STATE_MAGIC, STATE_VERSION, self.state is not None, s.z, s.velocity, s.acceleration,
                           s.force, self.x, self.z)
        values = struct.pack(f"<{len(WHEEL_PARAMETERS) + 6}d", *[getattr(self, n) for n, *_ in WHEEL_PARAMETERS],
                             self.w_pred, self.C0, self.C1, self.w, self.r_extra, float(self.implicit_contact))
        return head + values

    def _set_fmu_state(self, state: bytes) -> None:
        state = bytes(state)
        values = f"<{len(WHEEL_PARAMETERS) + 6}d"
        if len(state) != _STATE.size + struct.calcsize(values) or _STATE.unpack(state[: _STATE.size])[:2] != (
                STATE_MAGIC, STATE_VERSION):
            self.log("FMU state rejected: not a Wheel state of this version", Fmi2Status.error)
            return
        magic, version, started, z, v, a, force, x, z_out = _STATE.unpack(state[: _STATE.size])
        rest = struct.unpack(values, state[_STATE.size:])
        for (name, *_), value in zip(WHEEL_PARAMETERS, rest):
            setattr(self, name, value)
        self.w_pred, self.C0, self.C1, self.w, self.r_extra, implicit = rest[len(WHEEL_PARAMETERS):]
        self.implicit_contact = bool(implicit)
        self.exit_initialization_mode()
        self.state = WheelState(z, v, a, force) if started else None
        self.F, self.x, self.z = force if started else self.static_load, x, z_out

    _fmu_state_to_bytes = staticmethod(state_bytes)
    _fmu_state_from_bytes = staticmethod(state_bytes)
