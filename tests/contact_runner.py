"""Drive RailContact FMUs with fmpy (each call in a subprocess of its own, through fmu_runner.run)."""

from __future__ import annotations

import math
import runpy

from fmu_runner import EXAMPLES, Slave

SPEED = 40.0


def _positions(k: int, h: float, n: int) -> dict[str, float]:
    return {**{f"x[{i + 1}]": SPEED * k * h - 2.5 * i for i in range(n)}, **{f"v[{i + 1}]": SPEED for i in range(n)}}


def _steps(slave: Slave, h: float, contacts: int, steps: range, x0: float = 0.0) -> None:
    """Steps k of h, the contacts at 40 m/s from x0 - 2.5 (i - 1) m, their positions set before each."""
    for k in steps:
        slave.set(_moving(k, h, contacts, x0))
        slave.fmu.doStep(k * h, h)


def _moving(k: int, h: float, n: int, x0: float) -> dict[str, float]:
    """_positions shifted by x0 (m)."""
    return {name: value + (x0 if name.startswith("x") else 0.0) for name, value in _positions(k, h, n).items()}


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
                  vehicle_start: dict | None = None, rail_start: dict | None = None) -> dict:
    """The example's fixed-step (Jacobi) fmpy master (examples/vehicle_coupling.py): the rail's F (N) after each
    step (time (k + 1) h), per contact; vehicle_start, rail_start: the FMUs' parameters."""
    run_vehicle = runpy.run_path(str(EXAMPLES / "vehicle_coupling.py"))["run_vehicle"]
    return run_vehicle(rail, vehicle, contract, h, steps, contacts, vehicle_start, rail_start)


def swapped_states(python: str, native: str, h: float, contacts: int, outputs: list[str]) -> dict:
    """Run both runtimes 4 steps, swap their serialized states, run 4 more: the outputs after each of them, and
    those of the Python runtime continuing on its own state."""
    slaves = {name: Slave(fmu, _positions(0, h, contacts), instance=name) for name, fmu in
              (("python", python), ("native", native))}
    states = {}
    for name, slave in slaves.items():
        _steps(slave, h, contacts, range(4))
        states[name] = slave.fmu.serializeFMUstate(slave.fmu.getFMUstate())

    def continued(slave: Slave, state) -> list[float]:
        slave.fmu.setFMUstate(slave.fmu.deSerializeFMUstate(state))
        _steps(slave, h, contacts, range(4, 8))
        return slave.get(outputs)

    result = {"reference": continued(slaves["python"], states["python"]),
              "python_from_native": continued(slaves["python"], states["native"]),
              "native_from_python": continued(slaves["native"], states["python"])}
    for slave in slaves.values():
        slave.close()
    return result


def _status(call) -> int:
    """A call's FMI status: fmpy returns fmi2OK and fmi2Warning, and raises beyond."""
    from fmpy.fmi1 import FMICallException

    try:
        return int(call() or 0)
    except FMICallException as err:
        return int(err.status)


def _step(slave: Slave, t: float, h: float) -> int:
    """fmi2DoStep's status (fmpy's doStep drops a warning)."""
    return _status(lambda: slave.fmu.fmi2DoStep(slave.fmu.component, t, h, 1))


def start_warnings(fmu: str, h: float, contacts: int, start: dict[str, float], late: dict[str, float]) -> dict:
    """exitInitializationMode's status with `start` set in initialization mode, then a step's; and on a second
    instance the first step's status when `late` is set only after initialization (as libcosim and Ecos do), then
    the next step's. The log holds the warnings."""
    early = Slave(fmu, {**_positions(0, h, contacts), **start}, instance="early")
    statuses = {"exit": early.exit_status, "early step": _step(early, 0.0, h)}
    later = Slave(fmu, _positions(0, h, contacts), instance="late")
    statuses["late exit"] = later.exit_status
    later.set(late)
    statuses["late first step"] = _step(later, 0.0, h)
    statuses["late next step"] = _step(later, h, h)
    early.close()
    later.close()
    return {"statuses": statuses}


def long_steps(fmu: str, dt: float, contacts: int) -> dict:
    """Steps against max_step: 45 129 s with the default (refused: its seconds), max_step itself, just beyond it,
    and max_step values outside its range (refused when initialization ends)."""
    import time

    slave = Slave(fmu, _positions(0, dt, contacts))
    started = time.perf_counter()
    out = {"huge": _step(slave, 0.0, 45129.0)}
    out["huge_seconds"] = time.perf_counter() - started
    slave.close()
    small = Slave(fmu, {**_positions(0, dt, contacts), "max_step": 4 * dt}, instance="small")
    out["at the limit"] = _step(small, 0.0, 4 * dt)
    out["beyond the limit"] = _step(small, 4 * dt, 5 * dt)
    out["then within"] = _step(small, 4 * dt, dt)
    small.close()
    for name, value in (("below dt", 0.5 * dt), ("beyond 3600 s", 1e4)):  # exitInitializationMode refuses them
        out[name] = _status(lambda: Slave(fmu, {"max_step": value}, instance="bad").exit_status)
    return out


def profile_run(fmu: str, h: float, steps: int, contacts: int, outputs: list[str], start: dict | None = None,
                x0: float = 0.0) -> dict:
    """The outputs after each of `steps` steps of h, the contacts at 40 m/s from x0 - 2.5 (i - 1) m, `start` (the
    wheel profile's parameters) set in initialization."""
    slave = Slave(fmu, {**_moving(0, h, contacts, x0), **(start or {})})
    values = []
    for k in range(steps):
        _steps(slave, h, contacts, range(k, k + 1), x0)
        values.append(slave.get(outputs))
    slave.close()
    return {"outputs": values}


def profile_states(python: str, native: str, h: float, contacts: int, outputs: list[str], start: dict,
                   x0: float = 0.0) -> dict:
    """An instance of each runtime with `start` (the wheel profile's parameters) runs 4 steps (the contacts at 40 m/s
    from x0 - 2.5 (i - 1) m) and saves its state; a fresh instance of the other runtime, with the default parameters
    and positions, restores it: the outputs of 4 more steps of the saver and of the restorer."""
    fmus = {"python": python, "native": native}
    savers = {name: Slave(fmu, {**_moving(0, h, contacts, x0), **start}, instance=f"{name} saver")
              for name, fmu in fmus.items()}
    states = {}
    for name, slave in savers.items():
        _steps(slave, h, contacts, range(4), x0)
        states[name] = slave.fmu.serializeFMUstate(slave.fmu.getFMUstate())

    def continued(slave: Slave) -> list[float]:
        _steps(slave, h, contacts, range(4, 8), x0)
        return slave.get(outputs)

    result = {}
    for saver, restorer in (("python", "native"), ("native", "python")):
        target = Slave(fmus[restorer], _positions(0, h, contacts), instance=f"{restorer} restorer")
        target.fmu.setFMUstate(target.fmu.deSerializeFMUstate(states[saver]))
        result[f"{restorer}_from_{saver}"] = continued(target)
        target.close()
    for name, slave in savers.items():
        result[f"{name}_saver"] = continued(slave)
        slave.close()
    return result


def start_status(fmu: str, start: dict[str, float]) -> dict:
    """exitInitializationMode's status with `start` set in initialization mode (its reasons in the log)."""
    return {"status": _status(lambda: Slave(fmu, start).exit_status)}


def bogies_apart(train: str, bogie: str, h: float, steps: int, positions: list[float], outputs: list[str]) -> dict:
    """A suspension train FMU and, bogie by bogie (contacts 2k + 1, 2k + 2), a 2-contact one, each driven with those
    contacts' inputs at 40 m/s over a rail roughness sine, the vehicle bouncing at 6 Hz with a phase per contact:
    {"train": [step][name][contact], "bogies": the same from the bogie runs side by side}."""
    def inputs(contacts: list[int], t: float) -> dict[str, float]:
        values = {}
        for at, i in enumerate(contacts, start=1):
            phase = 2 * math.pi * 6 * t + i
            values.update({f"x[{at}]": positions[i] + SPEED * t, f"v[{at}]": SPEED, f"za[{at}]": 1e-4 * math.sin(phase),
                           f"vza[{at}]": 1e-4 * 2 * math.pi * 6 * math.cos(phase)})
        return values

    def driven(fmu: str, contacts: list[int]) -> list[list[list[float]]]:
        roughness = {"roughness_amplitude": 5e-6, "roughness_wavelength": SPEED / 772.0}
        slave = Slave(fmu, {**roughness, **inputs(contacts, 0.0)}, instance=f"contacts{contacts[0]}")
        record = []
        for k in range(steps):
            slave.fmu.doStep(k * h, h)
            slave.set(inputs(contacts, (k + 1) * h))
            record.append([slave.get([f"{name}[{at}]" for at in range(1, len(contacts) + 1)]) for name in outputs])
        slave.close()
        return record

    bogies = [driven(bogie, [i, i + 1]) for i in range(0, len(positions), 2)]
    side_by_side = [[sum((run[k][q] for run in bogies), []) for q in range(len(outputs))] for k in range(steps)]
    return {"train": driven(train, list(range(len(positions)))), "bogies": side_by_side}


# ---- FMI 3.0 ---------------------------------------------------------------------------------------------
def _arrays(values: dict[str, float]) -> dict[str, list[float]]:
    """FMI 2.0 values by name ("x[1]", "x[2]", ...) as the FMI 3.0 arrays they are elements of ("x": [...])."""
    arrays: dict[str, list[float]] = {}
    for name, value in values.items():
        arrays.setdefault(name.split("[")[0], []).append(value)
    return arrays


def fmi3_profile_run(fmu: str, h: float, steps: int, contacts: int, arrays: list[str], values: int,
                     flags: dict[str, list[bool]] | None = None) -> dict:
    """profile_run through the FMI 3.0 API (x and v set as arrays, the Boolean arrays `flags` in initialization and
    read back): the `arrays` (`values` elements in all) after each step; then the statuses of refused calls; then a
    state saved, the next `steps` steps, the state restored and the same steps again, and the state serialized into
    a new instance and the same steps there."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip_dir = extract(fmu)

    def set_moving(slave: FMU3Slave, k: int) -> None:
        moving = _arrays(_moving(k, h, contacts, 0.0))
        slave.setFloat64([vr[name] for name in moving], [v for elements in moving.values() for v in elements])

    def new(name: str) -> FMU3Slave:
        slave = FMU3Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=name)
        slave.instantiate()
        slave.enterInitializationMode()
        set_moving(slave, 0)
        if flags:
            slave.setBoolean([vr[name] for name in flags], [v for elements in flags.values() for v in elements])
        slave.exitInitializationMode()
        return slave

    def go(slave: FMU3Slave, k0: int) -> list[list[float]]:
        out = []
        for k in range(k0, k0 + steps):
            set_moving(slave, k)
            slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            out.append(list(slave.getFloat64([vr[name] for name in arrays], nValues=values)))
        return out

    slave = new("contact3")
    result = {"outputs": go(slave, 0), "statuses": {}, "flags": list(slave.getBoolean(
        [vr[name] for name in flags], nValues=sum(map(len, flags.values())))) if flags else []}
    for name, call in {"output set": lambda: slave.setFloat64([vr["F"]], [0.0] * contacts),
                       "unknown reference": lambda: slave.getFloat64([len(vr) + 10], nValues=1),
                       "another size": lambda: slave.setUInt64([vr["n_sleepers"]], [3])}.items():
        try:
            call()
            result["statuses"][name] = 0
        except Exception as err:  # fmpy's FMICallException carries the status
            result["statuses"][name] = int(getattr(err, "status", -1))
    state = slave.getFMUState()
    result["continued"] = go(slave, steps)
    slave.setFMUState(state)
    result["restored"] = go(slave, steps)
    other = new("contact3 restorer")
    other.setFMUState(other.deserializeFMUState(slave.serializeFMUState(state)))
    result["deserialized"] = go(other, steps)
    for s in (other, slave):
        s.terminate()
        s.freeInstance()
    return result
