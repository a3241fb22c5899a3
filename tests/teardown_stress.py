"""Stress the load / instantiate / free / unload cycle of a RailTrack FMU in one fmpy process.

The FMU is extracted once; each cycle then creates K FMU2Slave objects (each loads the FMU's binary),
instantiates, initialises and steps them S steps with varying inputs, and frees them (freeInstance also
unloads the library in fmpy). After each instantiation it prints ``sys.getrefcount`` of the slave
module's ``__dict__`` (module named in resources/slavemodule.txt, once it is in sys.modules) next to the
number of objects that really refer to it (gc.get_referrers), so a reference lost per fmi2Instantiate
shows up. The process exits normally, so interpreter teardown runs too; exit code 0 means all went fine.

    python tests/teardown_stress.py --fmu RailTrack.fmu --cycles 20 --instances-per-cycle 2 --steps 50
"""

from __future__ import annotations

import argparse
import gc
import math
import shutil
import sys
from pathlib import Path


def dict_refs(module_name: str) -> str:
    """'refcount/referrers' of the slave module's __dict__, or '-' if the module is not imported."""
    module = sys.modules.get(module_name)
    if module is None:
        return "-"
    namespace = module.__dict__
    return f"{sys.getrefcount(namespace) - 1}/{len(gc.get_referrers(namespace))}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", required=True, help="path of the FMU")
    parser.add_argument("--cycles", type=int, default=10)
    parser.add_argument("--instances-per-cycle", type=int, default=2)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--dt", type=float, default=2.5e-5, help="communication step (the kernel's dt)")
    args = parser.parse_args()

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(args.fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip_dir = extract(args.fmu)
    module_name = (Path(unzip_dir) / "resources" / "slavemodule.txt").read_text().strip()
    print(f"slave module {module_name}; refs shown as refcount/referrers of its __dict__", flush=True)
    for cycle in range(args.cycles):
        slaves, refs = [], [dict_refs(module_name)]
        for i in range(args.instances_per_cycle):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, instanceName=f"c{cycle}i{i}",
                            modelIdentifier=md.coSimulation.modelIdentifier)
            fmu.instantiate(loggingOn=True)
            refs.append(dict_refs(module_name))
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.setReal([vr["F[1]"], vr["x[1]"]], [1.0 + i, 0.0])
            fmu.exitInitializationMode()
            slaves.append(fmu)
        w = 0.0
        for k in range(args.steps):
            for i, fmu in enumerate(slaves):
                fmu.doStep(currentCommunicationPoint=k * args.dt, communicationStepSize=args.dt)
                t = (k + 1) * args.dt
                fmu.setReal([vr["F[1]"], vr["x[1]"]], [1.0 + i + math.sin(2 * math.pi * 772 * t), 40.0 * t])
                w = fmu.getReal([vr["w[1]"]])[0]
        for fmu in slaves:
            fmu.terminate()
            fmu.freeInstance()
        del slaves
        gc.collect()
        print(f"cycle {cycle}: refs {' -> '.join(refs)} -> freed {dict_refs(module_name)}; w[1] = {w:.6e}",
              flush=True)
    shutil.rmtree(unzip_dir, ignore_errors=True)
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
