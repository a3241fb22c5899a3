"""Randomized FMI call sequences: the native runtime under sanitizers, and both runtimes call by call.

(a) tests/fuzz_driver.c, compiled with the native FMU's sources/ under AddressSanitizer + UBSan, makes
    random FMI calls on one or two instances and checks its invariants (status values, finite outputs,
    refused steps change nothing, restored states reproduce their outputs); see its header.
(b) The same random sequence of FMI calls (inputs, input derivatives, steps including refused ones, outputs,
    states, serialized and damaged state bytes, reset) is replayed through fmpy on a Python-runtime and a
    native FMU of one configuration: the statuses must be equal call by call and the outputs equal to
    the documented cross-runtime bound (EQUAL of the largest |output| in the run).

The replay runs in a subprocess per runtime (``python tests/test_fuzz.py``, input and result as JSON).
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from railgreen.build import build_railtrack_fmu
from railgreen.fmus.fmi.native import fmi_headers
from railgreen.kernel import KernelSettings

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

COARSE = KernelSettings(dt=1e-4)  # 1000 lags: fast, same physics
CACHE = ROOT / ".cache" / "kernels"
EQUAL = 1e-12  # the documented cross-runtime bound, relative to the largest |output|
NATIVE_SEEDS = range(1, 9)
NATIVE_CALLS = 400
REPLAY_SEEDS = (11, 12, 13)
REPLAY_CALLS = 250
SANITIZER_REPORTS = ("runtime error", "ERROR: AddressSanitizer", "LeakSanitizer")
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
INPUTS = ("F", "x", "v")
FLAGS = ("start_static", "cross_coupling", "delayed_inputs")
OUTPUTS_OF = ("w", "w_pred", "C0", "C1")
STEP_KINDS = ("k*dt", "1e300", "DBL_MAX", "0", "negative", "NaN", "1.5*dt", "tiny", "dt(1+1e-12)", "+Inf")
DAMAGES = ("truncated", "extended", "bad_magic", "random", "empty")


# ---- (a) the native runtime under sanitizers --------------------------------------------------------
def _build(out: Path, contacts: int, runtime: str) -> str:
    summary = build_railtrack_fmu(contacts=contacts, observers=(0.0,), out=out, settings=COARSE, cache_dir=CACHE,
                                  progress=False, runtime=runtime)
    assert summary["problems"] == []
    return summary["fmu"]


@pytest.fixture(scope="module")
def fuzz_drivers(tmp_path_factory: pytest.TempPathFactory) -> dict[int, tuple[Path, Path]]:
    """contacts -> (sanitized fuzz_driver, resource folder) for coarse native FMUs of 1 and 2 contacts (one observer)."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc) to build the fuzz driver with the FMU's sources")
    from test_native import _compile_with_sanitizers

    drivers = {}
    for contacts in (1, 2):
        tmp = tmp_path_factory.mktemp(f"fuzz_native{contacts}")
        with zipfile.ZipFile(_build(tmp / "RailTrack.fmu", contacts, "native")) as fmu:
            fmu.extractall(tmp / "fmu")
        driver = tmp / "fuzz_driver"
        _compile_with_sanitizers([HERE / "fuzz_driver.c", *sorted((tmp / "fmu" / "sources").glob("*.c"))],
                                 [fmi_headers(), tmp / "fmu" / "sources"], driver)
        drivers[contacts] = (driver, tmp / "fmu" / "resources")
    return drivers


def _fuzz(driver: Path, resources: Path, seed: int, calls: int) -> subprocess.CompletedProcess:
    return subprocess.run([str(driver), str(resources), str(seed), str(calls)], capture_output=True, text=True,
                          env={**os.environ, **SANITIZER_ENV}, timeout=300)


def _failures(result: subprocess.CompletedProcess) -> str:
    """The driver's FAILED lines (each after the calls that led to it) and the sanitizer's report."""
    lines = result.stdout.splitlines()
    shown = [line for k, line in enumerate(lines) if line.startswith("FAILED")
             or (k + 1 < len(lines) and lines[k + 1].startswith("FAILED") and line.startswith("call"))]
    return "\n".join(shown[:40]) + "\n" + result.stderr[-3000:]


@pytest.mark.parametrize("contacts", (1, 2), ids=("1contact", "2contacts"))
@pytest.mark.parametrize("seed", NATIVE_SEEDS, ids=[f"seed{seed}" for seed in NATIVE_SEEDS])
def test_random_call_sequences_keep_the_invariants_under_sanitizers(
        fuzz_drivers: dict[int, tuple[Path, Path]], contacts: int, seed: int) -> None:
    """Reproduce a failure with: fuzz_driver RESOURCE_FOLDER SEED CALLS (its trace shows the calls)."""
    driver, resources = fuzz_drivers[contacts]
    result = _fuzz(driver, resources, seed, NATIVE_CALLS)
    reports = [report for report in SANITIZER_REPORTS if report in result.stdout + result.stderr]
    assert result.returncode == 0 and not reports, f"seed {seed}, {contacts} contact(s): {reports}\n{_failures(result)}"
    assert result.stdout.strip().endswith(f"OK: 0 failure(s) in {NATIVE_CALLS} calls")
    assert sum(line.startswith("call ") for line in result.stdout.splitlines()) >= NATIVE_CALLS


def test_fuzz_trace_is_deterministic(fuzz_drivers: dict[int, tuple[Path, Path]]) -> None:
    """One seed, two runs, the same trace: nothing depends on uninitialised memory or addresses."""
    driver, resources = fuzz_drivers[2]
    first, second = (_fuzz(driver, resources, 1, 150).stdout for _ in range(2))
    assert first == second
    assert {"doStep", "getFMUstate", "deSerializeFMUstate"} <= {line.split()[1].split(".")[1].split("(")[0]
                                                                  for line in first.splitlines() if line.startswith("call")}


# ---- (b) both runtimes, the same random sequence --------------------------------------------------
def random_sequence(seed: int, calls: int, contacts: int, dt: float, bad_references: bool = False,
                    damaged_states: bool = False, derivatives: bool = False) -> list[list]:
    """A random sequence of FMI operations for ``replay`` (JSON-able lists; see there).

    Inputs are physical values or non-finite ones (refused: logged, value kept, next step refused); the
    finite extremes of the native fuzzer (1e300 m, DBL_MAX) are left out, as they would set the scale of the
    comparison. Flags are set only between reset and exitInitializationMode (they are fixed parameters).
    With bad_references, outputs are also set and unknown value references read; with damaged_states,
    deserialization also gets truncated, extended, bad-magic, random and empty bytes; with derivatives, input
    derivatives are set too (mostly order 1 of F, x, v; also other orders, outputs, parameters, unknown value
    references and non-finite values)."""
    rng = random.Random(seed)

    def value(name: str) -> float:
        if rng.random() < 0.1:
            return rng.choice([math.nan, math.inf, -math.inf])
        if rng.random() < 0.05:
            return rng.choice([-0.0, 5e-324])
        return {"F": rng.uniform(-2e5, 2e5), "x": rng.uniform(-5.0, 5.0), "v": rng.uniform(-60.0, 60.0)}[name]

    def inputs() -> list[list]:
        names = [f"{kind}[{rng.randint(1, contacts)}]" for kind in rng.sample(INPUTS, rng.randint(1, 3))]
        return [[name, value(name[0])] for name in names]

    def step() -> float:
        kind = "k*dt" if rng.random() < 0.6 else rng.choice(STEP_KINDS)
        return {"k*dt": rng.randint(1, 5) * dt, "1e300": 1e300, "DBL_MAX": 1.7976931348623157e308, "0": 0.0,
                "negative": -rng.randint(1, 3) * dt, "NaN": math.nan, "1.5*dt": 1.5 * dt, "tiny": 5e-324,
                "dt(1+1e-12)": dt * (1 + 1e-12), "+Inf": math.inf}[kind]

    def derivative() -> list:
        if rng.random() < 0.1:
            return [rng.choice(["w[1]", "x_obs[1]", "w_pred[2]", 10_000]), 1, 1.0]
        name = f"{rng.choice(INPUTS)}[{rng.randint(1, contacts)}]"
        order = 1 if rng.random() < 0.85 else rng.choice([0, 2, -1])
        rate = (rng.choice([math.nan, math.inf]) if rng.random() < 0.05
                else {"F": rng.uniform(-1e7, 1e7), "x": rng.uniform(-60.0, 60.0), "v": rng.uniform(-100.0, 100.0)}[name[0]])
        return [name, order, rate]

    ops: list[list] = []
    while len(ops) < calls:
        if derivatives and rng.random() < 0.12:
            ops.append(["derivatives", [derivative() for _ in range(rng.randint(1, 3))]])
            continue
        r, slot = rng.random(), rng.randint(0, 2)
        if r < 0.25:
            ops.append(["set", inputs()])
        elif r < 0.5:
            ops.append(["step", step()])
        elif r < 0.6:
            ops.append(["get"])
        elif r < 0.65:
            if bad_references and r < 0.63:
                ops.append(["set_output", f"{rng.choice(OUTPUTS_OF)}[{rng.randint(1, contacts)}]", 1.0])
            elif bad_references:
                ops.append(["get_unknown", rng.choice([10_000, 2**32 - 1])])
        elif r < 0.72:
            ops.append(["save", slot])
        elif r < 0.79:
            ops.append(["restore", slot])
        elif r < 0.81:
            ops.append(["free", slot])
        elif r < 0.86:
            ops.append(["serialize", slot])
        elif r < 0.95:
            damage = rng.choice(DAMAGES) if damaged_states and rng.random() < 0.6 else "intact"
            ops.append(["deserialize", slot, damage, rng.randint(1, 64)])
        else:
            ops.append(["reset", [[flag, rng.random() < 0.5] for flag in rng.sample(FLAGS, rng.randint(0, 3))],
                        inputs()])
    return ops


def _damaged(blob: bytes, damage: str, param: int) -> bytes:
    """Serialized state bytes damaged as named (param: bytes cut or added, the flipped bit, the random seed)."""
    if damage == "truncated":
        return blob[: max(0, len(blob) - param)]
    if damage == "extended":
        return blob + bytes(param)
    if damage == "bad_magic":
        flipped = bytearray(blob)
        flipped[(param // 8) % 8] ^= 1 << (param % 8)
        return bytes(flipped)
    if damage == "random":
        return random.Random(param).randbytes(len(blob))
    if damage == "empty":
        return b""
    return blob


def replay(fmu: str, ops: list[list], contacts: int) -> list[list]:
    """Run ``ops`` on one instance of ``fmu`` through fmpy; per op [statuses, outputs]: the op's status (-1: not
    run, no state to use), for ops followed by a read of all outputs also that read's status and the outputs. Ops: ["set", [[name, value], ...]], ["set_output", name, value],
    ["derivatives", [[name or value reference, order, value], ...]] (fmi2SetRealInputDerivatives),
    ["get_unknown", vr], ["step", h], ["get"], ["save"|"restore"|"free"|"serialize", slot],
    ["deserialize", slot, damage, param] (of the last serialized bytes), ["reset", flags, inputs]."""
    from ctypes import c_double, c_int, c_uint

    from fmpy.fmi1 import FMICallException
    from fmu_runner import Slave

    slave = Slave(fmu)
    names = [f"{kind}[{i}]" for kind in OUTPUTS_OF for i in range(1, contacts + 1)] + ["w_obs[1]"]
    held: dict[int, object] = {}
    blob = b""

    def call(function, *args) -> tuple[int, object]:
        try:
            return 0, function(*args)
        except FMICallException as err:
            return int(err.status), None

    def with_outputs(status: int) -> list:
        got, values = call(slave.get, names)
        return [[status, got], values or []]

    record: list[list] = []
    for k, op in enumerate(ops):
        print(f"op {k} {op}", flush=True)  # the last one shown is the culprit if the FMU crashes the process
        kind, slot = op[0], op[1] if len(op) > 1 else None
        if kind == "set":
            record.append([[call(slave.set, dict(op[1]))[0]], []])
        elif kind == "set_output":
            record.append([[call(slave.fmu.setReal, [slave.vr[op[1]]], [op[2]])[0]], []])
        elif kind == "get_unknown":
            record.append([[call(slave.fmu.getReal, [op[1]])[0]], []])
        elif kind == "derivatives":
            refs = [slave.vr[name] if isinstance(name, str) else name for name, _, _ in op[1]]
            n = len(refs)
            status = call(slave.fmu.fmi2SetRealInputDerivatives, slave.fmu.component, (c_uint * n)(*refs), n,
                          (c_int * n)(*(order for _, order, _ in op[1])), (c_double * n)(*(v for _, _, v in op[1])))
            record.append([[status[0] or int(status[1])], []])  # fmpy raises from fmi2Discard on, returns a warning
        elif kind == "step":
            record.append(with_outputs(call(slave.fmu.doStep, 0.0, op[1])[0]))
        elif kind == "get":
            record.append(with_outputs(0))
        elif kind == "save":
            if slot in held:
                call(slave.fmu.freeFMUstate, held.pop(slot))
            status, state = call(slave.fmu.getFMUstate)
            if status == 0:
                held[slot] = state
            record.append(with_outputs(status))
        elif kind == "restore":
            record.append(with_outputs(call(slave.fmu.setFMUstate, held[slot])[0]) if slot in held else [[-1], []])
        elif kind == "free":
            record.append([[call(slave.fmu.freeFMUstate, held.pop(slot))[0] if slot in held else -1], []])
        elif kind == "serialize":
            status, data = call(slave.fmu.serializeFMUstate, held[slot]) if slot in held else (-1, None)
            blob = data if data is not None else blob
            record.append([[status], []])
        elif kind == "deserialize":
            status, state = call(slave.fmu.deSerializeFMUstate, _damaged(blob, op[2], op[3])) if blob else (-1, None)
            if status == 0:
                if slot in held:
                    call(slave.fmu.freeFMUstate, held.pop(slot))
                held[slot] = state
            record.append([[status], []])
        elif kind == "reset":
            statuses = [call(slave.fmu.reset)[0], call(slave.fmu.setupExperiment, None, 0.0)[0],
                        call(slave.fmu.enterInitializationMode)[0], call(slave.set, dict(op[1]))[0],
                        call(slave.set, dict(op[2]))[0], call(slave.fmu.exitInitializationMode)[0]]
            record.append(with_outputs(max(statuses)))
    for state in held.values():
        call(slave.fmu.freeFMUstate, state)
    slave.close()
    return record


@pytest.fixture(scope="module")
def replay_pair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """runtime -> a coarse FMU with 2 contacts and one observer."""
    tmp = tmp_path_factory.mktemp("fuzz_pair")
    return {runtime: _build(tmp / runtime / "RailTrack.fmu", 2, runtime) for runtime in ("python", "native")}


def _replay_both(fmus: dict[str, str], runs: list[list[list]]) -> dict[str, list[list[list]]]:
    """Each runtime replays every sequence in a subprocess of its own (the two run at the same time)."""
    procs = {runtime: subprocess.Popen([sys.executable, str(Path(__file__))], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=HERE)
             for runtime in fmus}
    results = {}
    for runtime, proc in procs.items():
        out, err = proc.communicate(json.dumps({"fmu": fmus[runtime], "runs": runs, "contacts": 2}), timeout=300)
        lines = [line for line in out.splitlines() if line.startswith("RESULT")]
        assert proc.returncode == 0 and lines, f"{runtime} replay failed ({proc.returncode}):\n{out[-3000:]}\n{err[-3000:]}"
        results[runtime] = json.loads(lines[-1][6:])
    return results


def _compare(fmus: dict[str, str], **kinds: bool) -> None:
    """Replay REPLAY_SEEDS' sequences (random_sequence with ``kinds``) on both runtimes; list every mismatch."""
    seeds = REPLAY_SEEDS
    runs = [random_sequence(seed, REPLAY_CALLS, 2, COARSE.dt, **kinds) for seed in seeds]
    results = _replay_both(fmus, runs)
    problems = []
    for seed, ops, python, native in zip(seeds, runs, results["python"], results["native"]):
        scale = max((abs(v) for _, values in python + native for v in values if math.isfinite(v)), default=0.0)
        for k, (op, (p_status, p_values), (n_status, n_values)) in enumerate(zip(ops, python, native)):
            if p_status != n_status:
                problems.append(f"seed {seed} op {k} {op}: statuses python {p_status}, native {n_status}")
            elif len(p_values) != len(n_values) or any(not (a == b or abs(a - b) <= EQUAL * scale)
                                                       for a, b in zip(p_values, n_values)):
                problems.append(f"seed {seed} op {k} {op}: python {p_values}, native {n_values} (scale {scale:.3g})")
    assert not problems, f"{len(problems)} mismatch(es), the first:\n" + "\n".join(problems[:12])


def test_runtimes_agree_call_by_call(replay_pair: dict[str, str]) -> None:
    """Inputs (also non-finite), every kind of step, outputs, states, intact serialized states, reset."""
    _compare(replay_pair)


def test_runtimes_refuse_bad_value_references_alike(replay_pair: dict[str, str]) -> None:
    """As above, with outputs set and unknown value references read (fmi2Error, the instance carries on)."""
    _compare(replay_pair, bad_references=True)


def test_runtimes_take_input_derivatives_alike(replay_pair: dict[str, str]) -> None:
    """As the first, with input derivatives among the calls (also refused and non-finite ones)."""
    _compare(replay_pair, derivatives=True)


def test_runtimes_refuse_damaged_state_bytes_alike(replay_pair: dict[str, str]) -> None:
    """As above, with truncated, extended, bad-magic, random and empty state bytes among the deserializations."""
    _compare(replay_pair, damaged_states=True)


if __name__ == "__main__":
    request = json.loads(sys.stdin.read())
    result = [replay(request["fmu"], ops, request["contacts"]) for ops in request["runs"]]
    print("RESULT" + json.dumps(result), flush=True)
