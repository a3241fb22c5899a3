"""The FMI 2.0 model description of any railgreen FMU, generated from its variable list."""

from __future__ import annotations

import datetime
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from ... import __version__
from .variables import Variable

UNITS = {"s": {"s": "1"}, "m": {"m": "1"}, "N": {"kg": "1", "m": "1", "s": "-2"}, "m/N": {"kg": "-1", "s": "2"},
         "kg": {"kg": "1"}, "m/s": {"m": "1", "s": "-1"}, "N/m1.5": {}}  # N/m^1.5 has no integer base-unit form
LOG_CATEGORIES = {"logStatusWarning": "warnings", "logStatusDiscard": "refused steps", "logStatusError": "errors",
                  "logStatusFatal": "fatal errors", "logAll": "all messages"}


def model_description(*, variables: list[Variable], model_name: str, model_identifier: str, guid: str, step: float,
                      description: str, tool: str, source_files: tuple[str, ...] = ()) -> bytes:
    """The FMI 2.0 modelDescription.xml, generated from the variable list (value reference = position).

    step: the default experiment's step, s; tool: what runs the model (e.g. "pythonfmu 0.7.0");
    source_files: the C sources in sources/ of a native FMU (then no Python is needed to run it)."""
    native = bool(source_files)
    root = Element("fmiModelDescription", fmiVersion="2.0", modelName=model_name, guid=guid,
                   description=description, author="railgreen", version=__version__,
                   generationTool=f"railgreen {__version__} ({tool})",
                   generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   variableNamingConvention="structured", numberOfEventIndicators="0")
    cosim = SubElement(root, "CoSimulation", modelIdentifier=model_identifier,
                       needsExecutionTool="false" if native else "true",
                       canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false",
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
            typed.update(min=repr(-float(var.limit)), max=repr(float(var.limit)))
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
