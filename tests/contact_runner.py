"""Drive RailContact FMUs with fmpy (each call in a subprocess of its own, through fmu_runner.run)."""

from __future__ import annotations

import math

from fmu_runner import Slave

from railgreen.contact import CONTRACT_CONNECTIONS

SPEED = 40.0


def _positions(k: int, h: float, n: int) -> dict[str, float]:
    return {**{f"x[{i + 1}]": SPEED * k * h - 2.5 * i for i in range(n)}, **{f"v[{i + 1}]": SPEED for i in range(n)}}


def rules(fmu: str, h: float, contacts: int, outputs: list[str]) -> dict:
    """Initialization outputs, a refused input / step / parameter, a state round trip, one more step."""
    slave = Slave(fmu, _positions(0, h, contacts))
    result = {"start": slave.get(outputs)}
    for k in range(3):
        slave.set(_positions(k, h, contacts))
        slave.fmu.doStep(k * h, h)
    status = {}
    for name, call in (("nan_input", lambda: slave.set({"x[1]": math.nan})),
                       ("step_after_nan", lambda: slave.fmu.doStep(3 * h, h)),
                       ("parameter_after_init", lambda: slave.set({"hertz_constant": 1e11})),
                       ("fraction_of_dt", lambda: slave.fmu.doStep(3 * h, 0.4 * float(slave.md.defaultExperiment.stepSize)))):
        try:
            call()
            status[name] = "ok"
        except Exception as error:  # fmpy raises on fmi2Error
            status[name] = type(error).__name__
    result["status"] = status
    slave.set(_positions(3, h, contacts))
    state = slave.fmu.serializeFMUstate(slave.fmu.getFMUstate())
    slave.fmu.doStep(3 * h, h)
    first = slave.get(outputs)
    slave.fmu.setFMUstate(slave.fmu.deSerializeFMUstate(state))
    slave.fmu.doStep(3 * h, h)
    result.update(first=first, again=slave.get(outputs), state_bytes=len(state))
    slave.close()
    return result


def late_inputs(fmu: str, h: float, contacts: int, inputs: dict[str, float], outputs: list[str]) -> dict:
    """A master that sets its connected values only after initialization (libcosim, Ecos): the start must use
    them. Returns the outputs after the first step, and those of an FMU given the values during initialization."""
    late = Slave(fmu, _positions(0, h, contacts))
    late.set(inputs)
    late.fmu.doStep(0.0, h)
    early = Slave(fmu, {**_positions(0, h, contacts), **inputs}, instance="early")
    early.fmu.doStep(0.0, h)
    result = {"late": late.get(outputs), "early": early.get(outputs)}
    late.close()
    early.close()
    return result


def vehicle_cosim(rail: str, vehicle: str, contract: str, h: float, steps: int, contacts: int = 2,
                  rail_start: dict[str, float] | None = None) -> dict:
    """A fixed-step (Jacobi) co-simulation of a RailContact FMU and a vehicle FMU, as an fmpy script does it:
    the vehicle's start outputs passed to the rail during its initialization, then at every point both exchange,
    then both step. Returns the rail's F (N) after each step (time (k + 1) h), per contact."""
    to_rail, to_vehicle = CONTRACT_CONNECTIONS[contract]
    car = Slave(vehicle, instance="vehicle")
    pairs_in = [(f"{r}[{i + 1}]", f"{v}[{i + 1}]") for r, v in to_rail.items() for i in range(contacts)]
    pairs_out = [(f"{v}[{i + 1}]", f"{r}[{i + 1}]") for v, r in to_vehicle.items() for i in range(contacts)]
    start = dict(zip([r for r, _ in pairs_in], car.get([v for _, v in pairs_in])))
    track = Slave(rail, {**(rail_start or {}), **start})
    forces = []
    for k in range(steps):
        rail_in = dict(zip([r for r, _ in pairs_in], car.get([v for _, v in pairs_in])))
        vehicle_in = dict(zip([v for v, _ in pairs_out], track.get([r for _, r in pairs_out])))
        track.set(rail_in)
        car.set(vehicle_in)
        track.fmu.doStep(k * h, h)
        car.fmu.doStep(k * h, h)
        forces.append(track.get([f"F[{i + 1}]" for i in range(contacts)]))
    track.close()
    car.close()
    return {"F": forces}
