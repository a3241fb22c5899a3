"""pythonfmu slave of the RailTrack FMU: plumbing from FMI calls to railgreen's RailTrackModel.

Every rule lives in the model (railtrack.py); this class only registers the variables of the model's
list and forwards calls. A call the model refuses is logged and never raises (a Python exception is
fmi2Fatal in pythonfmu and leaves its instance unusable): the FMU's C shim (fmi/status_shim.c) turns
a call that logged an error into fmi2Error, a warning into fmi2Warning. The package this module sits
in is vendored into each FMU under a unique name, so two RailTrack FMUs in one process never share
modules (pythonfmu issue #228).

Input derivatives: pythonfmu 0.7.0 has no fmi2SetRealInputDerivatives of its own (its C++ layer logs "FMI
function not supported" and returns fmi2Error). The shim, which checks the value reference first, hands
each derivative to this slave through pythonfmu's fmi2SetReal as a pair no variable of the list uses:
value references [n, vr] with values [order, derivative], n the number of variables (:meth:`set_real`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from ....kernel import GreenKernel
from ....railtrack import RailTrackModel, Refused, ValueKept
from ...fmi.adapter import fmi_variable, state_bytes
from ...fmi.variables import Variable
from .variables import CONFIG_FILE, KERNEL_FILE, railtrack_variables


class RailTrack(Fmi2Slave):
    """Rail vertical displacement at N moving wheel contacts from their contact forces (Green's-function kernel)."""

    author = "railgreen"
    description = "Discretely supported Timoshenko rail (Green's-function kernel): contact forces and positions in, rail displacements out"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        resources = Path(self.resources)
        config = json.loads((resources / CONFIG_FILE).read_text())
        kernel = GreenKernel.load(resources / KERNEL_FILE, expected_hash=config["kernel_hash"],
                                  fast_only=bool(config["fast"]))
        self.model = RailTrackModel(kernel, config["contacts"], tuple(config["observers"]),
                                    tuple(config["initial_positions"]), method="fast" if config["fast"] else "exact")
        self._variables = railtrack_variables(config["contacts"], tuple(config["observers"]),
                                             tuple(config["initial_positions"]))
        for var in self._variables:
            self.register_variable(self._fmi_variable(var))

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """pythonfmu's fmi2SetReal; [n, vr], [order, derivative] (n: the number of variables) is the shim's
        fmi2SetRealInputDerivatives of variable vr (already checked to be a Real variable)."""
        if len(vrs) == 2 and vrs[0] == len(self._variables):
            var = self._variables[vrs[1]]
            self._call(self.model.set_derivative, var.attribute, var.index, int(values[0]), values[1], var.name)
        else:
            super().set_real(vrs, values)

    def _fmi_variable(self, var: Variable):
        model = self.model
        if var.attribute == "w":
            getter, setter = (lambda i=var.index: float(model.outputs()[i])), None
        elif var.attribute == "coupling":
            getter, setter = (lambda i=var.index: float(model.coupling()[i])), None
        elif var.kind == "Boolean":
            getter = lambda a=var.attribute: model.flags[a]  # noqa: E731
            setter = lambda v, a=var.attribute: self._call(model.set_flag, a, bool(v))  # noqa: E731
        else:
            getter = lambda a=var.attribute, i=var.index: model.values[a][i]  # noqa: E731
            setter = lambda v, a=var.attribute, i=var.index: self._call(model.set_real, a, i, v)  # noqa: E731
        return fmi_variable(var, getter, setter)

    def _call(self, function: Callable, *args) -> bool:
        """Run a model call; a refusal is logged as an error, a value not taken as a warning (the shim's cue
        for fmi2Error or fmi2Warning), and gives False."""
        try:
            function(*args)
        except Refused as refusal:
            self.log(str(refusal), Fmi2Status.warning if isinstance(refusal, ValueKept) else Fmi2Status.error)
            return False
        return True

    def exit_initialization_mode(self) -> None:
        self.model.exit_initialization()

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self._call(self.model.step, current_time, step_size)

    def _get_fmu_state(self) -> bytes:
        return self.model.to_bytes()

    def _set_fmu_state(self, state: bytes) -> None:
        self._call(self.model.restore, bytes(state))

    _fmu_state_to_bytes = staticmethod(state_bytes)
    _fmu_state_from_bytes = staticmethod(state_bytes)
