"""Wheels on the rail with fmpy and a fixed-step master of its own (what libcosim and Ecos do).

    python build_fmu.py --system one_wheel --out dist/one_wheel.ssp --roughness-amplitude 1e-5 --roughness-wavelength 0.4
    python examples/coupled_fmpy.py --rail dist/one_wheel_RailTrack.fmu --wheel dist/one_wheel_Wheel.fmu --out results

Master algorithm (Jacobi, no iteration): every step, all FMUs get the outputs of the others from
the end of the last step, then all step. The coupling contract (README): at the communication
point t the rail's w_pred, C0, C1 describe its displacement at the contact at t + h; the wheel's
doStep(t, h) solves its Hertz contact implicitly against them and outputs F and x of t + h (FMI:
outputs after a step belong to its end); the rail, in delayed_inputs mode, takes each force and
position at the next point (the values of that point's time). With --naive the wheel gets the
rail's w and steps explicitly instead (for comparison).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railgreen.cosim import set_values


class Instance:
    """An initialised FMU2Slave with access by variable name."""

    def __init__(self, fmu: str, name: str, start: dict | None = None) -> None:
        md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.kind = {v.name: v.type for v in md.modelVariables}
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(start or {})
        self.slave.exitInitializationMode()

    def set(self, values: dict) -> None:
        set_values(self.slave, self.vr, self.kind, values)

    def get(self, names: list[str]) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def run_coupled(rail_fmu: str, wheel_fmus: list[str], h: float, steps: int, implicit: bool = True,
                wheel_start: list[dict] | None = None) -> dict:
    """Per wheel after every step k (lists): contact force F, position x, wheel z and the rail's w (with
    delayed_inputs the rail at t - h); t: the master time after the step, k h + h, the time F, x and z belong
    to; start: the wheels' F, x, z before the first step (the start values at t = 0, read once the rail's
    outputs are set on them)."""
    n = len(wheel_fmus)
    wheels = [Instance(fmu, f"wheel{i + 1}", {**(wheel_start[i] if wheel_start else {}), "implicit_contact": implicit})
              for i, fmu in enumerate(wheel_fmus)]
    initial = [w.get(["F", "x", "v"]) for w in wheels]  # initial values flow along the connections, as in libcosim
    rail = Instance(rail_fmu, "rail", {"delayed_inputs": implicit, **{f"F[{i + 1}]": initial[i][0] for i in range(n)},
                                       **{f"x[{i + 1}]": initial[i][1] for i in range(n)},
                                       **{f"v[{i + 1}]": initial[i][2] for i in range(n)}})
    record = {"F": [], "w": [], "x": [], "z": []}
    times, start = [], []
    for k in range(steps):
        wheel_out = [w.get(["F", "x", "v"]) for w in wheels]
        rail_out = rail.get([f"{q}[{i + 1}]" for i in range(n) for q in ("w_pred", "C0", "C1", "w")])
        rail.set({**{f"F[{i + 1}]": wheel_out[i][0] for i in range(n)}, **{f"x[{i + 1}]": wheel_out[i][1] for i in range(n)},
                  **{f"v[{i + 1}]": wheel_out[i][2] for i in range(n)}})
        for i, w in enumerate(wheels):
            w.set(dict(zip(("w_pred", "C0", "C1", "w"), rail_out[4 * i: 4 * i + 4])))
        if k == 0:
            start = [w.get(["F", "x", "z"]) for w in wheels]
        for instance in [rail, *wheels]:
            instance.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        times.append(k * h + h)
        record["F"].append([w.get(["F"])[0] for w in wheels])
        record["x"].append([w.get(["x"])[0] for w in wheels])
        record["z"].append([w.get(["z"])[0] for w in wheels])
        record["w"].append(rail.get([f"w[{i + 1}]" for i in range(n)]))
    for instance in [rail, *wheels]:
        instance.close()
    return {**{key: np.array(value).T.tolist() for key, value in record.items()}, "t": times, "start": start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rail", required=True)
    parser.add_argument("--wheel", required=True, action="append", help="Wheel FMU (repeat for a bogie)")
    parser.add_argument("--duration", type=float, default=0.2)
    parser.add_argument("--naive", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args()
    h = float(read_model_description(args.rail).defaultExperiment.stepSize)
    steps = int(round(args.duration / h))
    result = run_coupled(args.rail, args.wheel, h, steps, implicit=not args.naive)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(result["t"])
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for i, (force, w) in enumerate(zip(result["F"], result["w"])):
        axes[0].plot(t * 1e3, np.array(force) / 1e3, label=f"wheel {i + 1}")
        axes[1].plot((t - (0 if args.naive else h)) * 1e3, np.array(w) * 1e3, label=f"wheel {i + 1}")
    axes[0].set(ylabel="contact force (kN)", title="coupled wheel-rail co-simulation (fmpy master)")
    axes[1].set(ylabel="rail displacement (mm)", xlabel="t (ms)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "coupled_fmpy.png", dpi=110)
    print(f"{steps} steps of {h} s; plot {args.out / 'coupled_fmpy.png'}")


if __name__ == "__main__":
    main()
