"""Per-step cost of the RailTrack FMU, Python and native runtimes side by side, N = 1, 2, 4 contacts.

    python benchmarks/bench_fmu_step.py [--steps 2000]

Each step is doStep + setReal(F, x) + getReal(w), the co-simulation pattern, with the contacts
2.5 m apart moving at 40 m/s and a 772 Hz force; the default kernel (dt = 25 us, memory 0.1 s,
4000 lags). Two masters: fmpy's FMU2Slave loop (Python, ctypes) and, for the native FMU, a loop in
C (benchmarks/native_step.c, compiled against the FMU's own sources/), which shows the runtime's cost
without the master's. A trivial pythonfmu FMU gives fmpy's own per-step cost. Everything is built
and timed in this one run; compare the ratios (absolute times drift with the machine's load).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import pythonfmu
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railgreen.build import build_railtrack_fmu
from railgreen.fmus.fmi.native import CFLAGS, fmi_headers

ROOT = Path(__file__).resolve().parents[1]

DT = 2.5e-5
SPEED, SPACING, FREQUENCY = 40.0, 2.5, 772.0


def contact_inputs(n: int, t: float) -> list[float]:
    """F[1..n] (N) then x[1..n] (m) at time t: the benchmark's moving bogie-like load."""
    forces = [1e5 * (1 + 0.1 * math.sin(2 * math.pi * FREQUENCY * t))] * n
    return forces + [-1.0 + SPEED * t - SPACING * i for i in range(n)]


def fmpy_us_per_step(fmu: Path, n: int | None, steps: int) -> float:
    """fmpy FMU2Slave loop; n = None for the trivial FMU (input u, output y)."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    names_in = ["u"] if n is None else [f"F[{i + 1}]" for i in range(n)] + [f"x[{i + 1}]" for i in range(n)]
    names_out = ["y"] if n is None else [f"w[{i + 1}]" for i in range(n)]
    in_refs, out_refs = [vr[name] for name in names_in], [vr[name] for name in names_out]
    inputs = (lambda t: [1.0]) if n is None else (lambda t: contact_inputs(n, t))
    slave.setReal(in_refs, inputs(0.0))
    slave.exitInitializationMode()
    start = time.perf_counter()
    for k in range(steps):
        slave.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
        slave.setReal(in_refs, inputs((k + 1) * DT))
        slave.getReal(out_refs)
    elapsed = time.perf_counter() - start
    slave.terminate()
    slave.freeInstance()
    return elapsed / steps * 1e6


def c_us_per_step(fmu: Path, tmp: Path, steps: int) -> float:
    """The same loop in C, linked with the FMU's sources/ (the runtime's cost alone)."""
    folder = tmp / (fmu.stem + "_src")
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    program = folder / "native_step"
    sources = [str(ROOT / "benchmarks" / "native_step.c"), *map(str, sorted((folder / "sources").glob("*.c")))]
    subprocess.run(["cc", *(f for f in CFLAGS if f != "-fPIC"), f"-I{fmi_headers()}", f"-I{folder / 'sources'}",
                    *sources, "-o", str(program), "-lm", "-lpthread"], check=True)
    out = subprocess.run([str(program), str(folder / "resources"), repr(DT), str(steps), repr(SPEED), repr(SPACING),
                          repr(FREQUENCY)], check=True, capture_output=True, text=True).stdout
    return float(out.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--python-steps", type=int, default=200, help="steps for the (slow) Python runtime")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        trivial = pythonfmu.FmuBuilder.build_FMU(ROOT / "benchmarks" / "trivial_slave.py", dest=tmp)
        baseline = fmpy_us_per_step(trivial, None, args.steps)
        print(f"fmpy loop with a trivial pythonfmu FMU: {baseline:.1f} us/step (the master's own cost)")
        print(f"{'contacts':>8}{'Python, fmpy':>15}{'native, fmpy':>15}{'native, C loop':>16}"
              f"{'Python/native (fmpy)':>22}{'Python/native (C)':>19}")
        for n in (1, 2, 4):
            fmus = {runtime: Path(build_railtrack_fmu(contacts=n, out=tmp / f"{runtime}{n}.fmu", progress=False,
                                                      runtime=runtime)["fmu"]) for runtime in ("python", "native")}
            python = fmpy_us_per_step(fmus["python"], n, args.python_steps)
            native = fmpy_us_per_step(fmus["native"], n, args.steps)
            native_c = c_us_per_step(fmus["native"], tmp, args.steps)
            print(f"{n:>8}{python:>15.1f}{native:>15.1f}{native_c:>16.2f}{python / native:>22.1f}"
                  f"{python / native_c:>19.1f}")
    print(f"(us/step; real time at dt = {DT * 1e6:.0f} us needs <= {DT * 1e6:.0f} us/step)")


if __name__ == "__main__":
    main()
