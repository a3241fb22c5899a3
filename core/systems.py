"""SSP systems of a RailContact FMU and a vehicle FMU, generated from the contract's connections
(railgreen.contact.CONTRACT_CONNECTIONS): ``vehicle_suspension``, ``vehicle_wheel``, ``vehicle_hertz``."""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from .contact import CONTRACT_CONNECTIONS, CONTRACTS

VEHICLE_SYSTEMS = {f"vehicle_{contract}": contract for contract in CONTRACTS}
_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
       "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def vehicle_system_ssd(contract: str, contacts: int, vehicle_name: str,
                       vehicle_parameters: dict[str, float] | None = None) -> bytes:
    """SystemStructure.ssd: components ``rail`` (resources/RailContact.fmu) and ``vehicle``
    (resources/<vehicle_name>.fmu), connected per contact as the contract says; vehicle_parameters: the
    vehicle's parameter set "initialValues" (e.g. its speed, m/s)."""
    to_rail, to_vehicle = CONTRACT_CONNECTIONS[contract]
    root = Element("ssd:SystemStructureDescription", {"version": "1.0", "name": f"vehicle_{contract}",
                                                      **{f"xmlns:{k}": v for k, v in _NS.items()}})
    system = SubElement(root, "ssd:System", name=f"vehicle_{contract}")
    elements = SubElement(system, "ssd:Elements")
    indices = range(1, contacts + 1)
    rail_ports = [(f"{r}[{i}]", "input") for r in to_rail for i in indices] + \
                 [(f"{r}[{i}]", "output") for r in to_vehicle.values() for i in indices]
    vehicle_ports = [(f"{v}[{i}]", "output") for v in to_rail.values() for i in indices] + \
                    [(f"{v}[{i}]", "input") for v in to_vehicle for i in indices]
    for name, source, ports in (("rail", "RailContact", rail_ports), ("vehicle", vehicle_name, vehicle_ports)):
        component = SubElement(elements, "ssd:Component", name=name, source=f"resources/{source}.fmu")
        connectors = SubElement(component, "ssd:Connectors")
        for port, kind in ports:
            SubElement(SubElement(connectors, "ssd:Connector", name=port, kind=kind), "ssc:Real")
        if name == "vehicle" and vehicle_parameters:
            _parameter_set(component, vehicle_parameters)
    connections = SubElement(system, "ssd:Connections")
    for rail_input, vehicle_output in to_rail.items():
        for i in indices:
            SubElement(connections, "ssd:Connection", startElement="vehicle", startConnector=f"{vehicle_output}[{i}]",
                       endElement="rail", endConnector=f"{rail_input}[{i}]")
    for vehicle_input, rail_output in to_vehicle.items():
        for i in indices:
            SubElement(connections, "ssd:Connection", startElement="rail", startConnector=f"{rail_output}[{i}]",
                       endElement="vehicle", endConnector=f"{vehicle_input}[{i}]")
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


def _parameter_set(component: Element, values: dict[str, float]) -> None:
    """The component's parameter set "initialValues" (what Ecos and libcosim apply before initialization)."""
    binding = SubElement(SubElement(component, "ssd:ParameterBindings"), "ssd:ParameterBinding")
    parameter_set = SubElement(SubElement(binding, "ssd:ParameterValues"), "ssv:ParameterSet", version="1.0",
                               name="initialValues")
    parameters = SubElement(parameter_set, "ssv:Parameters")
    for name, value in values.items():
        SubElement(SubElement(parameters, "ssv:Parameter", name=name), "ssv:Real", value=repr(float(value)))


def write_vehicle_ssp(*, system: str, out: Path, rail_fmu: Path, vehicle_fmu: Path, contacts: int = 2,
                      vehicle_parameters: dict[str, float] | None = None) -> Path:
    """Pack a vehicle system (:data:`VEHICLE_SYSTEMS`) with its two FMUs, atomically."""
    if system not in VEHICLE_SYSTEMS:
        raise ValueError(f"system must be one of {', '.join(VEHICLE_SYSTEMS)}, got {system!r}")
    vehicle_fmu = Path(vehicle_fmu)
    ssd = vehicle_system_ssd(VEHICLE_SYSTEMS[system], contacts, vehicle_fmu.stem, vehicle_parameters)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr("SystemStructure.ssd", ssd)
        ssp.write(rail_fmu, "resources/RailContact.fmu")
        ssp.write(vehicle_fmu, f"resources/{vehicle_fmu.name}")
    partial.replace(out)
    return out
