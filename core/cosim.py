"""A fixed-step co-simulation master (fmpy): vehicle FMUs on a RailContact FMU, as a user's script runs them.

The master is Jacobi, as libcosim and Ecos are: at every communication point each FMU gets the others' outputs of
that point, then all step by h. The connections are the contract's (:data:`railgreen.contact.CONTRACT_CONNECTIONS`),
contact by contact: vehicle unit u (from 0) with n contacts drives the rail's contacts u n + 1 .. u n + n. The
vehicles' start outputs reach the rail during its initialization, as an fmpy script passes them (libcosim and Ecos
pass them before the first step). Studies run every co-simulation through :func:`run_vehicle_on_rail`.
"""

from __future__ import annotations

from ctypes import byref
from dataclasses import dataclass

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

from .contact import CONTRACT_CONNECTIONS
from .kernel import SLEEPER_QUANTITIES

LOG_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


class CosimulationError(RuntimeError):
    """A co-simulation that stopped: the failed call and the FMUs' warnings and errors logged before it."""


@dataclass
class FmuInstance:
    """An FMI 2.0 co-simulation instance of an unzipped FMU (:func:`extracted`), variables by name. The log
    messages of the instances sharing ``messages`` are appended there (not printed), each after the name of the
    instance that logged it: a refused call's reason is there."""

    unzipped: str
    name: str
    messages: list[str]

    def __post_init__(self) -> None:
        md = read_model_description(self.unzipped)
        self.references = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self._callbacks = message_callbacks(self.messages)  # held: the FMU calls them until it is freed
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipped,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)

    def initialize(self, start: dict[str, float | bool]) -> None:
        """Start values set in initialization mode, then initialized."""
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(start)
        self.slave.exitInitializationMode()

    def set(self, values: dict[str, float | bool]) -> None:
        unknown = sorted(set(values) - set(self.references))
        if unknown:
            raise KeyError(f"{self.name} has no variable {', '.join(unknown)}")
        set_values(self.slave, self.references, self.types, values)

    def get(self, names: list[str]) -> list[float]:
        return self.slave.getReal([self.references[n] for n in names])

    def close(self) -> None:
        try:
            self.slave.terminate()
        except Exception:  # an instance whose initialization failed may refuse it: it is freed all the same
            pass
        self.slave.freeInstance()


def set_values(slave: FMU2Slave, references: dict[str, int], types: dict[str, str],
               values: dict[str, float | bool | str]) -> None:
    """Set variables by name, each by its model-description type (Boolean, String, else Real)."""
    for name, value in values.items():
        if types[name] == "Boolean":
            slave.setBoolean([references[name]], [bool(value)])
        elif types[name] == "String":
            slave.setString([references[name]], [str(value)])
        else:
            slave.setReal([references[name]], [float(value)])


def message_callbacks(messages: list[str]) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks whose logger appends "instance: [STATUS] message" to ``messages``."""

    def log(component, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        messages.append(f"{instance.decode('utf-8', 'replace')}: [{LOG_LABELS[status]}] "
                        f"{message.decode('utf-8', 'replace')}")

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    return callbacks


def extracted(fmu: str) -> str:
    """The folder an FMU is unzipped to (a new temporary folder; keep it to reuse the FMU)."""
    return extract(str(fmu))


def connection_names(pairs: list[tuple[str, str]], unit: int, contacts: int,
                     vehicle_names: dict[str, str] | None = None) -> tuple[list[str], list[str]]:
    """(the vehicle unit's names, the rail's names) of the connections ``pairs`` (vehicle name, rail name) for unit
    ``unit`` (from 0), whose contacts i = 1 .. contacts are the rail's contacts unit * contacts + i. vehicle_names:
    the vehicle's variable of each vehicle-side name, ``{i}`` the contact (default ``name[{i}]``)."""
    pattern = {v: (vehicle_names or {}).get(v, f"{v}[{{i}}]") for v, _ in pairs}
    vehicle = [pattern[v].format(i=i + 1) for i in range(contacts) for v, _ in pairs]
    rail = [f"{r}[{unit * contacts + i + 1}]" for i in range(contacts) for _, r in pairs]
    return vehicle, rail


def run_vehicle_on_rail(rail: str, vehicles: list[str], contract: str, step: float, steps: int,
                        rail_start: dict[str, float | bool] | None = None,
                        vehicle_starts: list[dict[str, float | bool]] | None = None,
                        contacts_per_vehicle: int = 2, vehicle_names: dict[str, str] | None = None,
                        sleepers: int = 0) -> dict[str, np.ndarray]:
    """Run the co-simulation for ``steps`` communication steps of ``step`` s.

    rail, vehicles: unzipped FMU folders (:func:`extracted`), one vehicle instance per entry (a train: one per half
    bogie); vehicle_names: the vehicles' variable of each of the contract's vehicle-side names, ``{i}`` the contact
    (default ``name[{i}]``, as the example vehicles). Returns t (s, (k + 1) h for k = 0 .. steps - 1) and per contact
    (columns) the rail's contact force F (N, positive pressing the rail) and displacement w (m, positive down) after
    every step, and x_start, v_start (m, m/s): each contact's position and speed at the start; with ``sleepers`` (the
    rail FMU's sleeper outputs, k = 1 .. sleepers) also per sleeper (columns) after every step Q_pad (N, rail-seat
    force, positive pressing the sleeper down), Q_ballast (N, positive pressing the ballast) and z_sleeper (m,
    positive down), railgreen.kernel.SLEEPER_QUANTITIES. Raises
    :class:`CosimulationError` with the FMUs' logged reasons if a call fails."""
    to_rail, to_vehicle = CONTRACT_CONNECTIONS[contract]
    n = contacts_per_vehicle
    to_rail_names = [connection_names([(v, r) for r, v in to_rail.items()], u, n, vehicle_names)
                     for u in range(len(vehicles))]
    to_vehicle_names = [connection_names(list(to_vehicle.items()), u, n, vehicle_names) for u in range(len(vehicles))]
    contacts = len(vehicles) * n
    recorded = {**{q: [f"{q}[{i + 1}]" for i in range(contacts)] for q in ("F", "w")},
                **{q: [f"{q}[{k + 1}]" for k in range(sleepers)] for q in SLEEPER_QUANTITIES if sleepers}}
    record = {q: np.empty((steps, len(names))) for q, names in recorded.items()}
    instances: list[FmuInstance] = []
    messages: list[str] = []
    try:
        units = [FmuInstance(v, f"vehicle{u + 1}", messages) for u, v in enumerate(vehicles)]
        instances.extend(units)
        for unit, start in zip(units, vehicle_starts or [{} for _ in vehicles]):
            unit.initialize(start)

        def vehicle_outputs() -> dict[str, float]:
            values: dict[str, float] = {}
            for unit, (mine, theirs) in zip(units, to_rail_names):
                values.update(zip(theirs, unit.get(mine)))
            return values

        rail_instance = FmuInstance(rail, "rail", messages)
        instances.append(rail_instance)
        start = vehicle_outputs()
        rail_instance.initialize({**(rail_start or {}), **start})
        for k in range(steps):
            to_the_rail = vehicle_outputs()
            from_the_rail = [rail_instance.get(theirs) for _, theirs in to_vehicle_names]
            rail_instance.set(to_the_rail)
            for unit, (mine, _), values in zip(units, to_vehicle_names, from_the_rail):
                unit.set(dict(zip(mine, values)))
            rail_instance.slave.doStep(k * step, step)
            for unit in units:
                unit.slave.doStep(k * step, step)
            for quantity, names in recorded.items():
                record[quantity][k] = rail_instance.get(names)
    except Exception as err:
        logged = [m for m in messages if "[OK]" not in m.split(" ", 2)[:2]]
        raise CosimulationError("; ".join([str(err) or type(err).__name__, *logged[-4:]])) from err
    finally:
        for instance in instances:
            instance.close()
    return {"t": step * np.arange(1, steps + 1), **record,
            **{f"{q}_start": np.array([start[f"{q}[{i + 1}]"] for i in range(contacts)]) for q in ("x", "v")}}
