"""pythonfmu slave of the RailContact FMU: plumbing from FMI calls to railgreen's ContactRailModel.

Every rule lives in the model (contact_model.py); this class registers the variables of the model's list and
forwards calls, logging refusals (fmi/model_slave.py).
"""

from __future__ import annotations

import json
from pathlib import Path

from pythonfmu.enums import Fmi2Status

from ....contact import read_roughness, read_wheel_roughness
from ....contact_model import ContactRailModel
from ....kernel import GreenKernel
from ....railtrack import Refused
from ...fmi.adapter import fmi_variable
from ...fmi.model_slave import ModelSlave, sleeper_kernels
from ...fmi.variables import Variable
from .variables import CONFIG_FILE, KERNEL_FILE, ROUGHNESS_FILE, WHEEL_ROUGHNESS_FILE, contact_variables


class RailContact(ModelSlave):
    """Rail carrying N wheel contacts (Hertz, and by contract the unsprung masses and primary suspensions)."""

    author = "railgreen"
    description = "Discretely supported Timoshenko rail carrying the wheel contacts (Green's-function kernel)"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        resources = Path(self.resources)
        config = json.loads((resources / CONFIG_FILE).read_text())
        kernel = GreenKernel.load(resources / KERNEL_FILE, expected_hash=config["kernel_hash"],
                                  fast_only=config["method"] == "fast")
        table = read_roughness(resources / ROUGHNESS_FILE) if config["roughness_table"] else ((), ())
        wheel_table = read_wheel_roughness(resources / WHEEL_ROUGHNESS_FILE) if config["wheel_table"] else ((), ())
        positions, sleepers = tuple(config["initial_positions"]), tuple(config["sleepers"])
        self.model = ContactRailModel(kernel, config["contract"], config["contacts"], positions, table,
                                      method=config["method"], wheel_table=wheel_table, sleepers=sleepers,
                                      sleeper_kernels=sleeper_kernels(resources, config["sleeper_kernel_hashes"], config["method"] == "fast"), defects=tuple(map(tuple, config["defect_rows"])))
        for var in contact_variables(config["contract"], config["contacts"], positions, kernel.dt, wheel_table,
                                     sleepers):
            self.register_variable(self._fmi_variable(var))

    def _fmi_variable(self, var: Variable):
        model = self.model
        if var.kind == "Boolean":
            getter = lambda a=var.attribute, i=var.index: model.get_flag(a, i)  # noqa: E731
            setter = lambda v, a=var.attribute, i=var.index: self._call(model.set_flag, a, i, bool(v))  # noqa: E731
        else:
            getter = lambda a=var.attribute, i=var.index: self._get(a, i)  # noqa: E731
            setter = None if var.causality == "output" else (
                lambda v, a=var.attribute, i=var.index: self._call(model.set_real, a, i, v))
        return fmi_variable(var, getter, setter)

    def _get(self, attribute: str, index: int) -> float:
        try:
            return self.model.get_real(attribute, index)
        except Refused as refusal:
            self.log(str(refusal), Fmi2Status.error)
            return float("nan")
