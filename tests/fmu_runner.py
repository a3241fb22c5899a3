"""Drive a RailTrack FMU with fmpy, in a subprocess of its own (each FMU-loading test runs one).

``run(function, **kwargs)`` executes ``function(**kwargs)`` from this module in a fresh Python and
returns its JSON result, so an FMU that crashes or leaks cannot take the test session with it.
"""

from __future__ import annotations

import json
import math
import resource
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parent / "examples"


def run(function: str, timeout: float = 600, module: str = "fmu_runner", skip_teardown: bool = False,
        **kwargs) -> dict:
    """Run <module>.<function>(**kwargs) (a module in tests/) in a subprocess; return its JSON result (errors
    re-raised). skip_teardown: the subprocess ends with os._exit once its result is printed, for runs that load the
    example vehicles: plain pythonfmu FMUs without railgreen's shim, whose library corrupts the heap at process exit
    (docs/fmu-reference.md, pythonfmu 0.7.0, bug 1: a "corrupted double-linked list" abort after the run; seen in
    1 of 3 CI runs). railgreen's own FMUs keep their teardown checked (tests/test_teardown.py)."""
    ending = "; import os; os._exit(0)" if skip_teardown else ""
    code = (f"import json, sys; import {module}; "  # run in tests/: the module imports from there
            f"print('RESULT' + json.dumps({module}.{function}(**json.loads(sys.stdin.read()))), flush=True)"
            + ending)
    proc = subprocess.run([sys.executable, "-c", code], input=json.dumps(kwargs), capture_output=True, text=True,
                          timeout=timeout, cwd=HERE)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{function} failed (exit {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    result = json.loads(lines[-1][6:])
    result["_log"] = [line for line in proc.stdout.splitlines() if not line.startswith("RESULT")]
    return result


class Slave:
    """An instantiated and initialised FMU2Slave with name-based access and a log capture."""

    def __init__(self, fmu: str, start: dict[str, float] | None = None, instance: str = "rail",
                 unzip_dir: str | None = None) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.kinds = {v.name: v.type for v in self.md.modelVariables}
        self.unzip_dir = unzip_dir or extract(fmu)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(start or {})
        self.exit_status = self.fmu.exitInitializationMode()  # fmpy returns fmi2OK or fmi2Warning (raises beyond)

    def set(self, values: dict[str, float]) -> None:
        reals = {k: v for k, v in values.items() if self.kinds[k] == "Real"}
        bools = {k: v for k, v in values.items() if self.kinds[k] == "Boolean"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], list(reals.values()))
        if bools:
            self.fmu.setBoolean([self.vr[k] for k in bools], [bool(v) for v in bools.values()])

    def get(self, names: list[str]) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def drive(fmu: str, inputs: dict[str, list[float]], h: float, outputs: list[str],
          start: dict[str, float] | None = None, order: str = "set_then_get") -> dict:
    """Step an FMU through input samples at t_k = k h; outputs sampled at every t_k.

    order "set_then_get": at t_{k+1} set the new inputs, then read (outputs see their own time's inputs);
    "get_then_set": read right after the step, as fmpy's simulate_fmu, libcosim and Ecos do.
    """
    names = list(inputs)
    samples = np.array([inputs[n] for n in names])
    first = dict(zip(names, samples[:, 0]))
    slave = Slave(fmu, {**(start or {}), **first})
    record = [slave.get(outputs)]
    for k in range(1, samples.shape[1]):
        slave.fmu.doStep(currentCommunicationPoint=(k - 1) * h, communicationStepSize=h)
        if order == "set_then_get":
            slave.set(dict(zip(names, samples[:, k])))
            record.append(slave.get(outputs))
        else:
            record.append(slave.get(outputs))
            slave.set(dict(zip(names, samples[:, k])))
    slave.close()
    return {"outputs": np.array(record).T.tolist()}


def simulate(fmu: str, inputs: dict[str, list[float]], h: float, outputs: list[str],
             start: dict[str, float] | None = None) -> dict:
    """fmpy.simulate_fmu with an input array (values held between samples)."""
    from fmpy import simulate_fmu

    n = len(next(iter(inputs.values())))
    dtype = [("time", np.float64)] + [(name, np.float64) for name in inputs]
    signals = np.array(list(zip(h * np.arange(n), *inputs.values())), dtype=dtype)
    result = simulate_fmu(fmu, start_time=0.0, stop_time=h * (n - 1), step_size=h, output_interval=h,
                          input=signals, output=outputs, start_values=start or {})
    return {"outputs": [result[name].tolist() for name in outputs], "time": result["time"].tolist()}


def bad_inputs(fmu: str, dt: float) -> dict:
    """Refused steps and inputs: status, the logged message, and that the instance carries on."""
    from fmpy.fmi1 import FMICallException

    slave = Slave(fmu, {"F[1]": 1.0, "x[1]": 0.0})
    outcomes = {}
    cases = {"fractional_step": (1.5 * dt, {}), "negative_step": (-dt, {}), "zero_step": (0.0, {}),
             "nan_step": (float("nan"), {}), "nan_force": (dt, {"F[1]": float("nan")}),
             "inf_position": (dt, {"x[1]": float("inf")})}
    for name, (step, values) in cases.items():
        slave.set(values)
        try:
            slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=step)
            outcomes[name] = "ok"
        except FMICallException as err:
            outcomes[name] = int(err.status)
    w_before = slave.get(["w[1]"])[0]
    slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=dt)  # carries on
    outcomes["after"] = [w_before, slave.get(["w[1]"])[0]]
    slave.fmu.doStep(currentCommunicationPoint=dt, communicationStepSize=4 * dt * (1 + 2e-16))  # float noise is fine
    slave.close()
    return outcomes


def huge_steps(fmu: str, dt: float) -> dict:
    """A step of 1e300 s with a new force (works: the held inputs become the whole history), one whose sample
    count overflows (refused, instance unchanged), then an ordinary step."""
    from fmpy.fmi1 import FMICallException

    slave = Slave(fmu, {"F[1]": 1.0, "x[1]": 0.3})
    out = {"static": slave.get(["w[1]"])[0]}
    slave.set({"F[1]": 2.0})
    slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e300)
    out["after_huge"] = slave.get(["w[1]"])[0]
    try:
        slave.fmu.doStep(currentCommunicationPoint=1e300, communicationStepSize=1.7976931348623157e308)
        out["overflow"] = "ok"
    except FMICallException as err:
        out["overflow"] = int(err.status)
    out["after_refusal"] = slave.get(["w[1]"])[0]
    slave.fmu.doStep(currentCommunicationPoint=1e300, communicationStepSize=dt)
    out["after_step"] = slave.get(["w[1]"])[0]
    slave.close()
    return out


def states(fmu: str, dt: float, steps: int) -> dict:
    """Save, step, restore, step: identical; serialize into a new instance: identical; reset: as new."""
    def run_steps(slave: Slave, k0: int) -> list[float]:
        out = []
        for k in range(k0, k0 + steps):
            slave.fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
            slave.set({"x[1]": 40.0 * (k + 1) * dt, "F[1]": 1.0 + np.sin(2 * np.pi * 772 * (k + 1) * dt)})
            out.append(slave.get(["w[1]"])[0])
        return out

    a = Slave(fmu, {"F[1]": 1.0, "x[1]": 0.0}, instance="a")
    run_steps(a, 0)
    saved = a.fmu.getFMUstate()
    serialized = bytes(a.fmu.serializeFMUstate(saved))
    first = run_steps(a, steps)
    a.fmu.setFMUstate(saved)
    again = run_steps(a, steps)
    b = Slave(fmu, {"F[1]": 0.0, "x[1]": 5.0}, instance="b", unzip_dir=a.unzip_dir)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(serialized))
    other = run_steps(b, steps)
    a.fmu.freeFMUstate(saved)
    a.fmu.reset()
    a.fmu.setupExperiment(startTime=0.0)
    a.fmu.enterInitializationMode()
    a.set({"F[1]": 1.0, "x[1]": 0.0})
    a.fmu.exitInitializationMode()
    after_reset = run_steps(a, 0)
    fresh = Slave(fmu, {"F[1]": 1.0, "x[1]": 0.0}, instance="c", unzip_dir=a.unzip_dir)
    new = run_steps(fresh, 0)
    for s in (a, b, fresh):
        s.close()
    return {"first": first, "again": again, "other": other, "after_reset": after_reset, "fresh": new,
            "state_bytes": len(serialized)}


def two_instances(fmu: str, dt: float, steps: int) -> dict:
    """Two instances of one FMU in one process, interleaved, vs each alone."""
    def inputs(k: int, which: int) -> dict:
        return {"F[1]": 1.0 if which == 0 else 2.0, "x[1]": (40.0 if which == 0 else -25.0) * k * dt}

    together = [Slave(fmu, inputs(0, i), instance=f"r{i}") for i in range(2)]
    out = [[], []]
    for k in range(steps):
        for i, s in enumerate(together):
            s.fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
            s.set(inputs(k + 1, i))
            out[i].append(s.get(["w[1]"])[0])
    alone = []
    for i in range(2):
        s = Slave(fmu, inputs(0, i), instance=f"alone{i}")
        series = []
        for k in range(steps):
            s.fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
            s.set(inputs(k + 1, i))
            series.append(s.get(["w[1]"])[0])
        alone.append(series)
        s.close()
    for s in together:
        s.close()
    return {"together": out, "alone": alone}


def long_run(fmu: str, h: float, seconds: float) -> dict:
    """Peak RSS (MB) after 1 s and at the end of a long run at 40 m/s."""
    slave = Slave(fmu, {"F[1]": 1.0, "x[1]": 0.0})
    rss = {}
    n = int(round(seconds / h))
    for k in range(n):
        slave.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        slave.set({"x[1]": 40.0 * (k + 1) * h})
        slave.get(["w[1]"])
        if k + 1 in (int(round(1.0 / h)), n):
            rss[str(round((k + 1) * h, 6))] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    w = slave.get(["w[1]"])[0]
    slave.close()
    return {"rss_mb": rss, "w_end": w}


def libcosim(inputs: dict[str, list[float]], h: float, outputs: list[str], fmu: str | None = None,
             ssp: str | None = None, start: dict[str, float] | None = None, instance: str = "rail") -> dict:
    """OSP libcosim (libcosimpy), fixed step h, from the FMU through its API or from an SSP file
    (component `instance`): start values and the first inputs as initial values, inputs by an override
    manipulator, outputs by a last-value observer after every step (libcosim initializes in its first
    step, so it shows no outputs of t = 0)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    step = int(round(h * 1e9))
    if ssp is not None:
        execution = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=step)
        index = execution.slave_index_from_instance_name(instance)
    else:
        execution = CosimExecution.from_step_size(step_size=step)
        index = execution.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name=instance))
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    manipulator, observer = CosimManipulator.create_override(), CosimObserver.create_last_value()
    execution.add_manipulator(manipulator)
    execution.add_observer(observer)
    names = list(inputs)
    samples = np.array([inputs[n] for n in names])
    for name, value in [*(start or {}).items(), *zip(names, samples[:, 0])]:
        execution.real_initial_value(index, vr[name], float(value))
    record = []
    for k in range(samples.shape[1] - 1):
        manipulator.slave_real_values(index, [vr[n] for n in names], samples[:, k].tolist())
        if not execution.step():
            raise RuntimeError(f"libcosim step {k} failed")
        record.append(observer.last_real_values(index, [vr[n] for n in outputs]))
    return {"outputs": np.array(record).T.tolist()}


def ecos(inputs: dict[str, list[float]], h: float, outputs: list[str], fmu: str | None = None,
         ssp: str | None = None, start: dict[str, float] | None = None, instance: str = "rail",
         with_start: bool = False) -> dict:
    """Ecos (ecospy), fixed step h, from the FMU or an SSP file (component `instance`): start values and the
    first inputs set before initialization, inputs before each step, outputs after it (with_start: and the
    outputs after initialization as the first row)."""
    from ecospy import EcosSimulation, EcosSimulationStructure

    if ssp is None:
        structure = EcosSimulationStructure()
        structure.add_model(instance, fmu)
        source = {"structure": structure}
    else:
        source = {"ssp_path": ssp}
    names = list(inputs)
    samples = np.array([inputs[n] for n in names])
    record = []
    with EcosSimulation(step_size=h, **source) as sim:
        for name, value in [*(start or {}).items(), *zip(names, samples[:, 0])]:
            sim.set_real(f"{instance}::{name}", float(value))
        sim.init()
        if with_start:
            record.append([sim.get_real(f"{instance}::{n}") for n in outputs])
        for k in range(samples.shape[1] - 1):
            for name, value in zip(names, samples[:, k]):
                sim.set_real(f"{instance}::{name}", float(value))
            sim.step()
            record.append([sim.get_real(f"{instance}::{n}") for n in outputs])
        sim.terminate()
    return {"outputs": np.array(record).T.tolist()}


def libcosim_system(ssp: str, h: float, steps: int, outputs: list[list[str]],
                    initial: list[list] | None = None) -> dict:
    """A coupled SSP system in libcosim; outputs [[component, variable], ...] after every step.

    initial: [[component, variable, value], ...] set by the master as initial values (over the SSP's).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    execution = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=int(round(h * 1e9)))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    components = {c for c, _ in outputs} | {c for c, _, _ in initial or []}
    index = {c: execution.slave_index_from_instance_name(c) for c in components}
    refs = {c: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for c, i in index.items()}
    for component, name, value in initial or []:
        execution.real_initial_value(index[component], refs[component][name], float(value))
    record, times = [], []
    for k in range(steps):
        times.append(execution.status().current_time / 1e9)  # integer ns, as libcosim converts them
        if not execution.step():
            raise RuntimeError(f"libcosim step {k} failed")
        record.append([observer.last_real_values(index[c], [refs[c][n]])[0] for c, n in outputs])
    return {"outputs": np.array(record).T.tolist(), "times": times}


def ecos_system(ssp: str, h: float, steps: int, outputs: list[list[str]]) -> dict:
    """A coupled SSP system in Ecos; outputs [[component, variable], ...] after every step."""
    from ecospy import EcosSimulation

    record, times = [], []
    sim = EcosSimulation(step_size=h, ssp_path=ssp)
    sim.init(parameter_set="initialValues")
    for _ in range(steps):
        times.append(sim.get_time())  # Ecos sums its steps: t differs from k h in the last bits
        sim.step()
        record.append([sim.get_real(f"{c}::{n}") for c, n in outputs])
    sim.terminate()
    sim.free()  # freed as a user's script would (the pythonfmu teardown crash is contained: README)
    return {"outputs": np.array(record).T.tolist(), "times": times}


def fmpy_system(rail: str, wheels: list[str], h: float, steps: int, implicit: bool = True,
                wheel_start: list[dict] | None = None) -> dict:
    """The coupled system with fmpy and the example's own fixed-step master loop."""
    run_coupled = runpy.run_path(str(EXAMPLES / "coupled_fmpy.py"))["run_coupled"]
    return run_coupled(rail, wheels, h, steps, implicit, wheel_start)


def wheel_bad_mass(fmu: str) -> dict:
    """A Wheel FMU with a negative mass: the end of initialization is refused (status) with a logged reason."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="wheel")
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["mass"]], [-1.0])
    try:
        slave.exitInitializationMode()
        status = 0
    except FMICallException as err:
        status = int(err.status)
    slave.freeInstance()
    return {"status": status}


def wheel_states(rail: str, wheel: str, h: float, steps: int, wheel_start: dict) -> dict:
    """Coupled one-wheel run: save both FMUs' states, run on, restore, run again; serialize into new instances."""
    Instance = runpy.run_path(str(EXAMPLES / "coupled_fmpy.py"))["Instance"]

    def couple(r, w, k0: int, n: int) -> list[float]:
        out = []
        for k in range(k0, k0 + n):
            wo, ro = w.get(["F", "x", "v"]), r.get(["w_pred[1]", "C0[1]", "C1[1]", "w[1]"])
            r.set({"F[1]": wo[0], "x[1]": wo[1], "v[1]": wo[2]})
            w.set(dict(zip(("w_pred", "C0", "C1", "w"), ro)))
            for inst in (r, w):
                inst.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            out.append(w.get(["F"])[0])
        return out

    w = Instance(wheel, "wheel1", wheel_start)
    first = w.get(["F", "x", "v"])
    r = Instance(rail, "rail", {"delayed_inputs": True, "F[1]": first[0], "x[1]": first[1], "v[1]": first[2]})
    couple(r, w, 0, steps)
    saved = (r.slave.getFMUstate(), w.slave.getFMUstate())
    blobs = (bytes(r.slave.serializeFMUstate(saved[0])), bytes(w.slave.serializeFMUstate(saved[1])))
    once = couple(r, w, steps, steps)
    r.slave.setFMUstate(saved[0])
    w.slave.setFMUstate(saved[1])
    again = couple(r, w, steps, steps)
    r2, w2 = Instance(rail, "rail2", {"delayed_inputs": True}), Instance(wheel, "wheel2")
    r2.slave.setFMUstate(r2.slave.deSerializeFMUstate(blobs[0]))
    w2.slave.setFMUstate(w2.slave.deSerializeFMUstate(blobs[1]))
    other = couple(r2, w2, steps, steps)
    for inst in (r, w, r2, w2):
        inst.close()
    return {"once": once, "again": again, "other": other}


def instantiate(unzip_dir: str) -> dict:
    """Instantiate an extracted FMU with debug logging off: did it work? (its log lines come back in _log)"""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(unzip_dir)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="rail")
    try:
        fmu.instantiate(loggingOn=False)
    except Exception:  # fmpy raises a bare Exception when fmi2Instantiate returns NULL
        return {"instantiated": False}
    fmu.freeInstance()
    return {"instantiated": True}


# ---- the models' reference CSVs (fmu_src/models/<Model>/<Model>_in.csv, _ref.csv) --------------------
def reference_loop(fmu: str, input_csv: str, h: float, outputs: list[str], start: dict[str, float] | None = None,
                   instance: str = "model") -> dict:
    """An FMU2Slave loop in the order of the reference CSVs (and of fmpy's simulate_fmu, libcosim, Ecos):
    start values and inputs of row 0 in initialization mode, outputs read after it (row 0); then for every
    row k: set its inputs, doStep(k h, h), read the outputs (row k + 1, before that row's inputs are set)."""
    from fmpy.util import read_csv

    signals = read_csv(input_csv)
    names = [n for n in signals.dtype.names if n != "time"]
    slave = Slave(fmu, {**(start or {}), **{n: float(signals[n][0]) for n in names}}, instance=instance)
    record = [slave.get(outputs)]
    for k in range(len(signals) - 1):
        slave.set({n: float(signals[n][k]) for n in names})
        slave.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        record.append(slave.get(outputs))
    slave.close()
    return {"outputs": np.array(record).T.tolist(), "time": (h * np.arange(len(record))).tolist()}


def simulate_csv(fmu: str, input_csv: str, h: float, outputs: list[str], start: dict[str, float] | None = None) -> dict:
    """fmpy.simulate_fmu with the input CSV (fmpy.util.read_csv) as its input signal, fixed step h."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    signals = read_csv(input_csv)
    result = simulate_fmu(fmu, start_time=0.0, stop_time=float(signals["time"][-1]), step_size=h, output_interval=h,
                          input=signals, output=outputs, start_values=start or {})
    return {"outputs": [result[name].tolist() for name in outputs], "time": result["time"].tolist()}


# ---- the runtimes against each other ---------------------------------------------------------------------
MOVING_OUTPUTS = ("w[1]", "w[2]", "w_pred[1]")


def moving_steps(slave: Slave, dt: float, k0: int, steps: int, outputs: tuple[str, ...] = MOVING_OUTPUTS) -> list[float]:
    """Steps k0.. of a moving 772 Hz force on contact 1 (0.5 N on contact 2, 2.5 m behind); the outputs (default w and
    w_pred) after each."""
    out = []
    for k in range(k0, k0 + steps):
        t = k * dt
        slave.set({"F[1]": 1 + math.sin(2 * math.pi * 772 * t), "x[1]": -1.8 + 40 * t, "F[2]": 0.5,
                   "x[2]": -4.3 + 40 * t})
        slave.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        out.extend(slave.get(list(outputs)))
    return out


def serialized_state(fmu: str, dt: float, steps: int, outputs: tuple[str, ...] = MOVING_OUTPUTS) -> dict:
    """The serialized state after `steps` moving steps, and the outputs of the steps after it."""
    slave = Slave(fmu)
    moving_steps(slave, dt, 0, steps)
    state = slave.fmu.getFMUstate()
    data = bytes(slave.fmu.serializeFMUstate(state))
    after = moving_steps(slave, dt, steps, steps, outputs)
    slave.close()
    return {"state": data.hex(), "after": after}


def continue_from(fmu: str, state: str, dt: float, k0: int, steps: int,
                  outputs: tuple[str, ...] = MOVING_OUTPUTS) -> dict:
    """A new instance continued from a serialized state (hex) of possibly another runtime."""
    slave = Slave(fmu)
    slave.fmu.setFMUstate(slave.fmu.deSerializeFMUstate(bytes.fromhex(state)))
    after = moving_steps(slave, dt, k0, steps, outputs)
    slave.close()
    return {"after": after}


def refusals(fmu: str, dt: float) -> dict:
    """(status, logged message) of calls every runtime refuses or answers with a warning."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    slave = Slave(fmu, {"F[1]": 1.0})
    calls = {"fractional step": lambda: slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * dt),
             "overflowing step": lambda: slave.fmu.doStep(currentCommunicationPoint=0.0,
                                                          communicationStepSize=1.7976931348623157e308),
             "x beyond its limit": lambda: slave.fmu.fmi2SetReal(slave.fmu.component, (fmi2ValueReference * 1)(
                 slave.vr["x[1]"]), 1, (fmi2Real * 1)(1e300)),
             "step after it": lambda: slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=dt),
             "fixed parameter": lambda: slave.set({"cross_coupling": False}),
             "output set": lambda: slave.set({"w[1]": 1.0}),
             "unknown reference": lambda: slave.fmu.getReal([10 ** 6]),
             "damaged state": lambda: slave.fmu.deSerializeFMUstate(b"RGSTATE\0" + bytes(200))}
    statuses = {}
    for name, call in calls.items():
        try:
            statuses[name] = int(call() or 0)  # the raw fmi2SetReal gives its status; fmpy raises above Warning
        except FMICallException as err:
            statuses[name] = int(err.status)
    slave.close()
    return {"statuses": statuses}


# ---- FMI 3.0 ---------------------------------------------------------------------------------------------
def fmi3_drive(fmu: str, dt: float, steps: int, arrays: tuple[str, ...] = ("w", "w_obs", "w_pred"),
               values: int = 5) -> dict:
    """The moving_steps scenario through the FMI 3.0 API (arrays): the arrays (values: their elements in all; default
    w, w_obs, w_pred) after each step; then a refused step, a refused size, a state round trip and a serialized state
    continued in a new instance."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip_dir = extract(fmu)

    def new() -> FMU3Slave:
        slave = FMU3Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="rail3")
        slave.instantiate()
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        return slave

    def go(slave: FMU3Slave, k0: int, n: int) -> list[float]:
        out = []
        for k in range(k0, k0 + n):
            t = k * dt
            slave.setFloat64([vr["F"], vr["x"]], [1 + math.sin(2 * math.pi * 772 * t), 0.5, -1.8 + 40 * t, -4.3 + 40 * t])
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            out.extend(slave.getFloat64([vr[name] for name in arrays], nValues=values))
        return out

    slave = new()
    result = {"outputs": go(slave, 0, steps), "sizes": slave.getUInt64([vr["n_contacts"], vr["n_observers"]])}
    statuses = {}
    for name, call in {"fractional step": lambda: slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * dt),
                       "another size": lambda: slave.setUInt64([vr["n_contacts"]], [3]),
                       "output set": lambda: slave.setFloat64([vr["w"]], [0.0, 0.0])}.items():
        try:
            call()
            statuses[name] = 0
        except Exception as err:  # fmpy's FMICallException carries the status
            statuses[name] = int(getattr(err, "status", -1))
    result["statuses"] = statuses
    state = slave.getFMUState()
    once = go(slave, steps, steps)
    slave.setFMUState(state)
    result["again_equal"] = go(slave, steps, steps) == once
    data = slave.serializeFMUState(state)
    other = new()
    other.setFMUState(other.deserializeFMUState(data))
    result["other_equal"] = go(other, steps, steps) == once
    for s in (other, slave):
        s.terminate()
        s.freeInstance()
    return result


def fmi3_simulate(fmu: str, dt: float, stop: float, start: dict) -> dict:
    """fmpy.simulate_fmu of an FMI 3.0 FMU with array start values; the arrays' last rows."""
    from fmpy import simulate_fmu

    result = simulate_fmu(fmu, stop_time=stop, step_size=dt, output_interval=dt, start_values=start)
    return {name: np.asarray(result[name][-1]).tolist() for name in ("w", "w_obs", "C0")}


def two_contacts(fmu: str, dt: float, steps: int,
                 outputs: tuple[str, ...] = ("w[1]", "w[2]", "w_obs[1]", "w_pred[1]", "w_pred[2]")) -> dict:
    """moving_steps through the FMI 2.0 API, with the outputs of fmi3_drive (default w[1..2], w_obs[1], w_pred[1..2])."""
    slave = Slave(fmu)
    out = moving_steps(slave, dt, 0, steps, outputs)
    slave.close()
    return {"outputs": out}
