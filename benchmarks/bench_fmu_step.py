"""Per-step cost of the RailTrack FMU in an fmpy FMU2Slave loop, N = 1, 2, 4, beside a trivial pythonfmu FMU.

    python benchmarks/bench_fmu_step.py [--steps 400]

Each step is doStep + setReal(F, x) + getReal(w), the co-simulation pattern; the default kernel
(dt = 25 us, memory 0.1 s, 4000 lags). All FMUs are built and timed in this one run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import pythonfmu
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from build_fmu import build_railtrack_fmu  # noqa: E402

DT = 2.5e-5


def per_step_us(fmu: Path, inputs: list[str], outputs: list[str], steps: int) -> float:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    in_refs, out_refs = [vr[n] for n in inputs], [vr[n] for n in outputs]
    values = [1.0] * len(in_refs)
    start = time.perf_counter()
    for k in range(steps):
        slave.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
        slave.setReal(in_refs, values)
        slave.getReal(out_refs)
    elapsed = time.perf_counter() - start
    slave.terminate()
    slave.freeInstance()
    return elapsed / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trivial = pythonfmu.FmuBuilder.build_FMU(ROOT / "benchmarks" / "trivial_slave.py", dest=Path(tmp))
        baseline = per_step_us(trivial, ["u"], ["y"], args.steps)
        print(f"{'FMU':<22}{'us/step':>10}{'x trivial':>11}")
        print(f"{'trivial pythonfmu':<22}{baseline:>10.1f}{1.0:>11.1f}")
        for n in (1, 2, 4):
            fmu = build_railtrack_fmu(contacts=n, out=Path(tmp) / f"rail{n}.fmu", progress=False)["fmu"]
            names_in = [f"F[{i + 1}]" for i in range(n)] + [f"x[{i + 1}]" for i in range(n)]
            cost = per_step_us(Path(fmu), names_in, [f"w[{i + 1}]" for i in range(n)], args.steps)
            print(f"{'RailTrack N = ' + str(n):<22}{cost:>10.1f}{cost / baseline:>11.1f}")
    print(f"real time at dt = {DT * 1e6:.0f} us needs <= {DT * 1e6:.0f} us/step")


if __name__ == "__main__":
    main()
