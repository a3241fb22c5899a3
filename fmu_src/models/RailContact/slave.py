"""pythonfmu slave of the RailContact FMU: plumbing from FMI calls to railgreen's ContactRailModel.

Every rule lives in the model (contact_model.py); this class registers the variables of the model's list and
forwards calls. A refused call is logged and never raises (a Python exception is fmi2Fatal in pythonfmu): the
FMU's C shim (fmi/status_shim.c) turns a call that logged an error into fmi2Error, a warning into fmi2Warning.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from ....contact import read_roughness
from ....contact_model import ContactRailModel
from ....kernel import GreenKernel
from ....railtrack import Refused, ValueKept
from ...fmi.adapter import fmi_variable, state_bytes
from ...fmi.variables import Variable
from .variables import CONFIG_FILE, KERNEL_FILE, ROUGHNESS_FILE, contact_variables


class RailContact(Fmi2Slave):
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
        positions = tuple(config["initial_positions"])
        self.model = ContactRailModel(kernel, config["contract"], config["contacts"], positions, table,
                                      method=config["method"])
        for var in contact_variables(config["contract"], config["contacts"], positions):
            self.register_variable(self._fmi_variable(var))

    def _fmi_variable(self, var: Variable):
        model = self.model
        if var.kind == "Boolean":
            getter = lambda: model.cross_coupling  # noqa: E731
            setter = lambda v: self._call(model.set_flag, "cross_coupling", bool(v))  # noqa: E731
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

    def _call(self, function: Callable, *args) -> bool:
        """Run a model call; a refusal is logged as an error, a value not taken as a warning, and gives False."""
        try:
            function(*args)
        except Refused as refusal:
            self.log(str(refusal), Fmi2Status.warning if isinstance(refusal, ValueKept) else Fmi2Status.error)
            return False
        return True

    def exit_initialization_mode(self) -> None:
        self._call(self.model.exit_initialization)

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self._call(self.model.step, current_time, step_size)

    def _get_fmu_state(self) -> bytes:
        return self.model.to_bytes()

    def _set_fmu_state(self, state: bytes) -> None:
        self._call(self.model.restore, bytes(state))

    _fmu_state_to_bytes = staticmethod(state_bytes)
    _fmu_state_from_bytes = staticmethod(state_bytes)
