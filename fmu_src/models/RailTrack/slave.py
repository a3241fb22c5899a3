"""pythonfmu slave of the RailTrack FMU: plumbing from FMI calls to railgreen's RailTrackModel.

Every rule lives in the model (railtrack.py); this class only registers the variables of the model's
list and forwards calls, logging refusals (fmi/model_slave.py). The package this module sits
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

from ....kernel import GreenKernel
from ....railtrack import RailTrackModel
from ...fmi.adapter import fmi_variable
from ...fmi.model_slave import ModelSlave, quantity_kernels, sleeper_kernels
from ...fmi.variables import Variable
from .variables import CONFIG_FILE, KERNEL_FILE, railtrack_variables


class RailTrack(ModelSlave):
    """Rail vertical displacement at N moving wheel contacts from their contact forces (Green's-function kernel)."""

    author = "railgreen"
    description = "Discretely supported Timoshenko rail (Green's-function kernel): contact forces and positions in, rail displacements out"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        resources = Path(self.resources)
        config = json.loads((resources / CONFIG_FILE).read_text())
        kernel = GreenKernel.load(resources / KERNEL_FILE, expected_hash=config["kernel_hash"],
                                  fast_only=bool(config["fast"]))
        fast, observer_quantities = bool(config["fast"]), tuple(config["observer_quantities"])
        self.model = RailTrackModel(
            kernel, config["contacts"], tuple(config["observers"]), tuple(config["initial_positions"]),
            method="fast" if fast else "exact", sleepers=tuple(config["sleepers"]),
            sleeper_kernels=sleeper_kernels(resources, config["sleeper_kernel_hashes"], fast),
            observer_kernels=quantity_kernels(resources, observer_quantities, config["observer_kernel_hashes"], fast))
        self._variables = railtrack_variables(config["contacts"], tuple(config["observers"]),
                                             tuple(config["initial_positions"]), tuple(config["sleepers"]),
                                             observer_quantities)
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
            getter, setter = (lambda i=var.index: model.output(i)), None
        elif var.attribute == "coupling":
            getter, setter = (lambda i=var.index: float(model.coupling()[i])), None
        elif var.kind == "Boolean":
            getter = lambda a=var.attribute: model.flags[a]  # noqa: E731
            setter = lambda v, a=var.attribute: self._call(model.set_flag, a, bool(v))  # noqa: E731
        else:
            getter = lambda a=var.attribute, i=var.index: model.values[a][i]  # noqa: E731
            setter = lambda v, a=var.attribute, i=var.index: self._call(model.set_real, a, i, v)  # noqa: E731
        return fmi_variable(var, getter, setter)
