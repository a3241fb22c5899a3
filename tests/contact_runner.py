"""Drive RailContact FMUs with fmpy (each call in a subprocess of its own, through fmu_runner.run)."""

from __future__ import annotations

import math

from fmu_runner import Slave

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
