"""pythonfmu plumbing shared by the three half-bogie FMUs: variables, initialization, steps, FMU state.

An FMU script subclasses ``HalfBogieSlave`` and names its vehicle (``half_bogie.VEHICLES``); the
variables follow from the vehicle: its parameters (fixed), calculated parameters, inputs ``name[i]``
and outputs ``name[i]``, each with its unit and description. What a step does:

* after ``doStep(t, h)`` every output is the value at t + h; the inputs are held over the step (the
  ``trapezoidal`` integration also reads the inputs held over the previous step);
* a step is refused (logged as an error, ``do_step`` returns False, which pythonfmu 0.7.0 answers
  with fmi2Discard) if h is not positive and finite, an input is not finite or a parameter is
  invalid; the instance is left unchanged and may step again once the cause is gone;
* a fixed parameter set after initialization is logged as an error and not taken;
* outputs are valid at any time, in initialization mode too (from the start state and the inputs).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Real, String

from half_bogie import PARAMETER_INFO, Parameters, Port, Vehicle

# unit -> exponents of the SI base units (FMI 2.0 UnitDefinitions)
BASE_UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "s": {"s": 1},
              "rad": {"rad": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
              "N": {"kg": 1, "m": 1, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}}
CALCULATED_INFO = {"body_load": ("N", "car-body load on the frame centre, B = 2 S0 - M g, positive down"),
                   "static_contact_force": ("N", "contact force per wheel in static equilibrium, S0 + m g")}


class UnitReal(Real):
    """pythonfmu's Real with a unit attribute (pythonfmu 0.7.0 has none)."""

    def __init__(self, name: str, unit: str, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class HalfBogieSlave(Fmi2Slave):
    """Co-simulation slave of one ``half_bogie`` vehicle (set ``vehicle`` in the subclass)."""

    vehicle: Vehicle
    author = "railgreen examples"
    version = "1.0"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.p = Parameters()
        self.u = self.vehicle.initial_inputs(self.p)
        self.u_before: dict[str, np.ndarray] | None = None  # the inputs held over the last step (None: no step yet)
        self.y = self.vehicle.initial_state()
        self.time = 0.0
        self.initialized = False
        self.problems: list[str] = []
        self._cache: dict[str, np.ndarray] | None = None
        self._inputs: dict[str, int] = {}  # input name[i] -> its index in the model description
        self._feedthrough: dict[str, tuple[str, ...]] = {}  # output name[i] -> inputs it depends on directly
        for name in self.vehicle.parameters:
            unit, description = PARAMETER_INFO[name]
            if name == "integration":
                self.register_variable(String(
                    name, description=description, causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed, getter=lambda: self.p.integration,
                    setter=lambda value: self._set_parameter("integration", value)))
                continue
            self.register_variable(UnitReal(
                name, unit, description=description, causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed, getter=lambda n=name: getattr(self.p, n),
                setter=lambda value, n=name: self._set_parameter(n, value)))
        for name in self.vehicle.calculated:
            unit, description = CALCULATED_INFO[name]
            self.register_variable(UnitReal(
                name, unit, description=description, causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                getter=lambda n=name: getattr(self.p, n)))
        for port in self.vehicle.inputs:
            for i in (1, 2):
                self._inputs[f"{port.name}[{i}]"] = len(self.vars) + 1
                self.register_variable(UnitReal(
                    f"{port.name}[{i}]", port.unit, description=port.description.format(i=i),
                    causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                    getter=lambda n=port.name, k=i - 1: float(self.u[n][k]),
                    setter=lambda value, n=port.name, k=i - 1: self._set_input(n, k, value)))
        for port in self.vehicle.outputs:
            for i in (1, 2):
                self._feedthrough[f"{port.name}[{i}]"] = tuple(f"{name}[{i}]" for name in port.feedthrough)
                self.register_variable(UnitReal(
                    f"{port.name}[{i}]", port.unit, description=port.description.format(i=i),
                    causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                    getter=lambda n=port.name, k=i - 1: float(self._outputs()[n][k])))

    # --- variables ------------------------------------------------------------------------------------
    def _set_parameter(self, name: str, value: float) -> None:
        if self.initialized:
            self.log(f"{name} is a fixed parameter: it cannot be set after initialization "
                     f"(kept {getattr(self.p, name)!r}, not {value!r})", Fmi2Status.error)
            return
        setattr(self.p, name, value if name == "integration" else float(value))
        self._cache = None

    def _set_input(self, name: str, k: int, value: float) -> None:
        self.u[name][k] = value  # a non-finite value is kept, and the next step refused
        self._cache = None

    def _outputs(self) -> dict[str, np.ndarray]:
        if self._cache is None:
            self._cache = self.vehicle.values(self.p, self.time, self.y, self.u)
        return self._cache

    # --- FMI calls ------------------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None) -> None:
        self.time = float(start_time)
        self._cache = None

    def exit_initialization_mode(self) -> None:
        self.problems = self.p.problems(self.vehicle.parameters)
        for problem in self.problems:
            self.log(f"invalid parameter: {problem}", Fmi2Status.error)
        self.initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        why = list(self.problems)
        if not (math.isfinite(step_size) and step_size > 0):
            why.append(f"the step size h = {step_size!r} s is not positive and finite")
        if not math.isfinite(current_time):
            why.append(f"the communication point t = {current_time!r} s is not finite")
        why += [f"input {port.name}[{k + 1}] = {value!r} is not finite"
                for port in self.vehicle.inputs for k, value in enumerate(self.u[port.name]) if not math.isfinite(value)]
        if why:
            self.log(f"doStep(t = {current_time!r} s, h = {step_size!r} s) refused, the state is unchanged: "
                     + "; ".join(why), Fmi2Status.error)
            return False
        self.y = self.vehicle.advance(self.p, self.y, self.u, step_size, self.u_before or self.u)
        self.u_before = {name: value.copy() for name, value in self.u.items()}
        self.time = current_time + step_size
        self._cache = None
        return True

    # --- FMU state (fmi2Get/SetFMUstate, fmi2Serialize via pythonfmu's JSON) --------------------------
    def _get_fmu_state(self) -> dict:
        return {"p": asdict(self.p), "u": {name: value.tolist() for name, value in self.u.items()},
                "u_before": None if self.u_before is None else {name: value.tolist()
                                                                for name, value in self.u_before.items()},
                "y": self.y.tolist(), "time": self.time, "initialized": self.initialized, "problems": list(self.problems)}

    def _set_fmu_state(self, state: dict) -> None:
        self.p = Parameters(**state["p"])
        self.u = {name: np.array(value, dtype=float) for name, value in state["u"].items()}
        self.u_before = None if state["u_before"] is None else {
            name: np.array(value, dtype=float) for name, value in state["u_before"].items()}
        self.y = np.array(state["y"], dtype=float)
        self.time = float(state["time"])
        self.initialized = bool(state["initialized"])
        self.problems = list(state["problems"])
        self._cache = None

    # --- model description: units and the outputs' direct dependencies ----------------------------------
    def to_xml(self, model_options: dict | None = None) -> Element:
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for unit in sorted({var.unit for var in self.vars.values() if isinstance(var, UnitReal)}):
            SubElement(SubElement(units, "Unit", name=unit), "BaseUnit",
                       {base: str(exponent) for base, exponent in BASE_UNITS[unit].items()})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        structure = root.find("ModelStructure")
        for unknown in structure.find("Outputs"):
            name = self.vars[int(unknown.get("index")) - 1].name
            unknown.set("dependencies", " ".join(str(self._inputs[n]) for n in self._feedthrough[name]))
        initial = SubElement(structure, "InitialUnknowns")  # outputs and calculated parameters: on everything
        for index, var in enumerate(self.vars.values(), start=1):
            if var.causality in (Fmi2Causality.output, Fmi2Causality.calculatedParameter):
                SubElement(initial, "Unknown", index=str(index))
        return root
