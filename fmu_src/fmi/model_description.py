"""The FMI 2.0 model description of any railgreen FMU, generated from its variable list."""

from __future__ import annotations

import datetime
import importlib
import re
from dataclasses import dataclass, replace
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from ... import __version__
from .variables import Variable

UNITS = {"s": {"s": "1"}, "m": {"m": "1"}, "N": {"kg": "1", "m": "1", "s": "-2"}, "m/N": {"kg": "-1", "s": "2"},
         "kg": {"kg": "1"}, "m/s": {"m": "1", "s": "-1"}, "N/m1.5": {},  # N/m^1.5 has no integer base-unit form
         "N/m": {"kg": "1", "s": "-2"}, "N.s/m": {"kg": "1", "s": "-1"}, "m/s2": {"m": "1", "s": "-2"},
         "N.m": {"kg": "1", "m": "2", "s": "-2"}}
LOG_CATEGORIES = {"logStatusWarning": "warnings", "logStatusDiscard": "refused steps", "logStatusError": "errors",
                  "logStatusFatal": "fatal errors", "logAll": "all messages"}


def can_interpolate_inputs(model_name: str) -> bool:
    """Whether a model takes input derivatives (FMI 2.0 canInterpolateInputs): its own declaration,
    CAN_INTERPOLATE_INPUTS in fmus/models/<model_name>/variables.py; False where it declares none."""
    try:
        declared = importlib.import_module(f"..models.{model_name}.variables", __package__)
    except ModuleNotFoundError:
        return False
    return bool(getattr(declared, "CAN_INTERPOLATE_INPUTS", False))


def model_description(*, variables: list[Variable], model_name: str, model_identifier: str, guid: str, step: float,
                      description: str, tool: str, source_files: tuple[str, ...] = (),
                      interpolates_inputs: bool | None = None) -> bytes:
    """The FMI 2.0 modelDescription.xml, generated from the variable list (value reference = position).

    step: the default experiment's step, s; tool: what runs the model (e.g. "pythonfmu 0.7.0");
    source_files: the C sources in sources/ of a native FMU (then no Python is needed to run it);
    interpolates_inputs: canInterpolateInputs (None: the model's declaration, :func:`can_interpolate_inputs`).
    maxOutputDerivativeOrder is left at its default, 0: no FMU here provides output derivatives."""
    native = bool(source_files)
    if interpolates_inputs is None:
        interpolates_inputs = can_interpolate_inputs(model_name)
    root = Element("fmiModelDescription", fmiVersion="2.0", modelName=model_name, guid=guid,
                   description=description, author="railgreen", version=__version__,
                   generationTool=f"railgreen {__version__} ({tool})",
                   generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   variableNamingConvention="structured", numberOfEventIndicators="0")
    cosim = SubElement(root, "CoSimulation", modelIdentifier=model_identifier,
                       needsExecutionTool="false" if native else "true",
                       canHandleVariableCommunicationStepSize="true",
                       canInterpolateInputs="true" if interpolates_inputs else "false",
                       canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                       canGetAndSetFMUstate="true", canSerializeFMUstate="true", providesDirectionalDerivative="false")
    if native:
        files = SubElement(cosim, "SourceFiles")
        for name in source_files:
            SubElement(files, "File", name=name)
    units = SubElement(root, "UnitDefinitions")
    used = {v.unit for v in variables if v.unit}
    for name, base in UNITS.items():
        if name in used:
            unit = SubElement(units, "Unit", name=name)
            if base:
                SubElement(unit, "BaseUnit", **base)
    categories = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(categories, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime="0.2", stepSize=repr(step))
    model_vars = SubElement(root, "ModelVariables")
    for vr, var in enumerate(variables):
        attrib = {"name": var.name, "valueReference": str(vr), "description": var.description,
                  "causality": var.causality, "variability": var.variability}
        if var.initial:
            attrib["initial"] = var.initial
        node = SubElement(model_vars, "ScalarVariable", **attrib)
        typed = {}
        if var.unit:
            typed["unit"] = var.unit
        if var.limit is not None:
            typed.update(min=repr(_minimum(var)), max=repr(float(var.limit)))
        if var.start is not None:
            typed["start"] = str(var.start).lower() if var.kind == "Boolean" else repr(float(var.start))
        SubElement(node, var.kind, **typed)
    index = {var.name: str(i + 1) for i, var in enumerate(variables)}
    structure = SubElement(root, "ModelStructure")
    outputs = SubElement(structure, "Outputs")
    initial = SubElement(structure, "InitialUnknowns")
    exact = [index[v.name] for v in variables if v.causality == "parameter"]
    for var in variables:
        if var.causality != "output":
            continue
        direct = [index[v.name] for v in variables if v.causality == "input" and v.attribute in var.depends]
        SubElement(outputs, "Unknown", index=index[var.name], dependencies=" ".join(direct),
                   dependenciesKind=" ".join(["dependent"] * len(direct)))
        at_start = [index[v.name] for v in variables if v.causality == "input"] + exact
        SubElement(initial, "Unknown", index=index[var.name], dependencies=" ".join(at_start),
                   dependenciesKind=" ".join(["dependent"] * len(at_start)))
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


# ---- FMI 3.0: arrays of the same variables ---------------------------------------------------------------
@dataclass(frozen=True)
class Group:
    """An FMI 3.0 variable: a run of the FMI 2.0 rows "name[1]".."name[n]" (an array) or one row (a scalar),
    or a structural parameter (kind "UInt64": the size of the arrays that name it as their dimension)."""

    name: str
    kind: str  # "Float64", "Boolean" or "UInt64"
    first_row: int  # the FMI 2.0 row (value reference) of its first element; -1 for a structural parameter
    count: int
    template: Variable  # the first row (causality, unit, description...)
    dimension: str | None = None  # the structural parameter giving its size
    starts: tuple = ()  # the start value of each element

    @property
    def description(self) -> str:
        """The first row's description; for an array, of element i (its "contact 1", "wheel 1", "observer 1",
        "sleeper 1" and "[1]" read with i, a sleeper's position "(x = 0.349 m)" as the i-th of the FMU's description:
        other numbers, as in "(k + 1/2) d", stay)."""
        if not self.dimension:
            return self.template.description
        text = re.sub(r"\b(contact|wheel|observer|sleeper) 1\b", r"\1 i", self.template.description)
        text = re.sub(r" \(x = [^)]* m\)", " (x: the i-th of the sleeper positions in the FMU's description)", text)
        return text.replace("[1]", "[i]")


def fmi3_groups(variables: list[Variable], arrays: dict[str, tuple[str, ...]]) -> list[Group]:
    """The FMI 3.0 variables of an FMI 2.0 list, value reference = position: the structural parameters of
    `arrays` (name -> the arrays it sizes) first, then the rows, those named name[1]..name[n] of an array in
    `arrays` as one array variable."""
    size_of = {base: size for size, bases in arrays.items() for base in bases}
    groups: list[Group] = []
    counts: dict[str, int] = {size: 0 for size in arrays}
    for row, var in enumerate(variables):
        base, kind = var.name.split("[")[0], "Float64" if var.kind == "Real" else var.kind
        if base not in size_of:
            groups.append(Group(base, kind, row, 1, var))
        elif groups and groups[-1].name == base:
            groups[-1] = replace(groups[-1], count=groups[-1].count + 1)
        else:
            groups.append(Group(base, kind, row, 1, var, size_of[base]))
    groups = [replace(g, starts=tuple(v.start for v in variables[g.first_row:g.first_row + g.count])) for g in groups]
    sized: dict[str, list[str]] = {size: [] for size in arrays}  # the arrays each size has in this FMU
    for group in groups:
        if group.dimension:
            counts[group.dimension] = group.count
            sized[group.dimension].append(group.name)
    structural = [Group(size, "UInt64", -1, count, Variable(size, "UInt64", "structuralParameter",
                                                            f"number of elements of {', '.join(sized[size])} "
                                                            "(compiled in: build another FMU for another size)",
                                                            start=count, variability="fixed"))
                  for size, count in counts.items() if count > 0]
    return structural + [g for g in groups if not (g.dimension and counts[g.dimension] == 0)]


def model_description3(*, groups: list[Group], model_name: str, model_identifier: str, token: str, step: float,
                       description: str) -> bytes:
    """The FMI 3.0 modelDescription.xml of the FMI 3.0 variables `groups` (value reference = position), for the
    native co-simulation runtime."""
    root = Element("fmiModelDescription", fmiVersion="3.0", modelName=model_name, instantiationToken=token,
                   description=description, author="railgreen", version=__version__,
                   generationTool=f"railgreen {__version__} (native C runtime)",
                   generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   variableNamingConvention="structured")
    SubElement(root, "CoSimulation", modelIdentifier=model_identifier, canHandleVariableCommunicationStepSize="true",
               canGetAndSetFMUState="true", canSerializeFMUState="true", hasEventMode="false",
               providesIntermediateUpdate="false", canReturnEarlyAfterIntermediateUpdate="false")
    units = SubElement(root, "UnitDefinitions")
    for name, base in UNITS.items():
        if name in {g.template.unit for g in groups} | {"s"}:  # s: the time
            SubElement(SubElement(units, "Unit", name=name), "BaseUnit", **base)
    categories = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(categories, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime="0.2", stepSize=repr(step))
    model_vars = SubElement(root, "ModelVariables")
    vr_of = {g.name: str(vr) for vr, g in enumerate(groups)}
    for vr, g in enumerate(groups):
        var = g.template
        attrib = {"name": g.name, "valueReference": str(vr), "description": g.description,
                  "causality": var.causality, "variability": var.variability}
        if var.initial and var.causality != "structuralParameter":
            attrib["initial"] = var.initial
        if var.unit:
            attrib["unit"] = var.unit
        if var.limit is not None:
            attrib.update(min=repr(_minimum(var)), max=repr(float(var.limit)))
        if var.start is not None:
            attrib["start"] = _start3(g)
        node = SubElement(model_vars, g.kind, **attrib)
        if g.dimension:
            SubElement(node, "Dimension", valueReference=vr_of[g.dimension])
    SubElement(model_vars, "Float64", name="time", valueReference=str(len(groups)), causality="independent",
               variability="continuous", description="simulation time", unit="s")  # not accessible by get/set
    structure = SubElement(root, "ModelStructure")
    inputs = [g for g in groups if g.template.causality == "input"]
    outputs = [(vr, g) for vr, g in enumerate(groups) if g.template.causality == "output"]
    for tag in ("Output", "InitialUnknown"):
        for vr, g in outputs:
            direct = [vr_of[i.name] for i in inputs if i.template.attribute in g.template.depends]
            SubElement(structure, tag, valueReference=str(vr), dependencies=" ".join(direct),
                       dependenciesKind=" ".join(["dependent"] * len(direct)))
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


def _minimum(var: Variable) -> float:
    """The declared min of a Real with a limit: its own minimum, or -limit."""
    return -float(var.limit) if var.minimum is None else float(var.minimum)


def _start3(group: Group) -> str:
    """The start attribute of an FMI 3.0 variable: all its elements' start values, space-separated."""
    if group.kind == "Boolean":
        return " ".join(str(bool(start)).lower() for start in group.starts)
    if group.kind == "UInt64":
        return str(group.count)
    return " ".join(repr(float(start)) for start in group.starts)
